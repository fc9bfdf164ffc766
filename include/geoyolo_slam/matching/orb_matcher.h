// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <utility>
#include <vector>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/map/frame.h"
#include "geoyolo_slam/map/keyframe.h"

namespace geoyolo::matching {

/// Hamming thresholds of ORB-SLAM: a match needs <= kDistHigh bits (<= kDistLow
/// for new-point creation and fusion, where a wrong match costs more).
constexpr int kDistHigh = 100;
constexpr int kDistLow = 50;

/// A local-map point predicted to be visible in a frame.
struct ProjectedPoint {
  map::MapPointPtr point;
  float u = 0, v = 0, u_right = -1;
  int level = 0;
  float view_cos = 1;
};

/// Checks frustum, scale range and viewing angle (cos >= min_view_cos) of a
/// map point in a frame with pose T_cw, and predicts its projection.
bool predictProjection(const map::MapPoint& mp, const Eigen::Isometry3d& T_cw,
                       const camera::PinholeCamera& cam, const features::ScaleInfo& scales,
                       float min_view_cos, ProjectedPoint& out);

/// Tracking against the last frame: projects its matched map points with
/// current.T_cw, searches within radius * scale(level) and keeps the best
/// descriptor match (<= kDistHigh) with rotation consistency.
int searchByProjection(map::Frame& current, const map::Frame& last, float radius,
                       const camera::PinholeCamera& cam, const features::ScaleInfo& scales);

/// Tracking against the local map: matches predicted points that the frame
/// has no match for yet (ratio test 0.8 between the two best candidates).
int searchLocalPoints(map::Frame& frame, const std::vector<ProjectedPoint>& points, float radius,
                      const features::ScaleInfo& scales);

/// Appearance-only matching (no pose prior) of a keyframe's map points
/// against all frame features: best / second best ratio < ratio, rotation
/// consistency. Used after tracking loss (reference keyframe, relocalization).
/// Returns the number of matches written into frame.map_points.
int searchByDescriptors(const map::KeyFrame& kf, map::Frame& frame, float ratio);

/// Epipolar distance (pixels) of x2 from the line F21 x1 (docs/architecture.md 5.1).
double epipolarDistance(const Eigen::Matrix3d& F21, const Eigen::Vector2d& x1, const Eigen::Vector2d& x2);
/// F21 = K^-T [t21]x R21 K^-1 for the relative pose T_21 (camera 1 -> camera 2).
Eigen::Matrix3d fundamental(const Eigen::Isometry3d& T_21, const camera::PinholeCamera& cam);

/// Pairs of unmatched keypoints (k1 index, k2 index) consistent with the
/// epipolar geometry, for triangulation of new map points.
std::vector<std::pair<size_t, size_t>> searchForTriangulation(const map::KeyFrame& k1, const map::KeyFrame& k2,
                                                              const camera::PinholeCamera& cam,
                                                              const features::ScaleInfo& scales);

/// Projects map points into kf; each one either fuses with the point kf
/// already has at the matched keypoint (the one with fewer observations is
/// replaced) or becomes a new observation. Returns the number fused/added.
int fuse(const map::KeyFramePtr& kf, const std::vector<map::MapPointPtr>& points,
         const camera::PinholeCamera& cam, const features::ScaleInfo& scales, float radius);

}  // namespace geoyolo::matching
