<?xml version="1.0"?>
<package format="2">
  <name>geoyolo_slam</name>
  <version>0.1.0</version>
  <description>
    GeoYOLO-SLAM: RGB-D SLAM for indoor dynamic scenes. Decides from multi-view
    geometry which segmented objects move, keeps a Bayesian moving probability
    per map point and builds a static dense map.
  </description>
  <maintainer email="geoyolo-slam@users.noreply.invalid">GeoYOLO-SLAM developers</maintainer>
  <license>GPL-3.0-or-later</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <exec_depend>message_runtime</exec_depend>

  <depend>roscpp</depend>
  <depend>rosbag</depend>
  <depend>rosbag_storage</depend>
  <depend>rostime</depend>
  <depend>roscpp_serialization</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>libpcl-all-dev</depend>
  <depend>octomap</depend>
  <depend>tf2_msgs</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_eigen</depend>
  <depend>std_srvs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>message_filters</depend>
  <depend>nodelet</depend>
  <depend>pluginlib</depend>
  <depend>eigen</depend>
  <depend>yaml-cpp</depend>

  <depend>roslib</depend>
  <depend>topic_tools</depend>
  <depend>rviz</depend>
  <test_depend>rostest</test_depend>
  <test_depend>gtest</test_depend>

  <export>
    <nodelet plugin="${prefix}/nodelet_plugins.xml"/>
    <rviz plugin="${prefix}/rviz_plugins.xml"/>
  </export>
</package>
