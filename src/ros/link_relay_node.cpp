// SPDX-License-Identifier: GPL-3.0-or-later
// link_relay_node: a delayed, lossy link between two hosts on one topic; see
// LinkRelay.
#include "geoyolo_slam/ros/link_relay.h"
#include "geoyolo_slam/ros/node_main.h"

int main(int argc, char** argv) {
  return geoyolo::ros_io::runNode<geoyolo::ros_io::LinkRelay>(argc, argv, "geoyolo_link_relay", "link relay");
}
