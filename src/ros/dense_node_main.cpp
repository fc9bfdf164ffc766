// SPDX-License-Identifier: GPL-3.0-or-later
// dense_mapping_node: the dense static map as a plain ROS node (the nodelet
// is DenseNodelet).
#include <ros/ros.h>

#include "geoyolo_slam/ros/dense_ros.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "geoyolo_dense_mapping");
  try {
    geoyolo::ros_io::DenseRos dense(ros::NodeHandle(), ros::NodeHandle("~"));
    ros::spin();
    dense.writeOutputs();  // after Ctrl-C: roscpp has stopped the callbacks
  } catch (const std::exception& e) {
    ROS_FATAL("geoyolo dense: %s", e.what());
    return 1;
  }
  return 0;
}
