// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ros/ros.h>
#include <topic_tools/shape_shifter.h>

#include <condition_variable>
#include <mutex>
#include <thread>

#include "geoyolo_slam/common/delay_line.h"

namespace geoyolo::ros_io {

/// link_relay_node: republishes topic `in` on `out`, any message type, after
/// ~delay_s and losing a share ~loss of the messages (seed ~seed): a slow,
/// lossy link between two hosts, injected on the topics that cross it
/// (slam.launch `link_delay_ms:=`, `link_loss:=` with host:=compute; this
/// kernel has no netem). The messages are forwarded serialized, never
/// decoded. On shutdown it prints what it received, lost and delivered.
class LinkRelay {
 public:
  LinkRelay(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~LinkRelay();
  void writeOutputs();  ///< the summary line

 private:
  void onMessage(const topic_tools::ShapeShifter::ConstPtr& msg);
  void deliver();  ///< the publishing thread

  ros::NodeHandle nh_;
  std::string in_, out_;
  int queue_size_ = 100;
  bool latch_ = false;
  /// The output is advertised with the first message; delivery then waits
  /// up to ~connect_wait_s (2 s) for a subscriber to connect.
  double connect_wait_s_ = 2.0, advertised_at_ = 0;
  ros::Subscriber sub_;
  ros::Publisher pub_;
  std::mutex mutex_;
  std::condition_variable wake_;
  DelayLine<topic_tools::ShapeShifter::ConstPtr> line_;
  double delay_sum_s_ = 0;  ///< measured delay of the delivered messages
  bool stop_ = false, summarized_ = false;
  std::thread thread_;
};

}  // namespace geoyolo::ros_io
