// SPDX-License-Identifier: GPL-3.0-or-later
// slam_node: the SLAM as a plain ROS node (the nodelet is SlamNodelet).
#include <ros/ros.h>

#include "geoyolo_slam/ros/slam_ros.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "geoyolo_slam");
  try {
    geoyolo::ros_io::SlamRos slam(ros::NodeHandle(), ros::NodeHandle("~"));
    ros::spin();
    slam.writeOutputs();  // after Ctrl-C: roscpp has stopped the callbacks
  } catch (const std::exception& e) {
    ROS_FATAL("geoyolo: %s", e.what());
    return 1;
  }
  return 0;
}
