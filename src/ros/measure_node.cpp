// SPDX-License-Identifier: GPL-3.0-or-later
// measure_node: point picking and distance measurement on the static cloud
// in rviz (docs/architecture.md 9).
#include "geoyolo_slam/ros/measure_ros.h"
#include "geoyolo_slam/ros/node_main.h"

int main(int argc, char** argv) {
  return geoyolo::ros_io::runNode<geoyolo::ros_io::MeasureRos>(argc, argv, "geoyolo_measure", "measure");
}
