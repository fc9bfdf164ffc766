// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <vector>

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
/// A Gaussian prior on the pose (a constant-velocity prediction): the
/// residual log(T_cw T_prior^-1) = (rotation, translation) weighted by
/// 1/sigma^2 per axis. It holds the pose where the features leave it free
/// (far static points only: a sideways shift and a turn that look alike).
struct PosePrior {
  Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();
  double inv_sigma2_rotation = 0;     ///< 1/rad^2
  double inv_sigma2_translation = 0;  ///< 1/m^2
};

int optimizePose(map::Frame& frame, const camera::PinholeCamera& cam, const features::ScaleInfo& scales,
                 const PosePrior* prior = nullptr);

/// One matched feature of a tracked frame, kept so that the frame's pose can
/// be optimized again later against the same map points where they are
/// then (Tracker::refineRecentFrames).
struct PoseObservation {
  map::MapPointPtr point;
  Eigen::Vector3d obs;  ///< u, v (undistorted pixels), u_right (<= 0: no depth)
  double info = 1;      ///< 1 / sigma^2 of the keypoint's pyramid level
};

/// The same optimization over kept observations, from T_cw and with the
/// points' current positions; points that are bad, excluded or not finite
/// are left out. Updates T_cw (unless the solution is not finite) and
/// returns the number of inliers.
int optimizePose(const std::vector<PoseObservation>& observations, const camera::PinholeCamera& cam,
                 Eigen::Isometry3d& T_cw, const PosePrior* prior = nullptr);

}  // namespace geoyolo::optimization
