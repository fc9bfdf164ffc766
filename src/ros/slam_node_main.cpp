// SPDX-License-Identifier: GPL-3.0-or-later
// slam_node: the SLAM as a plain ROS node (the nodelet is SlamNodelet);
// with ~mapping_mode:=remote, the tracking node beside local_mapping_node.
#include "geoyolo_slam/ros/node_main.h"
#include "geoyolo_slam/ros/slam_ros.h"

int main(int argc, char** argv) {
  return geoyolo::ros_io::runNode<geoyolo::ros_io::SlamRos>(argc, argv, "geoyolo_slam", "SLAM");
}
