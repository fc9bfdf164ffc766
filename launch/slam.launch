<!-- Shared by tum.launch / bonn.launch / synthetic use: player (folder or bag) + SLAM + optional rviz. -->
<launch>
  <arg name="background_nice" default="5"
       doc="nice level of detection and dense mapping (~nice: the node's autogroup too): tracking, which never waits, gets the CPU first (0: same priority; 5 beat 10 in docs/crowds.md, session 20)"/>
  <arg name="mapping_nice" default="5"
       doc="nice level of the local mapping node: below tracking, above detection and dense mapping"/>
  <arg name="source" doc="TUM/Bonn folder or TUM-layout bag"/>
  <arg name="config" doc="camera + SLAM YAML"/>
  <arg name="lockstep" default="true" doc="true: player waits for each frame, mapping inline (deterministic ATE); false: real time"/>
  <arg name="rviz" default="false"/>
  <arg name="measure" default="$(arg rviz)" doc="measure node: clicked points snap to the static cloud, distances logged and drawn"/>
  <arg name="output_dir" default="" doc="trajectories and timing.csv are written here on shutdown"/>
  <arg name="rate" default="1.0" doc="playback speed in real-time mode"/>
  <arg name="max_frames" default="-1"/>
  <arg name="load_map" default="" doc="a saved map (--save-map / save_map:=) to start in: tracking relocalizes in it"/>
  <arg name="localize_only" default="false" doc="with load_map: no keyframe is added to the map"/>
  <arg name="save_map" default="" doc="the map is saved there at shutdown (also: rosservice call .../save_map)"/>
  <arg name="nodelet" default="false" doc="run detection, SLAM and dense mapping as nodelets in one manager"/>
  <arg name="detection" default="false" doc="run the YOLOv8-seg detection node: dynamic objects handled"/>
  <arg name="model" default="$(optenv GEOYOLO_MODEL)" doc="YOLOv8-seg ONNX (e.g. ../shared/models/yolov8n-seg-320.onnx)"/>
  <arg name="model_size" default="0" doc="YOLO input size; 0: read from the ONNX model"/>
  <arg name="dense" default="true" doc="run the dense mapping node: static cloud and OctoMap, saved to output_dir"/>
  <arg name="keyframe_masks" default="true"
       doc="true: keyframes are segmented, tracking never waits and applies their masks late (lockstep: the same, with the
            player waiting for tracking only); false: every frame waits for its own masks (~masks:=sync)"/>
  <arg name="split_mapping" default="true"
       doc="tracking and local mapping as two nodes on map replicas (geoyolo/tracking/keyframe, geoyolo/map_update); false: one SLAM node"/>
  <arg name="host" default="all"
       doc="which part of the graph runs here: all; camera (player, tracking, local mapping, rviz); compute (detection,
            dense mapping: the GPU box). Two machines sharing one master (ROS_MASTER_URI, ROS_IP): host:=camera on the
            first, host:=compute with the same arguments on the second (roslaunch --wait). nodelet:=true runs everything here"/>
  <arg name="keyframe_images" default="$(eval 'raw' if arg('host') == 'all' else 'compressed')"
       doc="images of geoyolo/keyframe (to dense mapping): raw, or compressed (JPEG colour, PNG depth: about 7x fewer bytes)"/>
  <arg name="segment_jpeg" default="false"
       doc="keyframe images to the detection node as JPEG (geoyolo/keyframe_image/compressed): 0.9 MB -> ~0.1 MB, masks a little worse"/>
  <arg name="link_delay_ms" default="0"
       doc="delay added on every topic between the camera part and the compute part (link_relay_node on the compute
            side): a slow link between two hosts, where the kernel has no netem. Not with nodelet:=true"/>
  <arg name="link_loss" default="0" doc="share of the messages lost on that link, in [0, 1)"/>
  <arg name="link_on" value="$(eval not arg('nodelet') and (float(arg('link_delay_ms')) &gt; 0 or float(arg('link_loss')) &gt; 0))"/>
  <arg name="link_relay" value="$(eval arg('link_on') and arg('host') in ('all', 'compute'))"/>
  <arg name="link" value="$(eval 'link/' if arg('link_on') else '')"/>
  <arg name="keyframe_image_topic" value="$(eval 'geoyolo/keyframe_image/compressed' if arg('segment_jpeg') else 'geoyolo/keyframe_image')"/>
  <arg name="here_camera" value="$(eval arg('host') in ('all', 'camera'))"/>
  <arg name="here_compute" value="$(eval arg('host') in ('all', 'compute'))"/>
  <arg name="mapping_timeout_s" default="5.0"
       doc="split_mapping: local mapping silent this long while keyframes wait counts as lost (tracking goes on alone; 0: never)"/>
  <arg name="mapping_mode" value="$(eval 'remote' if arg('split_mapping') else ('lockstep' if arg('lockstep') else 'threaded'))"/>
  <arg name="slam_name" value="$(eval 'geoyolo_tracking' if arg('split_mapping') else 'geoyolo_slam')"/>
  <arg name="masks" value="$(eval ('keyframes' if arg('keyframe_masks') else 'sync') if arg('detection') else 'none')"/>

  <node if="$(eval arg('detection') and not arg('nodelet') and arg('here_compute'))" pkg="geoyolo_slam" type="detection_node"
        name="geoyolo_detection" output="screen">
    <param name="nice" value="$(arg background_nice)"/>
    <param name="model" value="$(arg model)"/>
    <param name="input_size" value="$(arg model_size)"/>
    <param name="classes" value="$(find geoyolo_slam)/config/classes.yaml"/>
    <param name="keyframes_only" value="$(arg keyframe_masks)"/>
    <remap from="$(arg keyframe_image_topic)" to="$(arg link)$(arg keyframe_image_topic)"/>
    <remap from="camera/rgb/image_color" to="$(arg link)camera/rgb/image_color"/>
    <remap from="geoyolo/masks" to="$(arg link)geoyolo/masks"/>
  </node>
  <!-- The slow, lossy link (link_delay_ms, link_loss): every topic between the two parts passes a relay on the
       compute side, into link/... there, and the masks back out of it. -->
  <group if="$(arg link_relay)">
    <node if="$(arg detection)" pkg="geoyolo_slam" type="link_relay_node" name="geoyolo_link_keyframe_image">
      <remap from="in" to="$(eval arg('keyframe_image_topic') if arg('keyframe_masks') else 'camera/rgb/image_color')"/>
      <remap from="out" to="$(eval 'link/' + (arg('keyframe_image_topic') if arg('keyframe_masks') else 'camera/rgb/image_color'))"/>
      <param name="delay_s" value="$(eval float(arg('link_delay_ms')) / 1000.0)"/>
      <param name="loss" value="$(arg link_loss)"/>
      <param name="nice" value="$(arg background_nice)"/>
      <param name="seed" value="1"/>
    </node>
    <node if="$(arg detection)" pkg="geoyolo_slam" type="link_relay_node" name="geoyolo_link_masks">
      <remap from="in" to="link/geoyolo/masks"/>
      <remap from="out" to="geoyolo/masks"/>
      <param name="delay_s" value="$(eval float(arg('link_delay_ms')) / 1000.0)"/>
      <param name="loss" value="$(arg link_loss)"/>
      <param name="nice" value="$(arg background_nice)"/>
      <param name="seed" value="2"/>
    </node>
    <node if="$(arg dense)" pkg="geoyolo_slam" type="link_relay_node" name="geoyolo_link_keyframe">
      <remap from="in" to="geoyolo/keyframe"/>
      <remap from="out" to="link/geoyolo/keyframe"/>
      <param name="delay_s" value="$(eval float(arg('link_delay_ms')) / 1000.0)"/>
      <param name="loss" value="$(arg link_loss)"/>
      <param name="nice" value="$(arg background_nice)"/>
      <param name="seed" value="3"/>
    </node>
    <node if="$(arg dense)" pkg="geoyolo_slam" type="link_relay_node" name="geoyolo_link_map_update">
      <remap from="in" to="geoyolo/map_update"/>
      <remap from="out" to="link/geoyolo/map_update"/>
      <param name="delay_s" value="$(eval float(arg('link_delay_ms')) / 1000.0)"/>
      <param name="loss" value="$(arg link_loss)"/>
      <param name="nice" value="$(arg background_nice)"/>
      <param name="seed" value="4"/>
    </node>
  </group>

  <node if="$(eval not arg('nodelet') and arg('here_camera'))" pkg="geoyolo_slam" type="slam_node" name="$(arg slam_name)"
        output="screen">
    <param name="config" value="$(arg config)"/>
    <param name="mapping_mode" value="$(arg mapping_mode)"/>
    <param name="remote_lockstep" value="$(arg lockstep)"/>
    <param name="mapping_timeout_s" value="$(arg mapping_timeout_s)"/>
    <param name="keyframe_images" value="$(arg keyframe_images)"/>
    <param name="segment_jpeg" value="$(arg segment_jpeg)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="masks" value="$(arg masks)"/>
    <param name="load_map" value="$(arg load_map)"/>
    <param name="localize_only" value="$(arg localize_only)"/>
    <param name="save_map" value="$(arg save_map)"/>
  </node>
  <!-- respawn: a local mapping node that dies is started again and carries on from the tracking node's map. -->
  <node if="$(eval arg('split_mapping') and not arg('nodelet') and arg('here_camera'))" pkg="geoyolo_slam" type="local_mapping_node"
        name="geoyolo_local_mapping" output="screen" respawn="true" respawn_delay="1">
    <param name="nice" value="$(arg mapping_nice)"/>
    <param name="config" value="$(arg config)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
  </node>
  <group if="$(arg nodelet)">
    <node pkg="nodelet" type="nodelet" name="geoyolo_manager" args="manager" output="screen"/>
    <node pkg="nodelet" type="nodelet" name="$(arg slam_name)" args="load geoyolo_slam/SlamNodelet geoyolo_manager" output="screen">
      <param name="config" value="$(arg config)"/>
      <param name="mapping_mode" value="$(arg mapping_mode)"/>
      <param name="remote_lockstep" value="$(arg lockstep)"/>
      <param name="mapping_timeout_s" value="$(arg mapping_timeout_s)"/>
      <param name="keyframe_images" value="$(arg keyframe_images)"/>
      <param name="segment_jpeg" value="$(arg segment_jpeg)"/>
      <param name="output_dir" value="$(arg output_dir)"/>
      <param name="masks" value="$(arg masks)"/>
      <param name="load_map" value="$(arg load_map)"/>
      <param name="localize_only" value="$(arg localize_only)"/>
      <param name="save_map" value="$(arg save_map)"/>
    </node>
    <node if="$(arg split_mapping)" pkg="nodelet" type="nodelet" name="geoyolo_local_mapping"
          args="load geoyolo_slam/LocalMappingNodelet geoyolo_manager" output="screen">
      <param name="config" value="$(arg config)"/>
      <param name="output_dir" value="$(arg output_dir)"/>
    </node>
    <node if="$(arg detection)" pkg="nodelet" type="nodelet" name="geoyolo_detection"
          args="load geoyolo_slam/DetectionNodelet geoyolo_manager" output="screen">
      <param name="model" value="$(arg model)"/>
      <param name="input_size" value="$(arg model_size)"/>
      <param name="classes" value="$(find geoyolo_slam)/config/classes.yaml"/>
      <param name="keyframes_only" value="$(arg keyframe_masks)"/>
    </node>
    <node if="$(arg dense)" pkg="nodelet" type="nodelet" name="geoyolo_dense_mapping"
          args="load geoyolo_slam/DenseNodelet geoyolo_manager" output="screen">
      <param name="config" value="$(arg config)"/>
      <param name="output_dir" value="$(arg output_dir)"/>
      <param name="load_map" value="$(arg load_map)"/>
      <param name="save_map" value="$(arg save_map)"/>
    </node>
  </group>
  <!-- respawn: a dense mapping node that dies is started again and re-fed by the tracking node with the newest
       keyframes it kept (~dense_replay_keyframes, 30). -->
  <node if="$(eval arg('dense') and not arg('nodelet') and arg('here_compute'))" pkg="geoyolo_slam" type="dense_mapping_node"
        name="geoyolo_dense_mapping" output="screen" respawn="true" respawn_delay="1">
    <remap from="geoyolo/keyframe" to="$(arg link)geoyolo/keyframe"/>
    <remap from="geoyolo/map_update" to="$(arg link)geoyolo/map_update"/>
    <param name="nice" value="$(arg background_nice)"/>
    <param name="config" value="$(arg config)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="load_map" value="$(arg load_map)"/>
    <param name="save_map" value="$(arg save_map)"/>
  </node>

  <node if="$(arg here_camera)" pkg="geoyolo_slam" type="player_node" name="geoyolo_player" output="screen" required="true">
    <param name="dataset" value="$(arg source)"/>
    <param name="config" value="$(arg config)"/>
    <param name="lockstep" value="$(arg lockstep)"/>
    <param name="rate" value="$(arg rate)"/>
    <param name="max_frames" value="$(arg max_frames)"/>
    <param name="wait_for_detection" value="$(arg detection)"/>
    <param name="detection_topic" value="$(arg link)geoyolo/masks"/>
  </node>

  <!-- Point picking and measurement: rviz's Publish Point tool on the static cloud. -->
  <node if="$(eval arg('measure') and arg('here_camera'))" pkg="geoyolo_slam" type="measure_node" name="geoyolo_measure" output="screen">
    <param name="output_file" value="$(eval arg('output_dir') + '/measurements.csv' if arg('output_dir') else '')"/>
  </node>
  <node if="$(eval arg('rviz') and arg('here_camera'))" pkg="rviz" type="rviz" name="rviz" args="-d $(find geoyolo_slam)/rviz/geoyolo.rviz"/>
</launch>
