// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>

namespace geoyolo::optimization {

/// d (u, v, u_right) / d p_c of the pinhole projection of a camera-frame
/// point p_c, with ORB-SLAM's virtual right coordinate u_right = u - bf / z
/// (third row; zero for a monocular observation).
inline Eigen::Matrix3d projectionJacobian(const Eigen::Vector3d& pc, double fx, double fy, double bf, bool stereo) {
  const double inv_z = 1.0 / pc.z();
  const double inv_z2 = inv_z * inv_z;
  Eigen::Matrix3d J;
  J << fx * inv_z, 0, -fx * pc.x() * inv_z2,  //
      0, fy * inv_z, -fy * pc.y() * inv_z2,   //
      fx * inv_z, 0, -fx * pc.x() * inv_z2 + bf * inv_z2;
  if (!stereo) J.row(2).setZero();
  return J;
}

/// d p_c / d delta for p_c = exp(delta) T p, delta = (rotation, translation)
/// at 0 (a left perturbation of T_cw): [-[p_c]x  I].
inline Eigen::Matrix<double, 3, 6> leftPerturbationJacobian(const Eigen::Vector3d& pc) {
  Eigen::Matrix<double, 3, 6> J;
  J << 0, pc.z(), -pc.y(), 1, 0, 0,  //
      -pc.z(), 0, pc.x(), 0, 1, 0,   //
      pc.y(), -pc.x(), 0, 0, 0, 1;
  return J;
}

/// One keypoint observation with its intrinsics.
/// RGB-D observations carry a virtual right coordinate ur = u - bf/z
/// (ORB-SLAM's "stereo" observation): the depth then constrains the point's
/// distance with pixel-like noise; ur < 0 means a monocular observation.
struct Observation {
  double u, v, ur, sqrt_info, fx, fy, cx, cy, bf;

  bool stereo() const { return ur >= 0; }

  /// Whitened residual (2 or 3 rows) of the camera-frame point pc; a point
  /// behind the camera gets a large constant residual and returns false.
  bool residual(const Eigen::Vector3d& pc, double* r) const {
    if (!(pc.z() > 1e-6)) {
      r[0] = r[1] = 1e3;
      if (stereo()) r[2] = 1e3;
      return false;
    }
    const double inv_z = 1.0 / pc.z();
    const double pu = fx * pc.x() * inv_z + cx;
    r[0] = sqrt_info * (pu - u);
    r[1] = sqrt_info * (fy * pc.y() * inv_z + cy - v);
    if (stereo()) r[2] = sqrt_info * (pu - bf * inv_z - ur);
    return true;
  }
};

}  // namespace geoyolo::optimization
