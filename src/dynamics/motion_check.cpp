// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/dynamics/motion_check.h"

#include <cmath>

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

double updateMovingProbability(double belief, bool observed_dynamic, double alpha, double beta) {
  const double p_given_dynamic = observed_dynamic ? alpha : 1.0 - alpha;
  const double p_given_static = observed_dynamic ? 1.0 - beta : beta;
  const double num = p_given_dynamic * belief;
  const double den = num + p_given_static * (1.0 - belief);
  return den > 0 ? num / den : belief;
}

}  // namespace geoyolo::dynamics
