// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/eval/trajectory_eval.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::eval {

ErrorStats computeStats(std::vector<double> errors) {
  ErrorStats s;
  s.count = errors.size();
  if (errors.empty()) return s;
  std::sort(errors.begin(), errors.end());
  const double n = static_cast<double>(errors.size());
  for (double e : errors) s.sse += e * e;
  s.mean = std::accumulate(errors.begin(), errors.end(), 0.0) / n;
  s.rmse = std::sqrt(s.sse / n);
  const size_t mid = errors.size() / 2;
  s.median = errors.size() % 2 ? errors[mid] : 0.5 * (errors[mid - 1] + errors[mid]);
  double var = 0;
  for (double e : errors) var += (e - s.mean) * (e - s.mean);
  s.std = std::sqrt(var / n);
  s.min = errors.front();
  s.max = errors.back();
  return s;
}

namespace {

// Index of the stamp nearest to t in a sorted list (the first of equals, as argmin).
size_t nearestIndex(const io::Trajectory& sorted, double t) {
  auto it = std::lower_bound(sorted.begin(), sorted.end(), t,
                             [](const io::StampedPose& p, double v) { return p.stamp < v; });
  if (it == sorted.end()) return sorted.size() - 1;
  size_t j = static_cast<size_t>(it - sorted.begin());
  if (j > 0 && std::abs(sorted[j - 1].stamp - t) <= std::abs(sorted[j].stamp - t)) return j - 1;
  return j;
}

}  // namespace

Association associateTrajectories(const io::Trajectory& groundtruth,
                                  const io::Trajectory& estimate, double max_dt) {
  Association a;
  if (groundtruth.empty() || estimate.empty()) return a;
  const bool est_longer = estimate.size() > groundtruth.size();
  const io::Trajectory& shorter = est_longer ? groundtruth : estimate;
  const io::Trajectory& longer = est_longer ? estimate : groundtruth;
  for (size_t i = 0; i < shorter.size(); ++i) {
    const size_t j = nearestIndex(longer, shorter[i].stamp);
    if (std::abs(longer[j].stamp - shorter[i].stamp) > max_dt) continue;
    a.gt_index.push_back(est_longer ? i : j);
    a.est_index.push_back(est_longer ? j : i);
  }
  return a;
}

Eigen::Isometry3d alignRigid(const std::vector<Eigen::Vector3d>& src,
                             const std::vector<Eigen::Vector3d>& dst) {
  if (src.size() != dst.size() || src.size() < 3) {
    throw Error("alignment needs at least 3 associated poses, got " + std::to_string(src.size()));
  }
  Eigen::Matrix3Xd s(3, src.size()), d(3, dst.size());
  for (size_t i = 0; i < src.size(); ++i) {
    s.col(static_cast<Eigen::Index>(i)) = src[i];
    d.col(static_cast<Eigen::Index>(i)) = dst[i];
  }
  const Eigen::Matrix4d T = Eigen::umeyama(s, d, false);
  if (!T.allFinite()) throw Error("alignment failed: degenerate trajectory");
  Eigen::Isometry3d out;
  out.matrix() = T;
  return out;
}

