// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/optimization/pose_optimizer.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "geoyolo_slam/common/rotation.h"
#include "geoyolo_slam/optimization/reprojection_error.h"

namespace geoyolo::optimization {

namespace {

constexpr double kChi2Stereo = 7.815;
constexpr double kChi2Mono = 5.991;
constexpr int kRounds = 4;
constexpr int kIterationsPerRound = 10;
// A term whose point lies behind the camera at a trial pose costs this much:
// a step that pushes points behind the camera is rejected.
constexpr double kBehindCost = 1e6;

struct PoseTerm {
  size_t index;
  bool stereo;
  double info;  // 1 / sigma^2 of the keypoint's pyramid level
  Eigen::Vector3d point;
  Eigen::Vector3d obs;  // u, v, u_right (unused when !stereo)
};

// Residual in pixels (u, v, u_right) of one term at pose T, and whether the
// point is in front; the third row is 0 for a monocular term.
bool residual(const PoseTerm& t, const camera::PinholeCamera& cam, const Eigen::Isometry3d& T, Eigen::Vector3d& pc,
              Eigen::Vector3d& r) {
  pc = T * t.point;
  if (!(pc.z() > 1e-6)) return false;
  const double inv_z = 1.0 / pc.z();
  const double u = cam.fx() * pc.x() * inv_z + cam.cx();
  r.x() = u - t.obs.x();
  r.y() = cam.fy() * pc.y() * inv_z + cam.cy() - t.obs.y();
  r.z() = t.stereo ? u - cam.bf() * inv_z - t.obs.z() : 0.0;
  return true;
}

// Squared, information-weighted error of one term at pose T.
double chi2(const PoseTerm& t, const camera::PinholeCamera& cam, const Eigen::Isometry3d& T) {
  Eigen::Vector3d pc, r;
  if (!residual(t, cam, T, pc, r)) return 1e9;
  return r.squaredNorm() * t.info;
}

// Huber cost of a chi-square value e2 with threshold delta^2 (Ceres' and
// g2o's convention: rho(s) = s below delta^2, 2 delta sqrt(s) - delta^2 above).
double huber(double e2, double delta2, bool robust) {
  if (!robust || e2 <= delta2) return e2;
  return 2.0 * std::sqrt(delta2 * e2) - delta2;
}

// The prior's residual (rotation vector, translation) of T against the
// prior pose; its Jacobian for the left perturbation is the identity to
// first order.
Eigen::Matrix<double, 6, 1> priorResidual(const PosePrior& p, const Eigen::Isometry3d& T) {
  return stepOfPose(T * p.T_cw.inverse());
}

double priorCost(const PosePrior* p, const Eigen::Isometry3d& T) {
  if (!p) return 0;
  const Eigen::Matrix<double, 6, 1> e = priorResidual(*p, T);
  return e.head<3>().squaredNorm() * p->inv_sigma2_rotation + e.tail<3>().squaredNorm() * p->inv_sigma2_translation;
}

double totalCost(const std::vector<PoseTerm>& terms, const std::vector<char>& active, const camera::PinholeCamera& cam,
                 const Eigen::Isometry3d& T, bool robust, const PosePrior* prior) {
  double cost = priorCost(prior, T);
  for (size_t k = 0; k < terms.size(); ++k) {
    if (!active[k]) continue;
    Eigen::Vector3d pc, r;
    if (!residual(terms[k], cam, T, pc, r)) {
      cost += kBehindCost;
      continue;
    }
    cost += huber(r.squaredNorm() * terms[k].info, terms[k].stereo ? kChi2Stereo : kChi2Mono, robust);
  }
  return cost;
}

// Normal equations of the active terms at T, for the left perturbation
// T <- exp(delta) T, delta = (rotation, translation). Huber by iteratively
// reweighted least squares (the weight rho'(s) of each term).
void normalEquations(const std::vector<PoseTerm>& terms, const std::vector<char>& active,
                     const camera::PinholeCamera& cam, const Eigen::Isometry3d& T, bool robust,
                     const PosePrior* prior, Eigen::Matrix<double, 6, 6>& H, Eigen::Matrix<double, 6, 1>& g) {
  H.setZero();
  g.setZero();
  if (prior) {
    const Eigen::Matrix<double, 6, 1> e = priorResidual(*prior, T);
    for (int k = 0; k < 6; ++k) {
      const double w = k < 3 ? prior->inv_sigma2_rotation : prior->inv_sigma2_translation;
      H(k, k) += w;
      g(k) += w * e(k);
    }
  }
  for (size_t k = 0; k < terms.size(); ++k) {
    if (!active[k]) continue;
    const PoseTerm& t = terms[k];
    Eigen::Vector3d pc, r;
    if (!residual(t, cam, T, pc, r)) continue;
    const double delta2 = t.stereo ? kChi2Stereo : kChi2Mono;
    const double e2 = r.squaredNorm() * t.info;
    const double w = t.info * ((!robust || e2 <= delta2) ? 1.0 : std::sqrt(delta2 / e2));
    const Eigen::Matrix<double, 3, 6> J =
        projectionJacobian(pc, cam.fx(), cam.fy(), cam.bf(), t.stereo) * leftPerturbationJacobian(pc);
    H.noalias() += w * J.transpose() * J;
    g.noalias() += w * J.transpose() * r;
  }
}

Eigen::Isometry3d applyStep(const Eigen::Matrix<double, 6, 1>& d, const Eigen::Isometry3d& T) {
  Eigen::Isometry3d out = poseFromStep(d) * T;
  // Keep the rotation orthonormal over many small updates.
  out.linear() = Eigen::Quaterniond(out.rotation()).normalized().toRotationMatrix();
  return out;
}

// Levenberg-Marquardt on the 6 pose parameters (g2o's schedule for
// ORB-SLAM's pose optimization: at most 10 iterations per round).
Eigen::Isometry3d solveRound(const std::vector<PoseTerm>& terms, const std::vector<char>& active,
                             const camera::PinholeCamera& cam, Eigen::Isometry3d T, bool robust,
                             const PosePrior* prior) {
  double cost = totalCost(terms, active, cam, T, robust, prior);
  double lambda = 1e-4;
  Eigen::Matrix<double, 6, 6> H;
  Eigen::Matrix<double, 6, 1> g;
  for (int it = 0; it < kIterationsPerRound; ++it) {
    normalEquations(terms, active, cam, T, robust, prior, H, g);
    bool accepted = false;
    for (int attempt = 0; attempt < 8 && !accepted; ++attempt) {
      Eigen::Matrix<double, 6, 6> A = H;
      A.diagonal() += lambda * H.diagonal().cwiseMax(1e-9);
      const Eigen::Matrix<double, 6, 1> d = A.ldlt().solve(-g);
      if (!d.allFinite()) return T;
      const Eigen::Isometry3d trial = applyStep(d, T);
      const double trial_cost = totalCost(terms, active, cam, trial, robust, prior);
      if (trial_cost < cost) {
        const bool converged = d.squaredNorm() < 1e-16 || cost - trial_cost < 1e-9 * cost;
        T = trial;
        cost = trial_cost;
        lambda = std::max(lambda * 0.1, 1e-10);
        accepted = true;
        if (converged) return T;
      } else {
        lambda *= 10.0;
      }
    }
    if (!accepted) break;  // no step lowers the cost: at a minimum
  }
  return T;
}

// The four rounds over the terms from T; inlier[k] says whether term k
// fits at the end. Returns false (T untouched) when the solution is not finite.
bool solveRounds(const std::vector<PoseTerm>& terms, const camera::PinholeCamera& cam, Eigen::Isometry3d& T_io,
                 const PosePrior* prior, std::vector<char>& inlier) {
  Eigen::Isometry3d T = T_io;
  inlier.assign(terms.size(), 1);
  for (int round = 0; round < kRounds; ++round) {
    if (std::count(inlier.begin(), inlier.end(), 1) < 3) break;
    T = solveRound(terms, inlier, cam, T, round < kRounds - 1, prior);
    for (size_t k = 0; k < terms.size(); ++k) {
      inlier[k] = chi2(terms[k], cam, T) <= (terms[k].stereo ? kChi2Stereo : kChi2Mono);
    }
  }
  if (!T.matrix().allFinite()) return false;
  T_io = T;
  return true;
}

}  // namespace

int optimizePose(map::Frame& frame, const camera::PinholeCamera& cam, const features::ScaleInfo& scales,
                 const PosePrior* prior) {
  if (!frame.T_cw.matrix().allFinite()) {
    std::fill(frame.outlier.begin(), frame.outlier.end(), 0);
    return 0;
  }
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
    const Eigen::Vector3d X = mp->position();
    if (!X.allFinite()) {
      frame.outlier[i] = 1;
      continue;
    }
    const int level = frame.features.keypoints[i].octave;
    const cv::Point2f& pt = frame.features.points[i];
    const bool stereo = frame.features.u_right[i] > 0;
    terms.push_back({i, stereo, scales.inv_sigma2[static_cast<size_t>(level)], X,
                     Eigen::Vector3d(pt.x, pt.y, stereo ? frame.features.u_right[i] : 0.0)});
  }
  if (terms.size() < 3) return 0;
  std::vector<char> inlier;
  if (!solveRounds(terms, cam, frame.T_cw, prior, inlier)) {
    // A degenerate problem diverged: keep the prior pose and report no
    // inliers, so tracking calls the frame lost instead of publishing a NaN
    // pose.
    std::fill(frame.outlier.begin(), frame.outlier.end(), 0);
    return 0;
  }
  int inliers = 0;
  for (size_t k = 0; k < terms.size(); ++k) {
    frame.outlier[terms[k].index] = inlier[k] ? 0 : 1;
    inliers += inlier[k];
  }
  return inliers;
}

int optimizePose(const std::vector<PoseObservation>& observations, const camera::PinholeCamera& cam,
                 Eigen::Isometry3d& T_cw, const PosePrior* prior) {
  if (!T_cw.matrix().allFinite()) return 0;
  std::vector<PoseTerm> terms;
  terms.reserve(observations.size());
  for (size_t i = 0; i < observations.size(); ++i) {
    const PoseObservation& o = observations[i];
    if (!o.point || o.point->isBad() || o.point->isExcluded()) continue;
    const Eigen::Vector3d X = o.point->position();
    if (!X.allFinite()) continue;
    const bool stereo = o.obs.z() > 0;
    terms.push_back({i, stereo, o.info, X, Eigen::Vector3d(o.obs.x(), o.obs.y(), stereo ? o.obs.z() : 0.0)});
  }
  if (terms.size() < 3) return 0;
  std::vector<char> inlier;
  if (!solveRounds(terms, cam, T_cw, prior, inlier)) return 0;
  return static_cast<int>(std::count(inlier.begin(), inlier.end(), 1));
}

}  // namespace geoyolo::optimization
