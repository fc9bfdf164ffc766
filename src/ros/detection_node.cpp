// SPDX-License-Identifier: GPL-3.0-or-later
// detection_node: YOLOv8-seg masks as a plain ROS node (the nodelet is
// geoyolo_slam/DetectionNodelet); see DetectionRos.
#include <ros/ros.h>

#include "geoyolo_slam/ros/detection_ros.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "geoyolo_detection");
  try {
    geoyolo::ros_io::DetectionRos detection(ros::NodeHandle(), ros::NodeHandle("~"));
    ros::spin();
  } catch (const std::exception& e) {
    ROS_FATAL("geoyolo detection: %s", e.what());
    return 1;
  }
  return 0;
}