EvaluationResult evaluateTrajectory(const io::Trajectory& groundtruth,
                                    const io::Trajectory& estimate,
                                    const EvaluationOptions& options) {
  EvaluationResult r;
  r.estimate_poses = estimate.size();
  r.groundtruth_poses = groundtruth.size();
  const Association assoc = associateTrajectories(groundtruth, estimate, options.max_dt_s);
  r.matched = assoc.size();
  if (r.matched < 3) {
    char msg[256];
    std::snprintf(msg, sizeof(msg),
                  "only %zu poses associate within %.3f s (groundtruth %.3f..%.3f, "
                  "estimate %.3f..%.3f)",
                  r.matched, options.max_dt_s, groundtruth.empty() ? 0 : groundtruth.front().stamp,
                  groundtruth.empty() ? 0 : groundtruth.back().stamp,
                  estimate.empty() ? 0 : estimate.front().stamp,
                  estimate.empty() ? 0 : estimate.back().stamp);
    throw Error(msg);
  }
  std::vector<char> est_matched(estimate.size(), 0);
  for (size_t k : assoc.est_index) est_matched[k] = 1;
  r.unmatched_estimate =
      static_cast<size_t>(std::count(est_matched.begin(), est_matched.end(), 0));

  std::vector<Eigen::Vector3d> src, dst;
  for (size_t k = 0; k < assoc.size(); ++k) {
    src.push_back(estimate[assoc.est_index[k]].pose.translation());
    dst.push_back(groundtruth[assoc.gt_index[k]].pose.translation());
  }
  r.alignment = alignRigid(src, dst);
  for (size_t k = 0; k < src.size(); ++k) {
    r.ate_errors.push_back((r.alignment * src[k] - dst[k]).norm());
    r.ate_stamps.push_back(estimate[assoc.est_index[k]].stamp);
  }
  r.ate = computeStats(r.ate_errors);

  // RPE over pairs (i, j) of associated poses with stamp_j >= stamp_i + delta,
  // j the first such pose (TUM evaluate_rpe with a delta in seconds).
  std::vector<double> rpe;
  size_t j = 0;
  for (size_t i = 0; i < assoc.size(); ++i) {
    const double target = estimate[assoc.est_index[i]].stamp + options.rpe_delta_s;
    if (j < i) j = i;
    while (j < assoc.size() && estimate[assoc.est_index[j]].stamp < target) ++j;
    if (j >= assoc.size()) break;
    const Eigen::Isometry3d gt_rel = groundtruth[assoc.gt_index[i]].pose.inverse() *
                                     groundtruth[assoc.gt_index[j]].pose;
    const Eigen::Isometry3d est_rel = estimate[assoc.est_index[i]].pose.inverse() *
                                      estimate[assoc.est_index[j]].pose;
    rpe.push_back((gt_rel.inverse() * est_rel).translation().norm());
  }
  r.rpe = computeStats(rpe);
  return r;
}

Eigen::Isometry3d bonnMarkerToCameraTransform() {
  Eigen::Matrix3d R;
  R << 1.0157, 0.1828, -0.2389, 0.0009, -0.8431, -0.6413, -0.3009, 0.6147, -0.8085;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d rot = svd.matrixU() * svd.matrixV().transpose();
  if (rot.determinant() < 0) {
    Eigen::Matrix3d U = svd.matrixU();
    U.col(2) *= -1;
    rot = U * svd.matrixV().transpose();
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = rot;
  T.translation() = Eigen::Vector3d(0.0113, -0.0098, 0.0111);
  return T;
}

io::Trajectory bonnMarkerToCamera(const io::Trajectory& marker_poses) {
  Eigen::Isometry3d T_ros = Eigen::Isometry3d::Identity();
  T_ros.linear() << -1, 0, 0, 0, 0, 1, 0, 1, 0;
  const Eigen::Isometry3d T_m = bonnMarkerToCameraTransform();
  io::Trajectory out = marker_poses;
  for (io::StampedPose& p : out) p.pose = T_ros.inverse() * p.pose * T_ros * T_m;
  return out;
}

namespace {
std::string statsJson(const ErrorStats& s) {
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "{\"rmse\": %.9g, \"mean\": %.9g, \"median\": %.9g, \"std\": %.9g, "
                "\"min\": %.9g, \"max\": %.9g, \"sse\": %.9g, \"count\": %zu}",
                s.rmse, s.mean, s.median, s.std, s.min, s.max, s.sse, s.count);
  return buf;
}
}  // namespace

std::string toJson(const EvaluationResult& r, const std::string& groundtruth_convention) {
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "\"matched\": %zu, \"estimate_poses\": %zu, \"groundtruth_poses\": %zu, "
                "\"unmatched_estimate\": %zu, \"groundtruth_convention\": \"%s\"",
                r.matched, r.estimate_poses, r.groundtruth_poses, r.unmatched_estimate,
                groundtruth_convention.c_str());
  return "{\"ate\": " + statsJson(r.ate) + ", \"rpe\": " + statsJson(r.rpe) + ", " + buf + "}\n";
}

}  // namespace geoyolo::eval
