// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <geoyolo_slam/DenseKeyframe.h>
#include <geoyolo_slam/MapUpdate.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <std_srvs/Trigger.h>

#include <memory>
#include <mutex>
#include <string>

#include "geoyolo_slam/dense/dense_mapper.h"

namespace geoyolo::ros_io {

/// The dense_mapping node (docs/architecture.md 8, 11): geoyolo/keyframe and
/// geoyolo/map_update in; geoyolo/static_cloud (PointCloud2, map frame,
/// rate-limited) and geoyolo/occupied_voxels (OctoMap as a cube-list marker)
/// out; static_cloud.ply/.pcd and static_map.bt written to ~output_dir on
/// shutdown (Ctrl-C included).
///
/// geoyolo/dense_mapping/save (std_srvs/Trigger) writes the same files now,
/// mid-run, and answers what it wrote or why it could not. It is served by
/// a thread of its own: a node keyframes behind (it runs below tracking)
/// still answers after the keyframe in hand, not after its whole backlog.
///
/// Params: ~config (YAML with camera: and an optional dense: section),
/// ~output_dir, ~publish_period_s (2.0), ~map_frame ("map").
class DenseRos {
 public:
  DenseRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~DenseRos();
  void writeOutputs();

 private:
  void onKeyframe(const geoyolo_slam::DenseKeyframeConstPtr& msg);
  void onMapUpdate(const geoyolo_slam::MapUpdateConstPtr& msg);
  void onTimer(const ros::TimerEvent&);
  bool onSave(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);

  ros::NodeHandle nh_, pnh_;
  std::unique_ptr<dense::DenseMapper> mapper_;
  std::string map_frame_, output_dir_;
  std::string save_map_;  ///< ~save_map: the static cloud goes beside it at shutdown
  ros::Subscriber keyframe_sub_, update_sub_;
  ros::Publisher cloud_pub_, voxels_pub_;
  ros::Timer timer_;
  ros::ServiceServer save_srv_;
  std::mutex mutex_;  ///< the mapper and the counters: the save thread beside the callbacks
  bool dirty_ = false, outputs_written_ = false;
  size_t received_ = 0, rejected_ = 0;
  ros::CallbackQueue save_queue_;
  std::unique_ptr<ros::AsyncSpinner> save_spinner_;  ///< last: stopped before the rest goes
};

}  // namespace geoyolo::ros_io
