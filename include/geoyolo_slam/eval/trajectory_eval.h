// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "geoyolo_slam/io/trajectory_io.h"

namespace geoyolo::eval {

/// Summary of a set of errors (metres). std is the population standard
/// deviation, as numpy and evo report it.
struct ErrorStats {
  size_t count = 0;
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0, sse = 0;
};

ErrorStats computeStats(std::vector<double> errors);

/// Index pairs (groundtruth, estimate) of poses closer in time than max_dt.
/// Follows evo's `associate_trajectories`: each pose of the shorter
/// trajectory takes the nearest pose of the longer one (ties to the earlier),
/// so figures agree with `evo_ape tum gt est -a --t_max_diff`.
struct Association {
  std::vector<size_t> gt_index;
  std::vector<size_t> est_index;
  size_t size() const { return gt_index.size(); }
};

Association associateTrajectories(const io::Trajectory& groundtruth,
                                  const io::Trajectory& estimate, double max_dt);

/// Rigid transform T (no scale) minimising sum |dst_i - T src_i|^2
/// (Umeyama 1991, through Eigen::umeyama). Needs >= 3 non-collinear points;
/// throws geoyolo::Error otherwise.
Eigen::Isometry3d alignRigid(const std::vector<Eigen::Vector3d>& src,
                             const std::vector<Eigen::Vector3d>& dst);

struct EvaluationOptions {
  double max_dt_s = 0.02;     ///< association tolerance
  double rpe_delta_s = 1.0;   ///< RPE pose-pair spacing (translation drift per second)
};

struct EvaluationResult {
  ErrorStats ate;              ///< absolute trajectory error after SE(3) alignment
  ErrorStats rpe;              ///< relative translation error over rpe_delta_s
  size_t matched = 0;          ///< associated pose pairs
  size_t estimate_poses = 0;
  size_t groundtruth_poses = 0;
  size_t unmatched_estimate = 0;  ///< estimate poses with no groundtruth within max_dt
  Eigen::Isometry3d alignment = Eigen::Isometry3d::Identity();  ///< maps estimate into gt frame
  std::vector<double> ate_errors;  ///< per matched pair, in estimate order
  std::vector<double> ate_stamps;  ///< the estimate stamp of each ate_errors entry
};

/// ATE (SE(3) Umeyama alignment of the estimate onto the groundtruth) and
/// RPE. Throws geoyolo::Error when fewer than 3 poses associate, naming the
/// stamps ranges so the user sees which file does not overlap.
EvaluationResult evaluateTrajectory(const io::Trajectory& groundtruth,
                                    const io::Trajectory& estimate,
                                    const EvaluationOptions& options);

/// Bonn RGB-D Dynamic groundtruth gives the mocap marker pose; the camera
/// pose is T_cam = inv(T_ROS) * T_gt * T_ROS * T_M (dataset README), with
/// T_M's rotation projected onto SO(3) by SVD.
io::Trajectory bonnMarkerToCamera(const io::Trajectory& marker_poses);
Eigen::Isometry3d bonnMarkerToCameraTransform();  ///< T_M, orthonormalised

/// JSON object `{"ate": {...}, "rpe": {...}, "matched": N, ...}`.
std::string toJson(const EvaluationResult& result, const std::string& groundtruth_convention);

}  // namespace geoyolo::eval
