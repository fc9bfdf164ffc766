// SPDX-License-Identifier: GPL-3.0-or-later
// local_mapping_node: local mapping on its own map replica as a plain ROS
// node (the nodelet is LocalMappingNodelet); the tracking side is slam_node
// with ~mapping_mode:=remote.
#include "geoyolo_slam/ros/mapping_ros.h"
#include "geoyolo_slam/ros/node_main.h"

int main(int argc, char** argv) {
  return geoyolo::ros_io::runNode<geoyolo::ros_io::MappingRos>(argc, argv, "geoyolo_local_mapping", "local mapping");
}
