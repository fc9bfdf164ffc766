# A keyframe as tracking made it, for local mapping's map replica
# (docs/architecture.md 11, mapping/replica_protocol.h): tracking -> the
# local_mapping node on geoyolo/tracking/keyframe, and the keyframes of a
# MapSnapshot. The dense map gets its own message (DenseKeyframe).
std_msgs/Header header     # stamp = the image's stamp; frame_id = the map frame
uint64 id
uint64 frame_index         # tracking's frame counter when it was made
geometry_msgs/Pose pose    # camera in the map frame at insertion (T_map_camera)
uint8 anchor               # 1: the first keyframe of the map or of a new one after a loss (fixed in BA)
ObjectState[] objects      # motion states of the labelled objects
# Features, one entry per keypoint:
float32[] keypoints        # u, v (undistorted), octave, angle: 4 floats each
float32[] raw_keypoints    # x, y as detected (before undistortion): 2 floats each; empty: as keypoints
uint8[] descriptors        # 32 bytes each (ORB)
float32[] depths           # metres, 0 = no depth
int64[] map_point_ids      # -1 = no map point
uint16[] instances         # object label at the keypoint, 0 = none (empty: all 0)
uint8[] excluded           # 1: on an object kept out of the map (empty: all 0)
# Points tracking made from this keyframe's depth:
uint64[] new_point_ids
uint32[] new_point_features        # the keypoint each was made from
float64[] new_point_positions      # x, y, z each, map frame
# Tracking's counters and beliefs of the points it used since the last keyframe:
uint64[] status_point_ids
int32[] status_visible
int32[] status_found
float64[] status_moving_probabilities
uint8[] status_flags               # bit 0: excluded by its belief, bit 1: provisional
