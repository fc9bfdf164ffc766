// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/tracking/tracker.h"

namespace geoyolo::dense {

/// Reads the optional `dense:` section of a config YAML (defaults for every
/// key left out). Throws geoyolo::Error naming the file and key on bad values.
DenseParams loadDenseParams(const std::string& yaml_path);

Intrinsics intrinsicsOf(const io::CameraConfig& camera);

/// The dense mapper's input for a frame the tracker made a keyframe: its id,
/// pose and objects' motion states, with the images the tracker saw.
DenseKeyFrameInput keyFrameInput(const tracking::TrackingResult& r, double stamp, const cv::Mat& bgr,
                                 const cv::Mat& depth_m, const cv::Mat& labels);

}  // namespace geoyolo::dense
