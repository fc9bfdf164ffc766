// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/map/frame.h"

namespace geoyolo::optimization {

/// Pose-only bundle adjustment of a frame against its matched map points
/// (ORB-SLAM's PoseOptimization): Levenberg-Marquardt on the 6 pose
/// parameters with analytic Jacobians (a left perturbation of T_cw), at most
/// 10 iterations per round, Huber kernel by reweighting, information
/// 1/sigma^2 of the keypoint's pyramid level, four rounds; after each round
/// matches whose chi-square exceeds 7.815 (3 dof, RGB-D) / 5.991 (2 dof) are
/// marked outliers and left out of the next round (and re-admitted if they
/// fit again). Map points are fixed.
/// Updates frame.T_cw and frame.outlier; returns the number of inliers. A
/// solution that is not finite is rejected: T_cw stays, 0 is returned.
int optimizePose(map::Frame& frame, const camera::PinholeCamera& cam, const map::ScaleInfo& scales);

}  // namespace geoyolo::optimization
