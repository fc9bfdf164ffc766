// SPDX-License-Identifier: GPL-3.0-or-later
// map_viewer_node: a finished run's static cloud, OctoMap and trajectory in
// rviz (docs/architecture.md 9: files, point picking on a saved map).
#include "geoyolo_slam/ros/map_viewer_ros.h"
#include "geoyolo_slam/ros/node_main.h"

int main(int argc, char** argv) {
  return geoyolo::ros_io::runNode<geoyolo::ros_io::MapViewerRos>(argc, argv, "geoyolo_map_viewer", "map viewer");
}
