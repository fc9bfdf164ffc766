# What local mapping changed (docs/architecture.md 11): local mapping -> tracking, dense mapping.
std_msgs/Header header             # stamp = the newest keyframe's stamp; frame_id = the map frame
uint64 processed_keyframe_id       # the keyframe this update answers
uint64[] keyframe_ids
geometry_msgs/Pose[] keyframe_poses  # T_map_camera after local BA; culled keyframes through the spanning tree
uint64[] removed_keyframe_ids      # culled from the sparse map (their pose above still holds)
uint64[] point_ids                 # map points of the newest keyframe's local window
float32[] point_positions          # x, y, z per point, map frame
float32[] moving_probabilities     # per point (docs/architecture.md 6)
# For tracking's map replica (mapping/map_sync.h):
uint64[] culled_keyframe_ids       # culled by this step
uint64[] sync_keyframe_ids         # keyframes whose associations follow, complete
uint32[] sync_feature_counts       # keypoints per sync keyframe
int64[] sync_associations          # map point id per keypoint, -1 none, keyframe after keyframe
uint64[] sync_point_ids            # state of every point the associations name:
uint64[] sync_point_reference_ids
float64[] sync_point_positions     # x, y, z each
float64[] sync_point_normals       # x, y, z each
float32[] sync_point_distances     # scale-invariance range: min, max each
uint8[] sync_point_descriptors     # 32 bytes each
uint64[] erased_point_ids
uint64[] erased_point_replacements # 0: culled, else the point it was fused into
int32[] erased_point_visible
int32[] erased_point_found
uint64[] connection_keyframe_ids   # covisibility of the processed keyframe
int32[] connection_weights
bool whole_map                     # after a loop correction: every keyframe and point above; re-weigh all covisibility
