// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ros/ros.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <exception>
#include <fstream>
#include <string>
#include <type_traits>
#include <utility>

namespace geoyolo::ros_io {

namespace detail {
template <typename T, typename = void>
struct HasWriteOutputs : std::false_type {};
template <typename T>
struct HasWriteOutputs<T, std::void_t<decltype(std::declval<T&>().writeOutputs())>> : std::true_type {};
}  // namespace detail

/// Runs this process below the others by `nice` (1-19): the nice value of
/// its threads and, when the process leads its own session (as roslaunch
/// starts every node), of its scheduler autogroup. With autogroups (the
/// kernel default on Debian and Ubuntu) a thread's nice value only orders it
/// against threads of the same session, so `nice -n` in a launch-prefix
/// leaves a background node an equal share of the CPU against tracking.
/// A node started from a shell (rosrun) shares the shell's autogroup, which
/// is left alone. Returns what was set, for the log; throws nothing.
inline std::string lowerPriority(int nice) {
  std::string done;
  if (setpriority(PRIO_PROCESS, 0, nice) == 0) {
    done = "threads at nice " + std::to_string(nice);
  } else {
    done = std::string("threads unchanged (") + std::strerror(errno) + ")";
  }
  if (getsid(0) != getpid()) return done + ", autogroup shared with the shell: unchanged";
  std::ofstream group("/proc/self/autogroup");
  if (!group) return done + ", no autogroup (kernel without it)";
  group << nice;
  group.flush();
  return done + (group ? ", autogroup at nice " + std::to_string(nice) : ", autogroup unchanged (write refused)");
}

/// SIGTERM and SIGHUP end the node as Ctrl-C does (roscpp itself handles
/// SIGINT only, and `kill`, `timeout` or a closed terminal killed the node
/// before it wrote its outputs). Call after ros::init.
inline void shutDownOnTermAndHup() {
  for (const int sig : {SIGTERM, SIGHUP}) std::signal(sig, [](int) { ros::requestShutdown(); });
}

/// main() of a plain ROS node around one of the wrappers (SlamRos,
/// MappingRos, DenseRos, DetectionRos; their nodelets are HostNodelet):
/// lowers its priority by ~nice (0: none), builds it, spins, and after
/// Ctrl-C (roscpp has stopped the callbacks) writes its outputs. A bad
/// configuration ends the node with exit code 1.
template <typename Wrapper>
int runNode(int argc, char** argv, const char* node_name, const char* what) {
  ros::init(argc, argv, node_name);
  shutDownOnTermAndHup();
  // The handles outlive the wrapper, so roscpp is still up when the fatal
  // message of a failed start is logged (the last handle's end shuts it down).
  ros::NodeHandle nh, pnh("~");
  int nice = 0;
  pnh.param("nice", nice, 0);
  if (nice > 0) {
    ROS_INFO("geoyolo %s: %s", what, lowerPriority(std::min(nice, 19)).c_str());
  } else if (nice < 0) {
    ROS_WARN("geoyolo %s: ~nice %d ignored (only lowering the priority is supported)", what, nice);
  }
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
