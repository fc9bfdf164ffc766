// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ros/ros.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/static_transform_broadcaster.h>

#include <atomic>
#include <string>
#include <thread>

namespace geoyolo::ros_io {

/// The map viewer node: shows a finished run's outputs in rviz, where the
/// measure node can pick and measure on them (a run's launch ends with its
/// player). Loads the static cloud (.ply / .pcd), the OctoMap (.bt) and the
/// trajectory (TUM) and publishes them latched, as the live nodes do:
/// geoyolo/static_cloud, geoyolo/occupied_voxels, geoyolo/path (frame ~map_frame).
///
/// Params: ~dir (a run's output folder: static_cloud.ply, static_map.bt and
/// trajectory.txt in it, the last two optional), or ~cloud, ~octomap,
/// ~trajectory (files; each overrides the folder's); ~map_frame ("map"),
/// ~camera_frame ("camera": a static tf at the trajectory's last pose).
/// A file that is named but missing or unreadable ends the node with a
/// message naming it. geoyolo/map_viewer/reload (std_srvs/Trigger) reads the
/// files again.
///
/// A cloud over ~large_cloud_mb (256) is shown at once as a preview of
/// ~preview_points (200 000) read by seeking, then refined in the background
/// from its level-of-detail cache (`<cloud>.lod`, built once): each level up
/// to ~max_display_points (4 000 000) is published in turn, and
/// geoyolo/static_cloud_source (latched std_msgs/String) names the file so
/// that the measure node picks from its full resolution (docs/archive.md).
class MapViewerRos {
 public:
  MapViewerRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~MapViewerRos();

 private:
  /// Reads and publishes every file; throws geoyolo::Error naming the file.
  void load();
  bool onReload(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  /// The preview now, the levels from a thread; false for a cloud small enough to load whole.
  bool loadLarge(const ros::Time& stamp);
  void stopRefining();

  ros::NodeHandle nh_, pnh_;
  std::string map_frame_, camera_frame_, cloud_path_, octomap_path_, trajectory_path_;
  bool octomap_required_ = false, trajectory_required_ = false;
  ros::Publisher cloud_pub_, voxels_pub_, path_pub_, source_pub_;
  double large_cloud_mb_ = 256;
  int preview_points_ = 200'000, max_display_points_ = 4'000'000;
  std::thread refine_;
  std::atomic<bool> stop_{false};
  ros::ServiceServer reload_srv_;
  tf2_ros::StaticTransformBroadcaster tf_broadcaster_;
};

}  // namespace geoyolo::ros_io
