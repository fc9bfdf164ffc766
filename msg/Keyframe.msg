# A keyframe as tracking made it (DESIGN.md 11): tracking -> local mapping, dense mapping.
std_msgs/Header header     # stamp = the image's stamp; frame_id = the map frame
uint64 id
geometry_msgs/Pose pose    # camera in the map frame at insertion (T_map_camera)
sensor_msgs/Image rgb      # bgr8
sensor_msgs/Image depth    # 32FC1 metres, after depth completion inside masks
sensor_msgs/Image labels   # 16UC1 instance labels; empty (0 x 0) when no masks
ObjectState[] objects      # motion states of the labelled objects
# Features, one entry per keypoint:
float32[] keypoints        # u, v (undistorted), octave, angle: 4 floats each
uint8[] descriptors        # 32 bytes each (ORB)
float32[] depths           # metres, 0 = no depth
int64[] map_point_ids      # -1 = no map point
