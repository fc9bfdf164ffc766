<!-- A finished run in rviz: its static cloud, OctoMap and trajectory, with
     point picking and measurement (rviz's Publish Point tool).
     roslaunch geoyolo_slam view.launch dir:=out/run   (or cloud:=map.ply) -->
<launch>
  <arg name="dir" default="" doc="a run's output folder (static_cloud.ply, static_map.bt, trajectory.txt)"/>
  <arg name="cloud" default="" doc="a .ply / .pcd cloud instead of (or over) the folder's"/>
  <arg name="rviz" default="true"/>
  <arg name="measure" default="true" doc="measure node; picks go to measurements.csv in dir"/>
  <node pkg="geoyolo_slam" type="map_viewer_node" name="geoyolo_map_viewer" output="screen" required="true">
    <param name="dir" value="$(arg dir)"/>
    <param name="cloud" value="$(arg cloud)"/>
  </node>
  <node if="$(arg measure)" pkg="geoyolo_slam" type="measure_node" name="geoyolo_measure" output="screen">
    <param name="output_file" value="$(eval arg('dir') + '/measurements.csv' if arg('dir') else '')"/>
  </node>
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find geoyolo_slam)/rviz/geoyolo.rviz"/>
</launch>
