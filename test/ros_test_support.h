// SPDX-License-Identifier: GPL-3.0-or-later
// Helpers of the rostest gtests (ROS headers; the core tests use test_support.h).
#pragma once

#include <ros/ros.h>

#include <functional>

namespace geoyolo::test {

/// Spins the global callback queue until `done` returns true or `seconds` pass.
inline void waitFor(const std::function<bool()>& done, double seconds) {
  const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(seconds);
  while (!done() && ros::WallTime::now() < until) {
    ros::spinOnce();
    ros::WallDuration(0.005).sleep();
  }
}

}  // namespace geoyolo::test
