// SPDX-License-Identifier: GPL-3.0-or-later
// local_mapping_node: local mapping on its own map replica as a plain ROS
// node (the nodelet is LocalMappingNodelet); the tracking side is slam_node
// with ~mapping_mode:=remote.
#include <ros/ros.h>

#include "geoyolo_slam/ros/mapping_ros.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "geoyolo_local_mapping");
  try {
    geoyolo::ros_io::MappingRos mapping(ros::NodeHandle(), ros::NodeHandle("~"));
    ros::spin();
    mapping.writeOutputs();  // after Ctrl-C: roscpp has stopped the callbacks
  } catch (const std::exception& e) {
    ROS_FATAL("geoyolo local mapping: %s", e.what());
    return 1;
  }
  return 0;
}
