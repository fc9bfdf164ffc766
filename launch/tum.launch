<!-- TUM RGB-D: roslaunch geoyolo_slam tum.launch bag:=/path/x.bag  (or dataset:=/path/folder) -->
<launch>
  <arg name="bag" default=""/>
  <arg name="dataset" default=""/>
  <arg name="config" default="$(find geoyolo_slam)/config/tum_fr3.yaml"/>
  <arg name="rviz" default="true"/>
  <arg name="measure" default="$(arg rviz)" doc="point picking and measurement on the static cloud (rviz Publish Point)"/>
  <arg name="lockstep" default="false"/>
  <arg name="output_dir" default="$(env HOME)/.ros/geoyolo"/>
  <arg name="rate" default="1.0"/>
  <arg name="nodelet" default="false"/>
  <arg name="detection" default="true" doc="dynamic objects: YOLOv8-seg masks (needs model:=)"/>
  <arg name="model" default="$(optenv GEOYOLO_MODEL)"/>
  <arg name="model_size" default="0" doc="YOLO input size; 0: read from the ONNX model"/>
  <arg name="keyframe_masks" default="true"
       doc="true: keyframes are segmented, tracking never waits and applies their masks late; false: every frame waits for its own masks (~masks:=sync)"/>
  <arg name="dense" default="true" doc="dense static map (geoyolo/static_cloud, static_cloud.ply in output_dir)"/>
  <arg name="split_mapping" default="true" doc="tracking and local mapping as separate nodes (false: one SLAM node)"/>
  <arg name="host" default="all" doc="all; camera or compute: the graph on two machines (see slam.launch)"/>
  <arg name="keyframe_images" default="$(eval 'raw' if arg('host') == 'all' else 'compressed')"
       doc="raw or compressed images on geoyolo/keyframe (see slam.launch)"/>
  <arg name="segment_jpeg" default="false" doc="keyframe images to the detection node as JPEG (see slam.launch)"/>
  <arg name="link_delay_ms" default="0" doc="delay on the topics between camera and compute parts (see slam.launch)"/>
  <arg name="link_loss" default="0" doc="share of their messages lost, in [0, 1) (see slam.launch)"/>
  <arg name="load_map" default="" doc="a saved map to start in (see slam.launch)"/>
  <arg name="localize_only" default="false" doc="with load_map: no keyframe is added"/>
  <arg name="save_map" default="" doc="save the map there at shutdown (see slam.launch)"/>
  <include file="$(find geoyolo_slam)/launch/slam.launch">
    <arg name="source" value="$(eval arg('bag') if arg('bag') else arg('dataset'))"/>
    <arg name="config" value="$(arg config)"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="measure" value="$(arg measure)"/>
    <arg name="lockstep" value="$(arg lockstep)"/>
    <arg name="output_dir" value="$(arg output_dir)"/>
    <arg name="rate" value="$(arg rate)"/>
    <arg name="nodelet" value="$(arg nodelet)"/>
    <arg name="detection" value="$(arg detection)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="model_size" value="$(arg model_size)"/>
    <arg name="keyframe_masks" value="$(arg keyframe_masks)"/>
    <arg name="dense" value="$(arg dense)"/>
    <arg name="split_mapping" value="$(arg split_mapping)"/>
    <arg name="host" value="$(arg host)"/>
    <arg name="keyframe_images" value="$(arg keyframe_images)"/>
    <arg name="segment_jpeg" value="$(arg segment_jpeg)"/>
    <arg name="link_delay_ms" value="$(arg link_delay_ms)"/>
    <arg name="link_loss" value="$(arg link_loss)"/>
    <arg name="load_map" value="$(arg load_map)"/>
    <arg name="localize_only" value="$(arg localize_only)"/>
    <arg name="save_map" value="$(arg save_map)"/>
  </include>
</launch>
