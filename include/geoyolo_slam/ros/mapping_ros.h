// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <geoyolo_slam/Keyframe.h>
#include <geoyolo_slam/LoopEvent.h>
#include <ros/ros.h>

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/mapping/mapping_server.h"
#include "geoyolo_slam/system/slam_config.h"

namespace geoyolo::ros_io {

/// The ROS face of local mapping on its own map replica (docs/architecture.md 11): the
/// local_mapping node / LocalMappingNodelet. Takes the tracking node's
/// keyframes on geoyolo/tracking/keyframe (in order, none dropped), runs
/// point creation, fusion, culling and local BA, and publishes what changed
/// on geoyolo/map_update (tracking's replica and the dense mapper read it)
/// and the sparse map on geoyolo/map_points. Writes mapping_timing.csv to
/// ~output_dir on shutdown.
///
/// Starting mid-run (respawned after a crash, or after it missed or refused
/// a keyframe): a keyframe that does not follow the last one it answered
/// makes it ask the tracking node for its whole map replica
/// (geoyolo/tracking/map_snapshot), load it and carry on from there.
///
/// Threading: one keyframe at a time (a mutex around the server, so a
/// multi-threaded nodelet manager cannot interleave two).
class MappingRos {
 public:
  /// Throws geoyolo::Error (with the parameter named) on a bad configuration.
  MappingRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~MappingRos();
  void writeOutputs();

 private:
  void onKeyframe(const geoyolo_slam::KeyframeConstPtr& msg);
  /// Loads tracking's map; false (logged) when the tracking node does not answer.
  bool resynchronise(const std::string& reason);

  ros::NodeHandle nh_, pnh_;
  system::SlamConfig config_;
  TimingLog timing_;
  std::unique_ptr<camera::PinholeCamera> camera_;
  std::unique_ptr<mapping::MappingServer> server_;
  std::mutex mutex_;
  std::string map_frame_, output_dir_;
  double map_points_period_s_ = 1.0;
  ros::Time last_points_pub_;
  ros::Subscriber keyframe_sub_;
  ros::Publisher update_pub_, points_pub_, loop_pub_, loop_marker_pub_;
  std::vector<geoyolo_slam::LoopEvent> loops_;  ///< published so far (the marker shows them all)
  size_t refused_ = 0, skipped_ = 0;
  uint64_t snapshot_newest_ = 0;  ///< keyframes up to this one came in the last snapshot
  bool outputs_written_ = false;
};

}  // namespace geoyolo::ros_io
