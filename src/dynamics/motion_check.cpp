// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/dynamics/motion_check.h"

#include <algorithm>
#include <cmath>

#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/matching/orb_matcher.h"

namespace geoyolo::dynamics {

Residuals jointResiduals(const Correspondence& c, const Eigen::Isometry3d& T_21, const Eigen::Matrix3d& F21,
                         const camera::PinholeCamera& cam, const MotionCheckParams& params) {
  Residuals r;
  r.epipolar_sigma = matching::epipolarDistance(F21, c.x1, c.x2) / c.sigma_px;
  if (c.z1 > 0 && c.z2 > 0) {
    const Eigen::Vector3d p2 = T_21 * cam.backProject(c.x1.x(), c.x1.y(), c.z1);
    // Depth noise of both readings: the prediction carries z1's, the measurement z2's.
    const double sigma = std::sqrt(depthSigma(c.z2) * depthSigma(c.z2) + depthSigma(c.z1) * depthSigma(c.z1));
    r.depth_sigma = std::abs(p2.z() - c.z2) / sigma;
  }
  if (c.z1 > 0) {
    const Eigen::Vector3d p2 = T_21 * cam.backProject(c.x1.x(), c.x1.y(), c.z1);
    if (p2.z() > 0) {
      // Position noise plus what the depth noise of z1 moves the projection by.
      const double t = T_21.translation().norm();
      const double depth_px = cam.fx() * t * depthSigma(c.z1) / (c.z1 * c.z1);
      const double sigma = std::sqrt(c.sigma_px * c.sigma_px + depth_px * depth_px);
      r.reprojection_sigma = (cam.project(p2) - c.x2).norm() / sigma;
    }
  }
  r.outlier = r.epipolar_sigma > params.epipolar_thresh_sigma || r.depth_sigma > params.depth_thresh_sigma ||
              r.reprojection_sigma > params.reprojection_thresh_sigma;
  return r;
}

double outlierRatio(const std::vector<Correspondence>& matches, const Eigen::Isometry3d& T_21,
                    const camera::PinholeCamera& cam, const MotionCheckParams& params,
                    std::vector<Residuals>* residuals) {
  if (static_cast<int>(matches.size()) < params.min_matches) return -1.0;
  const Eigen::Matrix3d F21 = matching::fundamental(T_21, cam);
  int outliers = 0;
  if (residuals) residuals->clear();
  for (const Correspondence& c : matches) {
    const Residuals r = jointResiduals(c, T_21, F21, cam, params);
    outliers += r.outlier ? 1 : 0;
    if (residuals) residuals->push_back(r);
  }
  return outliers / static_cast<double>(matches.size());
}

int rigidOutliers(const std::vector<Correspondence>& matches, const std::vector<Residuals>& residuals,
                  const Eigen::Isometry3d& T_21, const camera::PinholeCamera& cam) {
  struct Moved {
    Eigen::Vector3d predicted, measured;
    Eigen::Vector2d px;
    double sigma;
  };
  std::vector<Moved> out;
  for (size_t k = 0; k < matches.size() && k < residuals.size(); ++k) {
    const Correspondence& c = matches[k];
    if (!residuals[k].outlier || c.z1 <= 0 || c.z2 <= 0) continue;
    out.push_back({T_21 * cam.backProject(c.x1.x(), c.x1.y(), c.z1), cam.backProject(c.x2.x(), c.x2.y(), c.z2), c.x2,
                   std::hypot(depthSigma(c.z1), depthSigma(c.z2))});
  }
  auto rigid = [&](const Moved& a, const Moved& b) {
    const double change = std::abs((a.predicted - b.predicted).norm() - (a.measured - b.measured).norm());
    return change < 3.0 * std::hypot(a.sigma, b.sigma) + 0.01;
  };
  constexpr double kDistinctPx = 4.0;
  int best = 0;
  std::vector<size_t> set;
  for (size_t seed = 0; seed < out.size(); ++seed) {
    set.assign(1, seed);
    for (size_t j = 0; j < out.size(); ++j) {
      if (j == seed) continue;
      bool fits = true;
      for (size_t m : set) {
        if (!rigid(out[m], out[j]) || (out[m].px - out[j].px).norm() < kDistinctPx) {
          fits = false;
          break;
        }
      }
      if (fits) set.push_back(j);
    }
    best = std::max(best, static_cast<int>(set.size()));
  }
  return best;
}

namespace {

/// Mutual-best descriptor matches (<= kDistLow bits, ratio 0.8) between the
/// current features `own` and the reference view's features of the object.
void matchObject(const features::FeatureSet& cur, const std::vector<size_t>& own, const features::FeatureSet& rf,
                 uint16_t ref_label, const std::vector<float>& level_scale, const MotionCheckParams& params,
                 std::vector<Correspondence>& matches) {
  matches.clear();
  std::vector<size_t> theirs;
  for (size_t j = 0; j < rf.size(); ++j) {
    if (rf.instance[j] == ref_label && !rf.boundaryLabel(j)) theirs.push_back(j);
  }
  // Mutual best matches only: on a textured object a one-way best match is
  // often a wrong one, and a wrong match looks like motion.
  std::vector<std::pair<int, int>> best_of_own(own.size(), {256, -1}), best_of_theirs(theirs.size(), {256, -1});
  std::vector<int> second_of_own(own.size(), 256);
  for (size_t a = 0; a < own.size(); ++a) {
    for (size_t b = 0; b < theirs.size(); ++b) {
      const int dist = features::descriptorDistance(cur.descriptor(own[a]), rf.descriptor(theirs[b]));
      if (dist < best_of_own[a].first) {
        second_of_own[a] = best_of_own[a].first;
        best_of_own[a] = {dist, static_cast<int>(b)};
      } else if (dist < second_of_own[a]) {
        second_of_own[a] = dist;
      }
      if (dist < best_of_theirs[b].first) best_of_theirs[b] = {dist, static_cast<int>(a)};
    }
  }
  for (size_t a = 0; a < own.size(); ++a) {
    const auto [best, b] = best_of_own[a];
    if (b < 0 || best > matching::kDistLow || best > 0.8 * second_of_own[a]) continue;
    if (params.mutual_matches && best_of_theirs[static_cast<size_t>(b)].second != static_cast<int>(a)) continue;
    const size_t i = own[a], j = theirs[static_cast<size_t>(b)];
    Correspondence c;
    c.x1 = Eigen::Vector2d(rf.points[j].x, rf.points[j].y);
    c.x2 = Eigen::Vector2d(cur.points[i].x, cur.points[i].y);
    c.z1 = rf.depth[j];
    c.z2 = cur.depth[i];
    c.sigma_px = level_scale[static_cast<size_t>(cur.keypoints[i].octave)];
    matches.push_back(c);
  }
}

}  // namespace

ObjectDecision checkObject(const features::FeatureSet& cur, const Eigen::Isometry3d& T_cw, uint16_t label,
                           const std::vector<ReferenceView>& views, const camera::PinholeCamera& cam,
                           const std::vector<float>& level_scale, const MotionCheckParams& params,
                           bool keep_residuals) {
  ObjectDecision d;
  std::vector<size_t> mine;
  for (size_t i = 0; i < cur.size(); ++i) {
    // Corners on an occlusion edge between two objects move with the one in
    // front, whichever's label they carry: they vote for neither.
    if (cur.instance[i] == label && !cur.boundaryLabel(i)) mine.push_back(i);
  }
  if (static_cast<int>(mine.size()) < params.min_matches) return d;
  std::vector<Correspondence> matches;
  std::vector<Residuals> scratch;  // each match's residuals, for the rigid check
  std::vector<Residuals>& residuals = keep_residuals ? d.residuals : scratch;
  for (size_t v = 0; v < views.size(); ++v) {
    const ReferenceView& view = views[v];
    if (!view.label || !view.features || view.features->instance.empty()) continue;
    matchObject(cur, mine, *view.features, view.label, level_scale, params, matches);
    const Eigen::Isometry3d T_21 = T_cw * view.T_cw.inverse();
    const double ratio = outlierRatio(matches, T_21, cam, params, &residuals);
    if (ratio < 0) continue;  // too few matches here: the next view back
    // A moving verdict needs min_moving_outliers outliers: on a few matches
    // one or two wrong ones would pass the ratio. Below
    // rigid_check_below_matches they must also move together.
    const double outliers = ratio * static_cast<double>(matches.size());
    bool weak = ratio > params.instance_outlier_ratio && outliers + 0.5 < params.min_moving_outliers;
    if (!weak && ratio > params.instance_outlier_ratio &&
        static_cast<int>(matches.size()) < params.rigid_check_below_matches) {
      weak = rigidOutliers(matches, residuals, T_21, cam) < params.min_moving_outliers;
    }
    if (weak) {
      d.suspicious = true;  // too few to call it moving, too many to trust it static
      continue;
    }
    d.view = static_cast<int>(v);
    d.suspicious = false;
    d.T_21 = T_21;
    d.matches = matches.size();
    d.outlier_ratio = ratio;
    d.moving = ratio > params.instance_outlier_ratio;
    return d;
  }
  return d;
}

double updateMovingProbability(double belief, bool observed_dynamic, double alpha, double beta) {
  const double p_given_dynamic = observed_dynamic ? alpha : 1.0 - alpha;
  const double p_given_static = observed_dynamic ? 1.0 - beta : beta;
  const double num = p_given_dynamic * belief;
  const double den = num + p_given_static * (1.0 - belief);
  return den > 0 ? num / den : belief;
}

void observeMotion(map::MapPoint& point, bool observed_dynamic, double alpha, double beta, double threshold) {
  const double belief = updateMovingProbability(point.movingProbability(), observed_dynamic, alpha, beta);
  point.setMovingBelief(belief, belief > threshold);
}

}  // namespace geoyolo::dynamics
