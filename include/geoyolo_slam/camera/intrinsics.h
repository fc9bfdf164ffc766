// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

namespace geoyolo::camera {

/// Image size and pinhole parameters of an undistorted image: what the
/// renderer draws with and the dense mapper back-projects with.
struct Intrinsics {
  int width = 640, height = 480;
  double fx = 525.0, fy = 525.0, cx = 319.5, cy = 239.5;
};

}  // namespace geoyolo::camera
