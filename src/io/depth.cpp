// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/io/depth.h"

#include <cmath>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::io {

std::string cvTypeName(int type) {
  static const char* depths[] = {"8U", "8S", "16U", "16S", "32S", "32F", "64F", "16F"};
  return std::string("CV_") + depths[CV_MAT_DEPTH(type)] + "C" + std::to_string(CV_MAT_CN(type));
}

cv::Mat decodeDepth(const cv::Mat& raw, const camera::DepthSpec& spec, const std::string& source) {
  if (raw.empty()) throw Error("depth image " + source + " is empty");
  const int expected = spec.encoding == camera::DepthEncoding::kUInt16Scaled ? CV_16UC1 : CV_32FC1;
  if (raw.type() != expected) {
    throw Error("depth image " + source + " is " + cvTypeName(raw.type()) +
                " but the config declares " + toString(spec.encoding) +
                (spec.encoding == camera::DepthEncoding::kUInt16Scaled
                     ? " (factor " + std::to_string(static_cast<int>(spec.factor)) + ")"
                     : std::string(" (metres)")));
  }
  const float max_m = spec.max_depth_m > 0 ? static_cast<float>(spec.max_depth_m) : INFINITY;
  cv::Mat out(raw.size(), CV_32FC1);
  if (spec.encoding == camera::DepthEncoding::kUInt16Scaled) {
    const float scale = static_cast<float>(1.0 / spec.factor);
    for (int r = 0; r < raw.rows; ++r) {
      const uint16_t* in = raw.ptr<uint16_t>(r);
      float* o = out.ptr<float>(r);
      for (int c = 0; c < raw.cols; ++c) {
        const float z = in[c] * scale;
        o[c] = z <= max_m ? z : 0.0f;
      }
    }
  } else {
    for (int r = 0; r < raw.rows; ++r) {
      const float* in = raw.ptr<float>(r);
      float* o = out.ptr<float>(r);
      for (int c = 0; c < raw.cols; ++c) {
        const float z = in[c];
        o[c] = (std::isfinite(z) && z > 0.0f && z <= max_m) ? z : 0.0f;
      }
    }
  }
  return out;
}

cv::Mat encodeDepth16(const cv::Mat& depth_m, double factor) {
  CV_Assert(depth_m.type() == CV_32FC1);
  cv::Mat out(depth_m.size(), CV_16UC1);
  for (int r = 0; r < depth_m.rows; ++r) {
    const float* in = depth_m.ptr<float>(r);
    uint16_t* o = out.ptr<uint16_t>(r);
    for (int c = 0; c < depth_m.cols; ++c) {
      const double v = std::isfinite(in[c]) ? std::round(in[c] * factor) : 0.0;
      o[c] = (v > 0.0 && v <= 65535.0) ? static_cast<uint16_t>(v) : 0;
    }
  }
  return out;
}

}  // namespace geoyolo::io
