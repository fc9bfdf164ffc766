// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ros/ros.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/static_transform_broadcaster.h>

#include <string>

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
class MapViewerRos {
 public:
  MapViewerRos(ros::NodeHandle nh, ros::NodeHandle pnh);

 private:
  /// Reads and publishes every file; throws geoyolo::Error naming the file.
  void load();
  bool onReload(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);

  ros::NodeHandle nh_, pnh_;
  std::string map_frame_, camera_frame_, cloud_path_, octomap_path_, trajectory_path_;
  bool octomap_required_ = false, trajectory_required_ = false;
  ros::Publisher cloud_pub_, voxels_pub_, path_pub_;
  ros::ServiceServer reload_srv_;
  tf2_ros::StaticTransformBroadcaster tf_broadcaster_;
};

}  // namespace geoyolo::ros_io
