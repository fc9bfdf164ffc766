// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <geometry_msgs/PointStamped.h>
#include <ros/ros.h>
#include <std_msgs/String.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <string>

#include "geoyolo_slam/dense/point_picker.h"

namespace geoyolo::ros_io {

/// The measure node (docs/architecture.md 9, point picking and measurement): rviz's
/// "Publish Point" tool publishes `clicked_point`; each click snaps to the
/// nearest point of `geoyolo/static_cloud` within ~snap_radius_m, is logged
/// with its x, y, z in the map frame and its distance to the previous pick
/// and published as `geoyolo/measurement/picked` (PointStamped) and as
/// markers (`geoyolo/measurement/markers`: the picks, the polyline, each
/// segment's length). `geoyolo/measurement/reset` (std_srvs/Trigger) starts
/// a new measurement. ~output_file (CSV, optional) is rewritten atomically
/// after every pick and on shutdown.
///
/// Params: ~map_frame ("map"), ~snap_radius_m (0.05), ~output_file (""),
/// ~tf_timeout_s (0.2), ~marker_size_m (0.06: sphere diameter; labels are twice
/// as tall).
class MeasureRos {
 public:
  MeasureRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  void writeOutputs();

 private:
  void onClick(const geometry_msgs::PointStampedConstPtr& msg);
  void onCloud(const sensor_msgs::PointCloud2ConstPtr& msg);
  /// geoyolo/static_cloud_source: the file of a large cloud the map viewer
  /// shows a preview of; picks then snap to its full resolution ("" : none).
  void onSource(const std_msgs::StringConstPtr& msg);
  bool onReset(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  /// The transform from `frame` to the map frame at `stamp`; false (and a
  /// warning naming both frames) when tf does not have it.
  bool toMap(const std::string& frame, const ros::Time& stamp, Eigen::Isometry3d& T_map_frame, const char* what);
  void publishMarkers();

  ros::NodeHandle nh_, pnh_;
  dense::PointPicker picker_;
  std::string map_frame_, output_file_;
  double tf_timeout_s_ = 0.2, marker_size_m_ = 0.06;
  tf2_ros::Buffer tf_buffer_;
  tf2_ros::TransformListener tf_listener_;
  ros::Subscriber click_sub_, cloud_sub_, source_sub_;
  ros::Publisher picked_pub_, markers_pub_;
  ros::ServiceServer reset_srv_;
};

}  // namespace geoyolo::ros_io
