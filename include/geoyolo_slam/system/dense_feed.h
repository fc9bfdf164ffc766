// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <opencv2/core.hpp>

#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/system/frame_pipeline.h"
#include "geoyolo_slam/tracking/tracker.h"

/// Where the tracker's keyframes become the dense mapper's input: dense
/// mapping knows its own input type only, not the tracker. Header-only (the
/// dense library sits on the core library, which holds the pipeline).
namespace geoyolo::system {

/// The dense mapper's input for a frame the tracker made a keyframe: its id,
/// pose and objects' motion states, with the images the tracker saw.
inline dense::DenseKeyFrameInput denseKeyFrameInput(const tracking::TrackingResult& r, double stamp,
                                                    const cv::Mat& bgr, const cv::Mat& depth_m,
                                                    const cv::Mat& labels) {
  dense::DenseKeyFrameInput in;
  in.id = r.keyframe_id;
  in.stamp = stamp;
  in.T_wc = r.T_wc;
  in.bgr = bgr;
  in.depth_m = depth_m;
  in.labels = labels;
  in.objects = r.objects;
  return in;
}

/// The same for a keyframe the pipeline hands to its sink.
inline dense::DenseKeyFrameInput denseKeyFrameInput(const KeyframeOutput& k) {
  return denseKeyFrameInput(k.result, k.stamp, k.bgr, k.depth_m, k.labels);
}

}  // namespace geoyolo::system
