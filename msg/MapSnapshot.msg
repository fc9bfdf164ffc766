# Tracking's whole map replica (mapping/map_sync.h MapSnapshot), for a local
# mapping node that starts mid-run: a respawned one, or one that missed a
# keyframe. The tracking node serves it on geoyolo/tracking/map_snapshot.
std_msgs/Header header             # stamp = the newest keyframe's stamp; frame_id = the map frame
Keyframe[] keyframes               # every keyframe, culled ones too, in id order: features, pose,
                                   # anchor, objects, associations (none for culled ones); no images,
                                   # no new points, no statuses (the points are below)
uint64[] parent_ids                # per keyframe: spanning-tree parent, 0 none
uint8[] culled                     # per keyframe: 1 culled
geometry_msgs/Pose[] to_parent     # per keyframe: a culled one's pose relative to its parent (T_keyframe_parent)
uint32[] connection_counts         # per keyframe: how many covisibility edges follow for it
uint64[] connection_keyframe_ids   # keyframe after keyframe, strongest first
int32[] connection_weights
# Every active map point (as in MapUpdate), with tracking's counters and belief:
uint64[] sync_point_ids
uint64[] sync_point_reference_ids
float64[] sync_point_positions     # x, y, z each
float64[] sync_point_normals       # x, y, z each
float32[] sync_point_distances     # scale-invariance range: min, max each
uint8[] sync_point_descriptors     # 32 bytes each
uint64[] point_first_keyframe_ids  # the keyframe that made each point
int32[] status_visible
int32[] status_found
float64[] status_moving_probabilities
uint8[] status_flags               # bit 0: excluded by its belief, bit 1: provisional
