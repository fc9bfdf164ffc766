// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/sensor_conversions.h"

#include <algorithm>
#include <cstring>
#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/depth.h"

namespace geoyolo::ros_io {

void checkImageSize(int width, int height, size_t step, size_t bytes_per_pixel, size_t data_size,
                    const std::string& what) {
  if (width <= 0 || height <= 0 || step < static_cast<size_t>(width) * bytes_per_pixel ||
      data_size < step * static_cast<size_t>(height)) {
    throw Error(what + ": image data does not match its size " + std::to_string(width) + "x" + std::to_string(height));
  }
}

cv::Mat colourToBgr(const std::string& encoding, int width, int height, size_t step, const uint8_t* data,
                    const std::string& what) {
  cv::Mat out;
  if (encoding == "rgb8" || encoding == "bgr8") {
    const cv::Mat view(height, width, CV_8UC3, const_cast<uint8_t*>(data), step);
    if (encoding == "rgb8") cv::cvtColor(view, out, cv::COLOR_RGB2BGR);
    else out = view.clone();
  } else if (encoding == "mono8") {
    const cv::Mat view(height, width, CV_8UC1, const_cast<uint8_t*>(data), step);
    cv::cvtColor(view, out, cv::COLOR_GRAY2BGR);
  } else {
    throw Error(what + ": unsupported colour encoding '" + encoding + "' (rgb8, bgr8, mono8)");
  }
  return out;
}

sensor_msgs::CameraInfo cameraInfoMsg(const camera::CameraConfig& c, const ros::Time& stamp,
                                      const std::string& frame_id) {
  sensor_msgs::CameraInfo info;
  info.header.stamp = stamp;
  info.header.frame_id = frame_id;
  info.width = static_cast<uint32_t>(c.width);
  info.height = static_cast<uint32_t>(c.height);
  info.distortion_model = "plumb_bob";
  info.D.assign(c.distortion.begin(), c.distortion.end());
  info.K = {c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1};
  info.R = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  info.P = {c.fx, 0, c.cx, 0, 0, c.fy, c.cy, 0, 0, 0, 1, 0};
  return info;
}

sensor_msgs::Image toImageMsg(const cv::Mat& m, const std::string& encoding, const ros::Time& stamp,
                              const std::string& frame_id) {
  sensor_msgs::Image img;
  img.header.stamp = stamp;
  img.header.frame_id = frame_id;
  img.height = static_cast<uint32_t>(m.rows);
  img.width = static_cast<uint32_t>(m.cols);
  img.encoding = encoding;
  img.is_bigendian = 0;
  img.step = static_cast<uint32_t>(m.cols * m.elemSize());
  img.data.resize(static_cast<size_t>(img.step) * img.height);
  for (int r = 0; r < m.rows; ++r) std::memcpy(&img.data[static_cast<size_t>(r) * img.step], m.ptr(r), img.step);
  return img;
}

cv::Mat depthToMetres(const std::string& encoding, int width, int height, size_t step, const uint8_t* data,
                      const std::string& what) {
  if (encoding == "32FC1") {
    const cv::Mat view(height, width, CV_32FC1, const_cast<uint8_t*>(data), step);
    return io::decodeDepth(view, {camera::DepthEncoding::kFloat32Metres, 1.0, 0.0}, what);
  }
  if (encoding == "16UC1" || encoding == "mono16") {
    const cv::Mat view(height, width, CV_16UC1, const_cast<uint8_t*>(data), step);
    return io::decodeDepth(view, {camera::DepthEncoding::kUInt16Scaled, 1000.0, 0.0}, what);  // REP 118: millimetres
  }
  throw Error(what + ": unsupported depth encoding '" + encoding + "' (32FC1 metres or 16UC1 millimetres)");
}

std::optional<camera::RecordedCamera> recordedCameraOf(const sensor_msgs::CameraInfo& info, const std::string& source) {
  camera::RecordedCamera c;
  c.source = source;
  c.width = static_cast<int>(info.width), c.height = static_cast<int>(info.height);
  c.fx = info.K[0], c.cx = info.K[2], c.fy = info.K[4], c.cy = info.K[5];
  for (size_t k = 0; k < std::min(info.D.size(), c.distortion.size()); ++k) c.distortion[k] = info.D[k];
  if (!(c.fx > 0)) return std::nullopt;
  return c;
}

}  // namespace geoyolo::ros_io
