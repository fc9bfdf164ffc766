<library path="lib/libgeoyolo_rviz_panel">
  <class name="geoyolo_slam/RunPanel" type="geoyolo::rviz_panel::RunPanel" base_class_type="rviz::Panel">
    <description>GeoYOLO-SLAM run control: choose a dataset, start and stop a run, see its progress and the last measurement.</description>
  </class>
</library>
