// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/optimization/pose_graph.h"

#include <ceres/ceres.h>

#include <array>

namespace geoyolo::optimization {

namespace {

struct RelativePoseError {
  RelativePoseError(const Eigen::Isometry3d& T_ij, double weight)
      : q_inv(Eigen::Quaterniond(T_ij.rotation()).conjugate()), t(T_ij.translation()), w(weight) {}

  template <typename T>
  bool operator()(const T* qi, const T* ti, const T* qj, const T* tj, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Qi(qi), Qj(qj);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> Ti(ti), Tj(tj);
    const Eigen::Quaternion<T> Qij = Qi * Qj.conjugate();
    const Eigen::Matrix<T, 3, 1> tij = Ti - Qij * Tj;
    const Eigen::Quaternion<T> Qm = q_inv.cast<T>();
    const Eigen::Quaternion<T> Qe = Qm * Qij;
    const Eigen::Matrix<T, 3, 1> te = Qm * (tij - t.cast<T>());
    // q and -q are the same rotation: the residual takes the one near identity.
    const T s = Qe.w() < T(0) ? T(-2.0 * w) : T(2.0 * w);
    for (int k = 0; k < 3; ++k) {
      r[k] = T(w) * te[k];
      r[3 + k] = s * Qe.vec()[k];
    }
    return true;
  }

  Eigen::Quaterniond q_inv;
  Eigen::Vector3d t;
  double w;
};

}  // namespace

PoseGraphStats optimizePoseGraph(std::vector<Eigen::Isometry3d>& poses, const std::vector<char>& fixed,
                                 const std::vector<PoseGraphEdge>& edges, int max_iterations, int threads) {
  PoseGraphStats stats;
  const size_t n = poses.size();
  std::vector<std::array<double, 4>> q(n);
  std::vector<std::array<double, 3>> t(n);
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Quaterniond Q(poses[k].rotation());
    q[k] = {Q.x(), Q.y(), Q.z(), Q.w()};  // Eigen's storage order
    t[k] = {poses[k].translation().x(), poses[k].translation().y(), poses[k].translation().z()};
  }
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  ceres::EigenQuaternionManifold quaternion;
  std::vector<char> used(n, 0);
  for (const PoseGraphEdge& e : edges) {
    if (e.i >= n || e.j >= n || e.i == e.j) continue;
    auto* cost = new ceres::AutoDiffCostFunction<RelativePoseError, 6, 4, 3, 4, 3>(new RelativePoseError(e.T_ij, e.weight));
    problem.AddResidualBlock(cost, nullptr, q[e.i].data(), t[e.i].data(), q[e.j].data(), t[e.j].data());
    used[e.i] = used[e.j] = 1;
  }
  for (size_t k = 0; k < n; ++k) {
    if (!used[k]) continue;
    problem.SetManifold(q[k].data(), &quaternion);
    if (fixed[k]) {
      problem.SetParameterBlockConstant(q[k].data());
      problem.SetParameterBlockConstant(t[k].data());
    }
  }
  if (problem.NumResidualBlocks() == 0) return stats;
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  options.max_num_iterations = max_iterations;
  options.num_threads = threads;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  stats.iterations = static_cast<int>(summary.iterations.size());
  stats.initial_cost = summary.initial_cost;
  stats.final_cost = summary.final_cost;
  bool finite = summary.IsSolutionUsable();
  for (size_t k = 0; k < n && finite; ++k) {
    for (double v : q[k]) finite = finite && std::isfinite(v);
    for (double v : t[k]) finite = finite && std::isfinite(v);
  }
  stats.usable = finite;
  if (!finite) return stats;
  for (size_t k = 0; k < n; ++k) {
    if (!used[k] || fixed[k]) continue;
    const Eigen::Quaterniond Q(q[k][3], q[k][0], q[k][1], q[k][2]);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Q.normalized().toRotationMatrix();
    T.translation() = Eigen::Vector3d(t[k][0], t[k][1], t[k][2]);
    poses[k] = T;
  }
  return stats;
}

}  // namespace geoyolo::optimization
