// SPDX-License-Identifier: GPL-3.0-or-later
// dense_mapping_node: the dense static map as a plain ROS node (the nodelet
// is DenseNodelet).
#include "geoyolo_slam/ros/dense_ros.h"
#include "geoyolo_slam/ros/node_main.h"

int main(int argc, char** argv) {
  return geoyolo::ros_io::runNode<geoyolo::ros_io::DenseRos>(argc, argv, "geoyolo_dense_mapping", "dense");
}
