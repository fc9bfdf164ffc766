// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/optimization/pose_optimizer.h"

#include <algorithm>

#include <ceres/ceres.h>

#include <cmath>

#include "geoyolo_slam/optimization/reprojection_error.h"

namespace geoyolo::optimization {

void toParameters(const Eigen::Isometry3d& T, double* p) {
  const Eigen::AngleAxisd aa(T.rotation());
  const Eigen::Vector3d r = aa.angle() * aa.axis();
  p[0] = r.x(), p[1] = r.y(), p[2] = r.z();
  p[3] = T.translation().x(), p[4] = T.translation().y(), p[5] = T.translation().z();
}

Eigen::Isometry3d fromParameters(const double* p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d r(p[0], p[1], p[2]);
  const double angle = r.norm();
  if (angle > 1e-12) T.linear() = Eigen::AngleAxisd(angle, r / angle).toRotationMatrix();
  T.translation() = Eigen::Vector3d(p[3], p[4], p[5]);
  return T;
}

namespace {

constexpr double kChi2Stereo = 7.815;
constexpr double kChi2Mono = 5.991;

struct PoseTerm {
  size_t index;
  bool stereo;
  double sqrt_info;
  Eigen::Vector3d point;
};

// Squared, information-weighted error of one term at pose T.
double chi2(const PoseTerm& t, const map::Frame& f, const camera::PinholeCamera& cam, const Eigen::Isometry3d& T) {
  const Eigen::Vector3d pc = T * t.point;
  if (pc.z() <= 1e-6) return 1e9;
  const Eigen::Vector2d uv = cam.project(pc);
  const cv::Point2f& obs = f.features.points[t.index];
  double e2 = (uv.x() - obs.x) * (uv.x() - obs.x) + (uv.y() - obs.y) * (uv.y() - obs.y);
  if (t.stereo) {
    const double er = uv.x() - cam.bf() / pc.z() - f.features.u_right[t.index];
    e2 += er * er;
  }
  return e2 * t.sqrt_info * t.sqrt_info;
}

}  // namespace

int optimizePose(map::Frame& frame, const camera::PinholeCamera& cam, const map::ScaleInfo& scales) {
  std::vector<PoseTerm> terms;
  terms.reserve(frame.size());
  for (size_t i = 0; i < frame.size(); ++i) {
    const map::MapPointPtr& mp = frame.map_points[i];
    if (!mp) continue;
    frame.outlier[i] = 0;
    if (mp->isExcluded()) {  // believed to be on a moving object
      frame.outlier[i] = 1;
      continue;
    }
    const int level = frame.features.keypoints[i].octave;
    terms.push_back({i, frame.features.u_right[i] > 0, std::sqrt(scales.inv_sigma2[static_cast<size_t>(level)]),
                     mp->position()});
  }
  if (terms.size() < 3) return 0;

  double pose[6];
  toParameters(frame.T_cw, pose);
  std::vector<char> inlier(terms.size(), 1);
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 10;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  for (int round = 0; round < 4; ++round) {
    ceres::Problem::Options po;
    po.cost_function_ownership = ceres::TAKE_OWNERSHIP;
    po.loss_function_ownership = ceres::TAKE_OWNERSHIP;
    ceres::Problem problem(po);
    int used = 0;
    for (size_t k = 0; k < terms.size(); ++k) {
      if (!inlier[k]) continue;
      const PoseTerm& t = terms[k];
      const cv::Point2f& pt = frame.features.points[t.index];
      const Observation obs{pt.x, pt.y, t.stereo ? frame.features.u_right[t.index] : -1.0, t.sqrt_info,
                            cam.fx(), cam.fy(), cam.cx(), cam.cy(), cam.bf()};
      ceres::CostFunction* cost;
      if (t.stereo) {
        cost = new ceres::AutoDiffCostFunction<PoseOnlyReprojectionError, 3, 6>(
            new PoseOnlyReprojectionError(obs, t.point.data()));
      } else {
        cost = new ceres::AutoDiffCostFunction<PoseOnlyReprojectionError, 2, 6>(
            new PoseOnlyReprojectionError(obs, t.point.data()));
      }
      problem.AddResidualBlock(
          cost, round < 3 ? new ceres::HuberLoss(std::sqrt(t.stereo ? kChi2Stereo : kChi2Mono)) : nullptr, pose);
      ++used;
    }
    if (used < 3) break;
    ceres::Solver::Summary summary;
    ceres::Solve(options, &problem, &summary);
    const Eigen::Isometry3d T = fromParameters(pose);
    for (size_t k = 0; k < terms.size(); ++k) {
      const double c = chi2(terms[k], frame, cam, T);
      inlier[k] = c <= (terms[k].stereo ? kChi2Stereo : kChi2Mono);
    }
  }
  const Eigen::Isometry3d result = fromParameters(pose);
  if (!result.matrix().allFinite()) {
    // A degenerate problem (or a non-finite point) diverged: keep the prior
    // pose and report no inliers, so tracking calls the frame lost instead
    // of publishing a NaN pose.
    std::fill(frame.outlier.begin(), frame.outlier.end(), 0);
    return 0;
  }
  frame.T_cw = result;
  int inliers = 0;
  for (size_t k = 0; k < terms.size(); ++k) {
    frame.outlier[terms[k].index] = inlier[k] ? 0 : 1;
    inliers += inlier[k];
  }
  return inliers;
}

}  // namespace geoyolo::optimization
