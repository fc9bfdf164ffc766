# A verified loop (docs/loop_closing.md): keyframe keyframe_id sees the place
# of the earlier keyframe candidate_id. header.stamp is the loop keyframe's
# image stamp, header.frame_id the map frame.
Header header
uint64 keyframe_id
uint64 candidate_id
time candidate_stamp
float64 score                       # BoW score of the two keyframes
int32 inliers                       # after the guided search and refinement
geometry_msgs/Pose camera_pose      # the loop keyframe's camera-to-map pose as the loop places it
geometry_msgs/Point camera_before   # its camera centre before
geometry_msgs/Point candidate_camera  # the candidate's camera centre
float64 correction_m                # how far the loop would move the keyframe's camera
bool corrected                      # the map was corrected (false: reported only)
