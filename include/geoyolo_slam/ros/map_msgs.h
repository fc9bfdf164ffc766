// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ros/time.h>
#include <sensor_msgs/PointCloud2.h>
#include <visualization_msgs/Marker.h>

#include <string>

#include "geoyolo_slam/dense/dense_mapper.h"

namespace octomap {
class OcTree;
}

namespace geoyolo::ros_io {

/// The static cloud as PointCloud2 (x, y, z float32, packed rgb).
sensor_msgs::PointCloud2 cloudToMsg(const dense::Cloud& cloud, const std::string& frame, const ros::Time& stamp);

/// A PointCloud2 with float32 x, y, z (and optionally packed rgb) as a PCL
/// cloud, in the message's frame. Throws geoyolo::Error naming `what` when a
/// field is missing or the data is shorter than width x height points.
dense::Cloud cloudFromMsg(const sensor_msgs::PointCloud2& msg, const std::string& what);

/// The OctoMap's occupied leaves as one cube-list marker (ns "occupied").
visualization_msgs::Marker occupiedVoxelsMarker(const octomap::OcTree& tree, const std::string& frame,
                                                const ros::Time& stamp);

}  // namespace geoyolo::ros_io
