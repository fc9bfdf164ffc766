// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/dynamics/motion_check.h"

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
                    const camera::PinholeCamera& cam, const MotionCheckParams& params) {
  if (static_cast<int>(matches.size()) < params.min_matches) return -1.0;
  const Eigen::Matrix3d F21 = matching::fundamental(T_21, cam);
  int outliers = 0;
  for (const Correspondence& c : matches) outliers += jointResiduals(c, T_21, F21, cam, params).outlier ? 1 : 0;
  return outliers / static_cast<double>(matches.size());
}

ObjectDecision checkObject(const map::FeatureSet& cur, const Eigen::Isometry3d& T_cw, uint16_t label,
                           const std::vector<ReferenceView>& views, const camera::PinholeCamera& cam,
                           const std::vector<float>& level_scale, const MotionCheckParams& params) {
  ObjectDecision d;
  std::vector<size_t> mine;
  for (size_t i = 0; i < cur.size(); ++i) {
    if (cur.instance[i] == label) mine.push_back(i);
  }
  if (static_cast<int>(mine.size()) < params.min_matches) return d;
  std::vector<Correspondence> matches;
  for (size_t v = 0; v < views.size(); ++v) {
    const ReferenceView& view = views[v];
    if (!view.label || !view.features || view.features->instance.empty()) continue;
    const map::FeatureSet& rf = *view.features;
    matches.clear();
    for (size_t i : mine) {
      int best = 256, second = 256;
      size_t best_j = 0;
      for (size_t j = 0; j < rf.size(); ++j) {
        if (rf.instance[j] != view.label) continue;
        const int dist = features::descriptorDistance(cur.descriptor(i), rf.descriptor(j));
        if (dist < best) second = best, best = dist, best_j = j;
        else if (dist < second) second = dist;
      }
      if (best > matching::kDistLow || best > 0.8 * second) continue;
      Correspondence c;
      c.x1 = Eigen::Vector2d(rf.points[best_j].x, rf.points[best_j].y);
      c.x2 = Eigen::Vector2d(cur.points[i].x, cur.points[i].y);
      c.z1 = rf.depth[best_j];
      c.z2 = cur.depth[i];
      c.sigma_px = level_scale[static_cast<size_t>(cur.keypoints[i].octave)];
      matches.push_back(c);
    }
    const double ratio = outlierRatio(matches, T_cw * view.T_cw.inverse(), cam, params);
    if (ratio < 0) continue;  // too few matches here: the next view back
    d.view = static_cast<int>(v);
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

}  // namespace geoyolo::dynamics
