<library path="lib/libgeoyolo_nodelets">
  <class name="geoyolo_slam/SlamNodelet" type="geoyolo::ros_io::SlamNodelet" base_class_type="nodelet::Nodelet">
    <description>GeoYOLO-SLAM tracking and local mapping (rgb + depth in, pose, path, tf and map out).</description>
  </class>
  <class name="geoyolo_slam/LocalMappingNodelet" type="geoyolo::ros_io::LocalMappingNodelet" base_class_type="nodelet::Nodelet">
    <description>GeoYOLO-SLAM local mapping on its own map replica (tracking keyframes in, map updates and map points out).</description>
  </class>
  <class name="geoyolo_slam/DenseNodelet" type="geoyolo::ros_io::DenseNodelet" base_class_type="nodelet::Nodelet">
    <description>GeoYOLO-SLAM dense mapping (keyframes and map updates in, static cloud and OctoMap out).</description>
  </class>
  <class name="geoyolo_slam/DetectionNodelet" type="geoyolo::ros_io::DetectionNodelet" base_class_type="nodelet::Nodelet">
    <description>GeoYOLO-SLAM detection: YOLOv8-seg instance masks (rgb or keyframe images in, ObjectMasks out).</description>
  </class>
</library>
