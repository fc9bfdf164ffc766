# What local mapping changed (DESIGN.md 11): local mapping -> tracking, dense mapping.
std_msgs/Header header             # stamp = the newest keyframe's stamp; frame_id = the map frame
uint64[] keyframe_ids
geometry_msgs/Pose[] keyframe_poses  # T_map_camera after local BA; culled keyframes through the spanning tree
uint64[] removed_keyframe_ids      # culled from the sparse map (their pose above still holds)
uint64[] point_ids                 # map points of the newest keyframe's local window
float32[] point_positions          # x, y, z per point, map frame
float32[] moving_probabilities     # per point (DESIGN.md 6)
