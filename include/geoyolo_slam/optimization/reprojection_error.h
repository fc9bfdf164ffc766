// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ceres/rotation.h>

namespace geoyolo::optimization {

/// One keypoint observation with its intrinsics.
/// RGB-D observations carry a virtual right coordinate ur = u - bf/z
/// (ORB-SLAM's "stereo" observation): the depth then constrains the point's
/// distance with pixel-like noise; ur < 0 means a monocular observation.
/// Pose parameters: angle-axis (3) + translation (3), world -> camera.
struct Observation {
  double u, v, ur, sqrt_info, fx, fy, cx, cy, bf;

  template <typename T>
  void residual(const T* pose, const T* point, T* r) const {
    T pc[3];
    ceres::AngleAxisRotatePoint(pose, point, pc);
    pc[0] += pose[3], pc[1] += pose[4], pc[2] += pose[5];
    if (pc[2] <= T(1e-6)) {  // behind the camera: a large, constant residual
      r[0] = r[1] = T(1e3);
      if (ur >= 0) r[2] = T(1e3);
      return;
    }
    const T inv_z = T(1.0) / pc[2];
    const T pu = T(fx) * pc[0] * inv_z + T(cx);
    r[0] = T(sqrt_info) * (pu - T(u));
    r[1] = T(sqrt_info) * (T(fy) * pc[1] * inv_z + T(cy) - T(v));
    if (ur >= 0) r[2] = T(sqrt_info) * (pu - T(bf) * inv_z - T(ur));
  }
};

/// Residual over pose and point (bundle adjustment).
struct ReprojectionError {
  explicit ReprojectionError(const Observation& o) : obs(o) {}
  template <typename T>
  bool operator()(const T* pose, const T* point, T* r) const {
    obs.residual(pose, point, r);
    return true;
  }
  Observation obs;
};

}  // namespace geoyolo::optimization
