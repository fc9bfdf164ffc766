// SPDX-License-Identifier: GPL-3.0-or-later
// detection_node: YOLOv8-seg masks as a plain ROS node (the nodelet is
// geoyolo_slam/DetectionNodelet); see DetectionRos.
#include "geoyolo_slam/ros/detection_ros.h"
#include "geoyolo_slam/ros/node_main.h"

int main(int argc, char** argv) {
  return geoyolo::ros_io::runNode<geoyolo::ros_io::DetectionRos>(argc, argv, "geoyolo_detection", "detection");
}
