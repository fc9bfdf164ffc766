// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>

/// Rotation vectors and the 6-vector pose steps of the optimizers and the
/// motion model: (rotation vector, translation), applied on the left.
namespace geoyolo {

using Vector6d = Eigen::Matrix<double, 6, 1>;

/// [v]x, the cross-product matrix of v (any scalar: double or a ceres::Jet).
template <typename T>
Eigen::Matrix<T, 3, 3> skew(const Eigen::Matrix<T, 3, 1>& v) {
  Eigen::Matrix<T, 3, 3> S;
  S << T(0.0), -v(2), v(1), v(2), T(0.0), -v(0), -v(1), v(0), T(0.0);
  return S;
}

/// exp of so(3): the rotation by |w| about w / |w|; the identity below 1e-15 rad.
inline Eigen::Matrix3d rotationFromVector(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

/// log of SO(3): the rotation vector (angle times axis) of R.
inline Eigen::Vector3d rotationVector(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

/// The pose [exp(d_rotation) | d_translation] of a step d = (rotation vector, translation).
inline Eigen::Isometry3d poseFromStep(const Vector6d& d) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = rotationFromVector(d.head<3>());
  T.translation() = d.tail<3>();
  return T;
}

/// The step of a pose, the inverse of poseFromStep: (rotation vector, translation).
inline Vector6d stepOfPose(const Eigen::Isometry3d& T) {
  Vector6d d;
  d.head<3>() = rotationVector(T.rotation());
  d.tail<3>() = T.translation();
  return d;
}

}  // namespace geoyolo
