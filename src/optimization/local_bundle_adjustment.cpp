// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/optimization/local_bundle_adjustment.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <unordered_map>

#include <Eigen/Geometry>

#include "geoyolo_slam/common/rotation.h"
#include "geoyolo_slam/optimization/reprojection_error.h"

namespace geoyolo::optimization {

namespace {

constexpr double kChi2Stereo = 7.815;
constexpr double kChi2Mono = 5.991;
constexpr size_t kMaxDenseSchurPoses = 60;

struct BaObservation {
  size_t kf_slot, point_slot, feature_index;
  Observation obs;
  bool stereo;
  ceres::ResidualBlockId block = nullptr;
};

// Pose parameters of the solve: R_cw row-major (9) and t_cw (3). The
// rotation is stored as a matrix, so no residual evaluation computes a
// rotation from angles.
constexpr int kPoseSize = 12;
using PoseParams = std::array<double, kPoseSize>;
using RowMajor3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

PoseParams toPoseParams(const Eigen::Isometry3d& T) {
  PoseParams p;
  Eigen::Map<RowMajor3> R(p.data());
  Eigen::Map<Eigen::Vector3d> t(p.data() + 9);
  R = T.rotation();
  t = T.translation();
  return p;
}

Eigen::Isometry3d fromPoseParams(const PoseParams& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Map<const RowMajor3>(p.data());
  T.translation() = Eigen::Map<const Eigen::Vector3d>(p.data() + 9);
  return T;
}

Eigen::Vector3d cameraPoint(const double* pose, const double* point) {
  return Eigen::Map<const RowMajor3>(pose) * Eigen::Map<const Eigen::Vector3d>(point) +
         Eigen::Map<const Eigen::Vector3d>(pose + 9);
}

// The pose update T <- exp(delta) T on the 12 stored parameters, delta =
// (rotation, translation): the left perturbation of the pose optimizer.
// The cost function gives its Jacobian with respect to delta in the first 6
// of its 12 columns, so the Plus Jacobian is [I; 0] and Ceres' product of
// the two is the Jacobian in the tangent space.
class LeftPerturbedPose final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return kPoseSize; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* out) const override {
    const Eigen::Matrix3d dR = rotationFromVector(Eigen::Map<const Eigen::Vector3d>(delta));
    const Eigen::Matrix3d R = dR * Eigen::Map<const RowMajor3>(x);
    Eigen::Map<RowMajor3> R_out(out);
    Eigen::Map<Eigen::Vector3d> t_out(out + 9);
    R_out = Eigen::Quaterniond(R).normalized().toRotationMatrix();
    t_out = dR * Eigen::Map<const Eigen::Vector3d>(x + 9) + Eigen::Map<const Eigen::Vector3d>(delta + 3);
    return true;
  }
  bool PlusJacobian(const double*, double* J) const override {
    Eigen::Map<Eigen::Matrix<double, kPoseSize, 6, Eigen::RowMajor>> m(J);
    m.setZero();
    m.topRows<6>().setIdentity();
    return true;
  }
  bool Minus(const double* y, const double* x, double* delta) const override {
    const Eigen::Matrix3d dR = Eigen::Map<const RowMajor3>(y) * Eigen::Map<const RowMajor3>(x).transpose();
    Eigen::Map<Eigen::Vector3d> w(delta), dt(delta + 3);
    w = rotationVector(dR);
    dt = Eigen::Map<const Eigen::Vector3d>(y + 9) - dR * Eigen::Map<const Eigen::Vector3d>(x + 9);
    return true;
  }
  bool MinusJacobian(const double*, double* J) const override {
    Eigen::Map<Eigen::Matrix<double, 6, kPoseSize, Eigen::RowMajor>> m(J);
    m.setZero();
    m.leftCols<6>().setIdentity();
    return true;
  }
};

// Reprojection residual over (pose, point) with analytic Jacobians.
class ReprojectionCost final : public ceres::CostFunction {
 public:
  explicit ReprojectionCost(const Observation& o) : obs_(o) {
    set_num_residuals(o.stereo() ? 3 : 2);
    mutable_parameter_block_sizes()->push_back(kPoseSize);
    mutable_parameter_block_sizes()->push_back(3);
  }
  bool Evaluate(double const* const* params, double* r, double** jacobians) const override {
    const Eigen::Vector3d pc = cameraPoint(params[0], params[1]);
    const bool in_front = obs_.residual(pc, r);
    if (!jacobians) return true;
    const int n = num_residuals();
    using PoseJ = Eigen::Matrix<double, Eigen::Dynamic, kPoseSize, Eigen::RowMajor>;
    using PointJ = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
    if (!in_front) {  // a constant residual
      if (jacobians[0]) Eigen::Map<PoseJ>(jacobians[0], n, kPoseSize).setZero();
      if (jacobians[1]) Eigen::Map<PointJ>(jacobians[1], n, 3).setZero();
      return true;
    }
    const Eigen::Matrix3d Jproj = obs_.sqrt_info * projectionJacobian(pc, obs_.fx, obs_.fy, obs_.bf, obs_.stereo());
    if (jacobians[0]) {
      Eigen::Map<PoseJ> J(jacobians[0], n, kPoseSize);
      J.leftCols<6>() = (Jproj * leftPerturbationJacobian(pc)).topRows(n);
      J.rightCols<6>().setZero();
    }
    if (jacobians[1]) {
      Eigen::Map<PointJ> J(jacobians[1], n, 3);
      J = (Jproj * Eigen::Map<const RowMajor3>(params[0])).topRows(n);
    }
    return true;
  }

