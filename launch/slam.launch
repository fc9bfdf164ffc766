<!-- Shared by tum.launch / bonn.launch / synthetic use: player (folder or bag) + SLAM + optional rviz. -->
<launch>
  <arg name="source" doc="TUM/Bonn folder or TUM-layout bag"/>
  <arg name="config" doc="camera + SLAM YAML"/>
  <arg name="lockstep" default="true" doc="true: player waits for each frame, mapping inline (deterministic ATE); false: real time"/>
  <arg name="rviz" default="false"/>
  <arg name="output_dir" default="" doc="trajectories and timing.csv are written here on shutdown"/>
  <arg name="rate" default="1.0" doc="playback speed in real-time mode"/>
  <arg name="max_frames" default="-1"/>
  <arg name="nodelet" default="false" doc="run the SLAM as a nodelet in a manager"/>

  <node unless="$(arg nodelet)" pkg="geoyolo_slam" type="slam_node" name="geoyolo_slam" output="screen">
    <param name="config" value="$(arg config)"/>
    <param name="mapping_mode" value="$(eval 'lockstep' if arg('lockstep') else 'threaded')"/>
    <param name="output_dir" value="$(arg output_dir)"/>
  </node>
  <group if="$(arg nodelet)">
    <node pkg="nodelet" type="nodelet" name="geoyolo_manager" args="manager" output="screen"/>
    <node pkg="nodelet" type="nodelet" name="geoyolo_slam" args="load geoyolo_slam/SlamNodelet geoyolo_manager" output="screen">
      <param name="config" value="$(arg config)"/>
      <param name="mapping_mode" value="$(eval 'lockstep' if arg('lockstep') else 'threaded')"/>
      <param name="output_dir" value="$(arg output_dir)"/>
    </node>
  </group>

  <node pkg="geoyolo_slam" type="player_node" name="geoyolo_player" output="screen" required="true">
    <param name="dataset" value="$(arg source)"/>
    <param name="config" value="$(arg config)"/>
    <param name="lockstep" value="$(arg lockstep)"/>
    <param name="rate" value="$(arg rate)"/>
    <param name="max_frames" value="$(arg max_frames)"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find geoyolo_slam)/rviz/geoyolo.rviz"/>
</launch>
