// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/optimization/ba_terms.h"

#include <ceres/jet.h>

#include <cmath>

#include "geoyolo_slam/common/rotation.h"

namespace geoyolo::optimization {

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

bool LeftPerturbedPose::Plus(const double* x, const double* delta, double* out) const {
  const Eigen::Matrix3d dR = rotationFromVector(Eigen::Map<const Eigen::Vector3d>(delta));
  const Eigen::Matrix3d R = dR * Eigen::Map<const RowMajor3>(x);
  Eigen::Map<RowMajor3> R_out(out);
  Eigen::Map<Eigen::Vector3d> t_out(out + 9);
  R_out = Eigen::Quaterniond(R).normalized().toRotationMatrix();
  t_out = dR * Eigen::Map<const Eigen::Vector3d>(x + 9) + Eigen::Map<const Eigen::Vector3d>(delta + 3);
  return true;
}

bool LeftPerturbedPose::PlusJacobian(const double*, double* J) const {
  Eigen::Map<Eigen::Matrix<double, kPoseSize, 6, Eigen::RowMajor>> m(J);
  m.setZero();
  m.topRows<6>().setIdentity();
  return true;
}

bool LeftPerturbedPose::Minus(const double* y, const double* x, double* delta) const {
  const Eigen::Matrix3d dR = Eigen::Map<const RowMajor3>(y) * Eigen::Map<const RowMajor3>(x).transpose();
  Eigen::Map<Eigen::Vector3d> w(delta), dt(delta + 3);
  w = rotationVector(dR);
  dt = Eigen::Map<const Eigen::Vector3d>(y + 9) - dR * Eigen::Map<const Eigen::Vector3d>(x + 9);
  return true;
}

bool LeftPerturbedPose::MinusJacobian(const double*, double* J) const {
  Eigen::Map<Eigen::Matrix<double, 6, kPoseSize, Eigen::RowMajor>> m(J);
  m.setZero();
  m.leftCols<6>().setIdentity();
  return true;
}

RigidSegmentCost::RigidSegmentCost(const SegmentMeasurement& k, const SegmentMeasurement& k2) : m_{k, k2} {
  set_num_residuals(6);
  for (int b : {kPoseSize, kPoseSize, 3, 3}) mutable_parameter_block_sizes()->push_back(b);
}

bool RigidSegmentCost::Evaluate(double const* const* params, double* r, double** jacobians) const {
  const Eigen::Vector3d d = Eigen::Map<const Eigen::Vector3d>(params[2]) - Eigen::Map<const Eigen::Vector3d>(params[3]);
  Eigen::Matrix3d R[2];
  Eigen::Vector3d Rd[2];
  for (int k = 0; k < 2; ++k) {
    R[k] = Eigen::Map<const RowMajor3>(params[k]);
    Rd[k] = R[k] * d;
    Eigen::Map<Eigen::Vector3d>(r + 3 * k) = (Rd[k] - m_[k].s) / m_[k].sigma;
  }
  if (!jacobians) return true;
  for (int k = 0; k < 2; ++k) {
    if (!jacobians[k]) continue;
    // d(exp(w) R d) / dw = -[R d]x; the translation does not enter.
    Eigen::Map<Eigen::Matrix<double, 6, kPoseSize, Eigen::RowMajor>> J(jacobians[k]);
    J.setZero();
    J.block<3, 3>(3 * k, 0) = -skew<double>(Rd[k]) / m_[k].sigma;
  }
  for (int p = 0; p < 2; ++p) {
    if (!jacobians[2 + p]) continue;
    Eigen::Map<Eigen::Matrix<double, 6, 3, Eigen::RowMajor>> J(jacobians[2 + p]);
    const double sign = p == 0 ? 1.0 : -1.0;
    for (int k = 0; k < 2; ++k) J.block<3, 3>(3 * k, 0) = sign * R[k] / m_[k].sigma;
  }
  return true;
}

EpipolarCost::EpipolarCost(const Eigen::Vector2d& x1, const Eigen::Vector2d& x2, double focal, double sqrt_info)
    : x1_(x1), x2_(x2), scale_(focal * sqrt_info) {
  set_num_residuals(1);
  mutable_parameter_block_sizes()->push_back(kPoseSize);
  mutable_parameter_block_sizes()->push_back(kPoseSize);
}

bool EpipolarCost::Evaluate(double const* const* params, double* r, double** jacobians) const {
  // Dual numbers over the two poses' left perturbations (w1, v1, w2, v2) at
  // zero: exp(w) = I + [w]x to first order, which is exact for the Jacobian.
  using Jet = ceres::Jet<double, 12>;
  using M3 = Eigen::Matrix<Jet, 3, 3>;
  using V3 = Eigen::Matrix<Jet, 3, 1>;
  M3 R[2];
  V3 t[2];
  for (int k = 0; k < 2; ++k) {
    const Eigen::Matrix3d R0 = Eigen::Map<const RowMajor3>(params[k]);
    const Eigen::Vector3d t0 = Eigen::Map<const Eigen::Vector3d>(params[k] + 9);
    V3 w, v;
    for (int i = 0; i < 3; ++i) {
      w(i) = Jet(0.0, 6 * k + i);
      v(i) = Jet(0.0, 6 * k + 3 + i);
    }
    const M3 W = skew(w);
    const M3 R0j = R0.cast<Jet>();
    R[k] = R0j + W * R0j;
    t[k] = t0.cast<Jet>() + W * t0.cast<Jet>() + v;
  }
  const M3 R21 = R[1] * R[0].transpose();
  const V3 t21 = t[1] - R21 * t[0];
  const M3 E = skew(t21) * R21;
  const V3 p1(Jet(x1_.x()), Jet(x1_.y()), Jet(1.0));
  const V3 p2(Jet(x2_.x()), Jet(x2_.y()), Jet(1.0));
  const V3 l2 = E * p1;                // epipolar line in image 2
  const V3 l1 = E.transpose() * p2;    // and in image 1
  const Jet denom2 = l2(0) * l2(0) + l2(1) * l2(1) + l1(0) * l1(0) + l1(1) * l1(1);
  Jet e(0.0);
  // Without a baseline E vanishes: no information, a zero residual.
  if (denom2.a > 1e-24) e = p2.dot(l2) / sqrt(denom2) * scale_;
  r[0] = e.a;
  if (!jacobians) return true;
  for (int k = 0; k < 2; ++k) {
    if (!jacobians[k]) continue;
    Eigen::Map<Eigen::Matrix<double, 1, kPoseSize>> J(jacobians[k]);
    J.setZero();
    for (int i = 0; i < 6; ++i) J(i) = e.v(6 * k + i);
  }
  return true;
}

}  // namespace geoyolo::optimization
