// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "geoyolo_slam/features/feature_set.h"
#include "geoyolo_slam/map/keyframe.h"
#include "geoyolo_slam/map/map_point.h"
#include "geoyolo_slam/map/tracked_object.h"

namespace geoyolo::map {

/// A tracked image: its features, the map points matched to them (with an
/// outlier flag from pose optimization) and its pose estimate.
struct Frame {
  uint64_t id = 0;
  double stamp = 0.0;
  features::FeatureSet features;
  std::vector<MapPointPtr> map_points;
  std::vector<char> outlier;
  Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();  ///< world -> camera
  KeyFramePtr reference;  ///< keyframe whose map points the frame tracked most
  std::vector<TrackedObject> objects;

  size_t size() const { return features.size(); }
  Eigen::Vector3d cameraCenter() const { return T_cw.inverse().translation(); }
  int countTracked() const {
    int n = 0;
    for (size_t i = 0; i < map_points.size(); ++i) n += (map_points[i] && !outlier[i]) ? 1 : 0;
    return n;
  }
};

}  // namespace geoyolo::map
