// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ros/ros.h>

#include <exception>
#include <type_traits>
#include <utility>

namespace geoyolo::ros_io {

namespace detail {
template <typename T, typename = void>
struct HasWriteOutputs : std::false_type {};
template <typename T>
struct HasWriteOutputs<T, std::void_t<decltype(std::declval<T&>().writeOutputs())>> : std::true_type {};
}  // namespace detail

/// main() of a plain ROS node around one of the wrappers (SlamRos,
/// MappingRos, DenseRos, DetectionRos; their nodelets are HostNodelet):
/// builds it, spins, and after Ctrl-C (roscpp has stopped the callbacks)
/// writes its outputs. A bad configuration ends the node with exit code 1.
template <typename Wrapper>
int runNode(int argc, char** argv, const char* node_name, const char* what) {
  ros::init(argc, argv, node_name);
  // The handles outlive the wrapper, so roscpp is still up when the fatal
  // message of a failed start is logged (the last handle's end shuts it down).
  ros::NodeHandle nh, pnh("~");
  try {
    Wrapper wrapper(nh, pnh);
    ros::spin();
    if constexpr (detail::HasWriteOutputs<Wrapper>::value) wrapper.writeOutputs();
  } catch (const std::exception& e) {
    ROS_FATAL("geoyolo %s: %s", what, e.what());
    return 1;
  }
  return 0;
}

}  // namespace geoyolo::ros_io
