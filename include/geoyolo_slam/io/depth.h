// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "geoyolo_slam/camera/camera_config.h"

namespace geoyolo::io {

/// Converts a raw depth image to CV_32FC1 metres with 0 marking invalid
/// pixels (holes, NaN, negative, beyond spec.max_depth_m).
/// The raw type must match the declared encoding (CV_16UC1 for kUInt16Scaled,
/// CV_32FC1 for kFloat32Metres): mixing the TUM PNG scale (1/5000) with the
/// rosbag one (metres) is the most common RGB-D user error, so a mismatch
/// throws geoyolo::Error naming `source` instead of guessing.
cv::Mat decodeDepth(const cv::Mat& raw, const camera::DepthSpec& spec, const std::string& source);

/// Inverse of decodeDepth for kUInt16Scaled: metres -> 16-bit units, rounded,
/// saturated at 65535 (values out of range become 0 = invalid).
cv::Mat encodeDepth16(const cv::Mat& depth_m, double factor);

/// Human-readable OpenCV type ("CV_16UC1") for error messages.
std::string cvTypeName(int type);

}  // namespace geoyolo::io
