// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

namespace geoyolo::camera {

/// Kinect-like depth noise, standard deviation at depth z (metres):
/// sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 (Nguyen et al. 2012). The motion
/// check, the back-end's rigid segments and the synthetic sensor use it.
inline double depthSigma(double z) { return 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4); }

}  // namespace geoyolo::camera
