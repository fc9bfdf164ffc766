// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/optimization/local_bundle_adjustment.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <limits>
#include <cmath>
#include <unordered_map>

#include "geoyolo_slam/optimization/pose_optimizer.h"
#include "geoyolo_slam/optimization/reprojection_error.h"

namespace geoyolo::optimization {

namespace {

constexpr double kChi2Stereo = 7.815;
constexpr double kChi2Mono = 5.991;

struct BaObservation {
  size_t kf_slot, point_slot, feature_index;
  Observation obs;
  bool stereo;
  ceres::ResidualBlockId block = nullptr;
};

double observationChi2(const BaObservation& o, const double* pose, const double* point) {
  double r[3] = {0, 0, 0};
  o.obs.residual(pose, point, r);
  return r[0] * r[0] + r[1] * r[1] + (o.stereo ? r[2] * r[2] : 0.0);
}

}  // namespace

LocalBaStats localBundleAdjustment(const map::KeyFramePtr& kf, map::Map& map, const camera::PinholeCamera& cam,
                                   const map::ScaleInfo& scales, const LocalBaParams& params) {
  LocalBaStats stats;
  std::vector<map::KeyFrame*> keyframes;  // local first, then fixed
  std::vector<char> fixed;
  std::vector<map::MapPointPtr> points;
  std::vector<std::array<double, 6>> pose_params;
  std::vector<std::array<double, 3>> point_params;
  std::vector<BaObservation> observations;
  {
    std::lock_guard<std::mutex> lock(map.mutex());
    const uint64_t tag = kf->id();
    std::unordered_map<map::KeyFrame*, size_t> slot;
    auto addKeyFrame = [&](map::KeyFrame* k, bool is_fixed) {
      slot[k] = keyframes.size();
      keyframes.push_back(k);
      fixed.push_back(is_fixed || k->id() == 1);
      std::array<double, 6> p;
      toParameters(k->pose(), p.data());
      pose_params.push_back(p);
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
  ceres::Problem::Options po;
  ceres::Problem problem(po);
  for (BaObservation& o : observations) {
    ceres::CostFunction* cost =
        o.stereo ? static_cast<ceres::CostFunction*>(
                       new ceres::AutoDiffCostFunction<ReprojectionError, 3, 6, 3>(new ReprojectionError(o.obs)))
                 : new ceres::AutoDiffCostFunction<ReprojectionError, 2, 6, 3>(new ReprojectionError(o.obs));
    o.block = problem.AddResidualBlock(cost, new ceres::HuberLoss(std::sqrt(o.stereo ? kChi2Stereo : kChi2Mono)),
                                       pose_params[o.kf_slot].data(), point_params[o.point_slot].data());
  }
  for (size_t i = 0; i < keyframes.size(); ++i) {
    if (fixed[i] && problem.HasParameterBlock(pose_params[i].data())) {
      problem.SetParameterBlockConstant(pose_params[i].data());
    }
  }
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::SPARSE_SCHUR;
  options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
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
  ceres::Solve(options, &problem, &summary);
  stats.final_cost = summary.final_cost;

  // A diverged solve (non-finite parameters) is dropped whole: the map keeps
  // its poses and points rather than take NaNs.
  bool finite = true;
  for (const auto& p : pose_params) finite = finite && std::isfinite(p[0] + p[1] + p[2] + p[3] + p[4] + p[5]);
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
    if (!fixed[i] && !keyframes[i]->isBad()) keyframes[i]->setPose(fromParameters(pose_params[i].data()));
  }
  for (size_t p = 0; p < points.size(); ++p) {
    if (points[p]->isBad()) continue;
    points[p]->setPosition(Eigen::Vector3d(point_params[p][0], point_params[p][1], point_params[p][2]));
    points[p]->updateNormalAndDepth(scales);
  }
  return stats;
}

}  // namespace geoyolo::optimization
