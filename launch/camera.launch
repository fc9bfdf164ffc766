<!-- A live RGB-D camera: start its driver with registered depth, then
     roslaunch geoyolo_slam camera.launch config:=/path/camera.yaml rgb:=... depth:=...
     (defaults: openni2 / astra topics; RealSense: rgb:=/camera/color/image_raw depth:=/camera/aligned_depth_to_color/image_raw) -->
<launch>
  <arg name="background_nice" default="5"
       doc="nice level of detection and dense mapping (~nice: the node's autogroup too): tracking, which never waits, gets the CPU first (0: same priority)"/>
  <arg name="mapping_nice" default="5"
       doc="nice level of the local mapping node: below tracking, above detection and dense mapping"/>
  <arg name="config" doc="camera YAML with this camera's intrinsics (config/tum_fr3.yaml as a template, its base: made an absolute path to config/algorithm.yaml)"/>
  <arg name="rgb" default="/camera/rgb/image_rect_color"/>
  <arg name="depth" default="/camera/depth_registered/image_raw"/>
  <arg name="camera_info" default="$(eval arg('rgb').rsplit('/', 1)[0] + '/camera_info')"
       doc="the colour camera's camera_info: its intrinsics replace the config's (a warning when they disagree)"/>
  <arg name="depth_factor_16uc1" default="1000.0" doc="raw units per metre of a 16UC1 depth topic (REP 118: mm)"/>
  <arg name="rviz" default="true"/>
  <arg name="measure" default="$(arg rviz)" doc="measure node: clicked points snap to the static cloud, distances logged and drawn"/>
  <arg name="output_dir" default="$(env HOME)/.ros/geoyolo"/>
  <arg name="model" default="$(optenv GEOYOLO_MODEL)" doc="YOLOv8-seg ONNX; empty: no detection (static-world SLAM)"/>
  <arg name="model_size" default="0" doc="YOLO input size; 0: read from the ONNX model"/>
  <arg name="detection" default="$(eval arg('model') != '')"/>
  <arg name="keyframe_masks" default="true"
       doc="true: keyframes only, masks applied late (never waits); false: every frame waits for its masks (frames dropped)"/>
  <node if="$(arg detection)" pkg="geoyolo_slam" type="detection_node" name="geoyolo_detection" output="screen">
    <param name="nice" value="$(arg background_nice)"/>
    <remap from="camera/rgb/image_color" to="$(arg rgb)"/>
    <param name="model" value="$(arg model)"/>
    <param name="input_size" value="$(arg model_size)"/>
    <param name="classes" value="$(find geoyolo_slam)/config/classes.yaml"/>
    <param name="keyframes_only" value="$(arg keyframe_masks)"/>
  </node>
  <arg name="split_mapping" default="true" doc="tracking and local mapping as separate nodes (false: one SLAM node)"/>
  <node pkg="geoyolo_slam" type="slam_node" name="$(eval 'geoyolo_tracking' if arg('split_mapping') else 'geoyolo_slam')"
        output="screen">
    <remap from="camera/rgb/image_color" to="$(arg rgb)"/>
    <param name="masks" value="$(eval ('keyframes' if arg('keyframe_masks') else 'sync') if arg('detection') else 'none')"/>
    <remap from="camera/depth/image" to="$(arg depth)"/>
    <remap from="camera/rgb/camera_info" to="$(arg camera_info)"/>
    <param name="config" value="$(arg config)"/>
    <param name="mapping_mode" value="$(eval 'remote' if arg('split_mapping') else 'threaded')"/>
    <param name="depth_factor_16uc1" value="$(arg depth_factor_16uc1)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
  </node>
  <!-- respawn: a local mapping node that dies is started again and carries on from the tracking node's map. -->
  <node if="$(arg split_mapping)" pkg="geoyolo_slam" type="local_mapping_node" name="geoyolo_local_mapping" output="screen"
        respawn="true" respawn_delay="1">
    <remap from="camera/rgb/camera_info" to="$(arg camera_info)"/>
    <param name="nice" value="$(arg mapping_nice)"/>
    <param name="config" value="$(arg config)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
  </node>
  <arg name="dense" default="true"/>
  <!-- respawn: re-fed by the tracking node with the newest keyframes it kept (~dense_replay_keyframes). -->
  <node if="$(arg dense)" pkg="geoyolo_slam" type="dense_mapping_node" name="geoyolo_dense_mapping" output="screen"
        respawn="true" respawn_delay="1">
    <remap from="camera/rgb/camera_info" to="$(arg camera_info)"/>
    <param name="nice" value="$(arg background_nice)"/>
    <param name="config" value="$(arg config)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
  </node>
  <!-- Point picking and measurement: rviz's Publish Point tool on the static cloud. -->
  <node if="$(arg measure)" pkg="geoyolo_slam" type="measure_node" name="geoyolo_measure" output="screen">
    <param name="output_file" value="$(eval arg('output_dir') + '/measurements.csv' if arg('output_dir') else '')"/>
  </node>
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find geoyolo_slam)/rviz/geoyolo.rviz"/>
</launch>
