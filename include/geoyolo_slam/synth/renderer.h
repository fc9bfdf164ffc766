// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <vector>

#include "geoyolo_slam/camera/depth_noise.h"
#include "geoyolo_slam/camera/intrinsics.h"
#include "geoyolo_slam/synth/scene.h"

namespace geoyolo::synth {

/// Noise-free render of one view.
struct RenderedView {
  cv::Mat bgr;        ///< CV_8UC3, shaded and textured, before sensor noise
  cv::Mat depth_m;    ///< CV_32FC1, exact z of the nearest surface (0 = nothing hit)
  cv::Mat labels;     ///< CV_16UC1, instance id of the nearest surface (0 = background)
  cv::Mat normal_dot; ///< CV_32FC1, |cos| of the angle between ray and surface normal
};

/// Ray-casts the boxes from a camera pose (T_wc, optical frame). Boxes are
/// culled per 16x16 pixel tile by their projected bounding rectangle, so a
/// pixel tests only the few boxes that can cover it.
RenderedView renderView(const std::vector<Box>& boxes, const Eigen::Isometry3d& T_wc,
                        const camera::Intrinsics& K);

/// Kinect-like sensor model (docs/architecture.md 3): depth noise sigma(z) = 0.0012 +
/// 0.0019 (z - 0.4)^2 m (Nguyen et al. 2012), holes at depth discontinuities
/// and grazing angles, random dropouts, nothing beyond max_depth_m or closer
/// than 0.4 m; colour gets slight blur and Gaussian noise. Deterministic in
/// (seed, frame).
struct SensorModel {
  double max_depth_m = 4.5;
  double min_depth_m = 0.4;
  double edge_hole_probability = 0.6;
  double dropout_probability = 0.003;
  double colour_noise_sigma = 2.0;  ///< grey levels
};

void applySensorModel(const RenderedView& clean, const SensorModel& model, uint32_t seed,
                      uint32_t frame, cv::Mat& bgr_out, cv::Mat& depth_m_out);

/// Kinect depth noise standard deviation at depth z (metres).
inline double kinectDepthSigma(double z) { return camera::depthSigma(z); }

}  // namespace geoyolo::synth
