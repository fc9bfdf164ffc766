// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <vector>

namespace geoyolo::optimization {

/// A relative-pose constraint between keyframes i and j: T_ij = T_iw * T_jw^-1
/// (camera j -> camera i), as measured.
struct PoseGraphEdge {
  size_t i = 0, j = 0;
  Eigen::Isometry3d T_ij = Eigen::Isometry3d::Identity();
  double weight = 1.0;
};

struct PoseGraphStats {
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;
  bool usable = false;  ///< the solver finished with finite poses
};

/// SE(3) pose-graph optimization (the essential graph of loop correction,
/// RGB-D: no scale): poses are world -> camera, changed in place except the
/// fixed ones. The residual of an edge is the translation and twice the
/// vector part of the quaternion of T_ij_measured^-1 * T_iw * T_jw^-1.
/// Ceres, Levenberg-Marquardt, sparse normal Cholesky (SuiteSparse).
PoseGraphStats optimizePoseGraph(std::vector<Eigen::Isometry3d>& poses, const std::vector<char>& fixed,
                                 const std::vector<PoseGraphEdge>& edges, int max_iterations = 20, int threads = 1);

}  // namespace geoyolo::optimization