 private:
  Observation obs_;
};

double observationChi2(const BaObservation& o, const double* pose, const double* point) {
  double r[3] = {0, 0, 0};
  o.obs.residual(cameraPoint(pose, point), r);
  return r[0] * r[0] + r[1] * r[1] + (o.stereo ? r[2] * r[2] : 0.0);
}

}  // namespace

LocalBaStats localBundleAdjustment(const map::KeyFramePtr& kf, map::Map& map, const camera::PinholeCamera& cam,
                                   const features::ScaleInfo& scales, const LocalBaParams& params) {
  LocalBaStats stats;
  std::vector<map::KeyFrame*> keyframes;  // local first, then fixed
  std::vector<char> fixed;
  std::vector<map::MapPointPtr> points;
  std::vector<PoseParams> pose_params;
  std::vector<std::array<double, 3>> point_params;
  std::vector<BaObservation> observations;
  {
    std::lock_guard<std::mutex> lock(map.mutex());
    const uint64_t tag = kf->id();
    std::unordered_map<map::KeyFrame*, size_t> slot;
    auto addKeyFrame = [&](map::KeyFrame* k, bool is_fixed) {
      slot[k] = keyframes.size();
      keyframes.push_back(k);
      fixed.push_back(is_fixed || k->isAnchor());
      pose_params.push_back(toPoseParams(k->pose()));
    };
    kf->ba_local_kf = tag;
    addKeyFrame(kf.get(), false);
    const size_t max_local = params.max_local_keyframes > 0 ? static_cast<size_t>(params.max_local_keyframes)
                                                             : std::numeric_limits<size_t>::max();
    for (map::KeyFrame* k : kf->covisibleOrdered()) {  // strongest covisibility first
      if (keyframes.size() >= max_local) break;
      if (k->isBad() || k->ba_local_kf == tag) continue;
      k->ba_local_kf = tag;
      addKeyFrame(k, false);
    }
    const size_t n_local = keyframes.size();
    for (size_t i = 0; i < n_local; ++i) {
      for (const map::MapPointPtr& mp : keyframes[i]->mapPoints()) {
        if (!mp || mp->isBad() || mp->isExcluded() || mp->ba_local_kf == tag) continue;
        mp->ba_local_kf = tag;
        points.push_back(mp);
      }
    }
    // Fixed keyframes: those seeing the window's points, most observations
    // first (ties by id: the same problem in every run).
    std::unordered_map<map::KeyFrame*, int> outside;
    for (const map::MapPointPtr& mp : points) {
      for (const auto& [k, idx] : mp->observations()) {
        if (!k->isBad() && k->ba_local_kf != tag) ++outside[k];
      }
    }
    std::vector<std::pair<int, map::KeyFrame*>> by_count;
    by_count.reserve(outside.size());
    for (const auto& [k, n] : outside) by_count.emplace_back(n, k);
    std::sort(by_count.begin(), by_count.end(), [](const auto& a, const auto& b) {
      return a.first != b.first ? a.first > b.first : a.second->id() < b.second->id();
    });
    if (params.max_fixed_keyframes > 0 && by_count.size() > static_cast<size_t>(params.max_fixed_keyframes)) {
      by_count.resize(static_cast<size_t>(params.max_fixed_keyframes));
    }
    for (const auto& [n, k] : by_count) {
      k->ba_fixed_kf = tag;
      addKeyFrame(k, true);
    }
    point_params.resize(points.size());
    for (size_t p = 0; p < points.size(); ++p) {
      const Eigen::Vector3d& x = points[p]->position();
      point_params[p] = {x.x(), x.y(), x.z()};
      for (const auto& [k, idx] : points[p]->observations()) {
        const auto it = slot.find(k);
        if (it == slot.end()) continue;
        const auto& f = k->features();
        const bool stereo = f.u_right[idx] > 0;
        const double info = scales.inv_sigma2[static_cast<size_t>(f.keypoints[idx].octave)];
        observations.push_back({it->second, p, idx,
                                Observation{f.points[idx].x, f.points[idx].y, stereo ? f.u_right[idx] : -1.0,
                                            std::sqrt(info), cam.fx(), cam.fy(), cam.cx(), cam.cy(), cam.bf()},
                                stereo});
      }
    }
    stats.keyframes = static_cast<int>(n_local);
    stats.fixed_keyframes = static_cast<int>(keyframes.size() - n_local);
  }
  stats.points = static_cast<int>(points.size());
  stats.observations = static_cast<int>(observations.size());
  if (points.empty() || observations.empty()) return stats;

  // --- solve without the map lock ---
  // One manifold and two loss functions serve every block (not owned by the
  // problem); points are eliminated first (Schur complement on the poses).
  // Ceres only calls their const members: sharing them between solves is safe.
  static LeftPerturbedPose manifold;
  static ceres::HuberLoss huber_stereo(std::sqrt(kChi2Stereo)), huber_mono(std::sqrt(kChi2Mono));
  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  for (BaObservation& o : observations) {
    o.block = problem.AddResidualBlock(new ReprojectionCost(o.obs), o.stereo ? &huber_stereo : &huber_mono,
                                       pose_params[o.kf_slot].data(),
                                       point_params[o.point_slot].data());
  }
  size_t n_free_poses = 0;
  for (size_t i = 0; i < keyframes.size(); ++i) {
    if (!problem.HasParameterBlock(pose_params[i].data())) continue;
    problem.SetManifold(pose_params[i].data(), &manifold);
    if (fixed[i]) {
      problem.SetParameterBlockConstant(pose_params[i].data());
    } else {
      ++n_free_poses;
    }
  }
  ceres::Solver::Options options;
  // The reduced camera system has 6 rows per free pose: up to a few dozen
  // poses a dense Cholesky of it is faster than a sparse one (crowd 0-299:
  // local BA 196 -> 180 ms median); a window without a bound goes sparse.
  options.linear_solver_type = n_free_poses <= kMaxDenseSchurPoses ? ceres::DENSE_SCHUR : ceres::SPARSE_SCHUR;
  options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  // Built for each solve: the solver may prune the ordering it is given.
  auto eliminatePointsFirst = [&] {
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    for (auto& p : point_params) ordering->AddElementToGroup(p.data(), 0);
    for (size_t i = 0; i < keyframes.size(); ++i) {
      if (problem.HasParameterBlock(pose_params[i].data())) ordering->AddElementToGroup(pose_params[i].data(), 1);
    }
    return ordering;
  };
  options.linear_solver_ordering = eliminatePointsFirst();
  options.num_threads = params.threads;
  options.max_num_iterations = params.first_iterations;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  stats.initial_cost = summary.initial_cost;

  std::vector<char> outlier(observations.size(), 0);
  for (size_t k = 0; k < observations.size(); ++k) {
    const BaObservation& o = observations[k];
    const double c = observationChi2(o, pose_params[o.kf_slot].data(), point_params[o.point_slot].data());
    if (c > (o.stereo ? kChi2Stereo : kChi2Mono)) {
      outlier[k] = 1;
      problem.RemoveResidualBlock(o.block);
    }
  }
  options.max_num_iterations = params.second_iterations;
  options.linear_solver_ordering = eliminatePointsFirst();
  ceres::Solve(options, &problem, &summary);
  stats.final_cost = summary.final_cost;

  // A diverged solve (non-finite parameters) is dropped whole: the map keeps
  // its poses and points rather than take NaNs.
  bool finite = true;
  for (const auto& p : pose_params) finite = finite && Eigen::Map<const Eigen::Matrix<double, kPoseSize, 1>>(p.data()).allFinite();
  for (const auto& p : point_params) finite = finite && std::isfinite(p[0] + p[1] + p[2]);
  if (!finite) {
    stats.rejected = true;
    return stats;
  }
  // --- write back under the lock ---
  std::lock_guard<std::mutex> lock(map.mutex());
  for (size_t k = 0; k < observations.size(); ++k) {
    const BaObservation& o = observations[k];
    const double c = observationChi2(o, pose_params[o.kf_slot].data(), point_params[o.point_slot].data());
    if (!outlier[k] && c <= (o.stereo ? kChi2Stereo : kChi2Mono)) continue;
    map::KeyFrame* k_frame = keyframes[o.kf_slot];
    const map::MapPointPtr& mp = points[o.point_slot];
    if (k_frame->mapPoint(o.feature_index) == mp) k_frame->eraseMapPoint(o.feature_index);
    mp->eraseObservation(k_frame);
    ++stats.outliers_removed;
  }
  for (size_t i = 0; i < keyframes.size(); ++i) {
    if (!fixed[i] && !keyframes[i]->isBad()) keyframes[i]->setPose(fromPoseParams(pose_params[i]));
  }
  for (size_t p = 0; p < points.size(); ++p) {
    if (points[p]->isBad()) continue;
    points[p]->setPosition(Eigen::Vector3d(point_params[p][0], point_params[p][1], point_params[p][2]));
    points[p]->updateNormalAndDepth(scales);
  }
  return stats;
}

}  // namespace geoyolo::optimization
