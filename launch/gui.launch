<!-- The operator view: rviz with the "GeoYOLO run" panel (choose a dataset,
     start and stop runs, progress) and the measure node. Runs started from
     the panel are separate launches: rviz stays open when they end.
     roslaunch geoyolo_slam gui.launch -->
<launch>
  <arg name="measurements" default="$(env HOME)/.ros/geoyolo/measurements.csv"
       doc="CSV the measure node writes (every pick, atomically)"/>
  <node pkg="geoyolo_slam" type="measure_node" name="geoyolo_measure" output="screen">
    <param name="output_file" value="$(arg measurements)"/>
  </node>
  <node pkg="rviz" type="rviz" name="rviz" required="true" output="screen"
        args="-d $(find geoyolo_slam)/rviz/geoyolo.rviz"/>
</launch>
