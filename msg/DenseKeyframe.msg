# A keyframe for the dense map (docs/architecture.md 11): tracking -> dense
# mapping, on geoyolo/keyframe. Its images, pose and objects' motion states.
std_msgs/Header header     # stamp = the image's stamp; frame_id = the map frame
uint64 id
geometry_msgs/Pose pose    # camera in the map frame at insertion (T_map_camera)
sensor_msgs/Image rgb      # bgr8
sensor_msgs/Image depth    # 32FC1 metres, after depth completion inside masks
sensor_msgs/Image labels   # 16UC1 instance labels; empty (0 x 0) when no masks
# ~keyframe_images:=compressed (a link between hosts): the three images above
# are empty and these carry them instead, as sensor_msgs/CompressedImage:
# colour "jpeg" (bgr8), depth "png 16UC1 mm" (0 = none), labels "png 16UC1".
sensor_msgs/CompressedImage rgb_compressed
sensor_msgs/CompressedImage depth_compressed
sensor_msgs/CompressedImage labels_compressed
ObjectState[] objects      # motion states of the labelled objects
