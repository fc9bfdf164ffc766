// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/bag_frame_source.h"
#include "geoyolo_slam/ros/camera_info.h"

#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>

#include <Eigen/Geometry>
#include <cstring>
#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/depth.h"

namespace geoyolo::ros_io {

namespace {
void checkSize(int width, int height, size_t step, size_t bytes_per_pixel, size_t data_size, const std::string& what) {
  if (width <= 0 || height <= 0 || step < static_cast<size_t>(width) * bytes_per_pixel ||
      data_size < step * static_cast<size_t>(height)) {
    throw Error(what + ": image data does not match its size " + std::to_string(width) + "x" + std::to_string(height));
  }
}
}  // namespace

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

std::unique_ptr<io::FrameSource> openFrameSource(const std::string& path, const io::CameraConfig& camera) {
  if (std::filesystem::is_directory(path)) {
    return std::make_unique<io::TumFolderSource>(
        path, io::TumDatasetReader::Options{camera.max_association_dt_s, camera.depth});
  }
  return std::make_unique<BagFrameSource>(path, camera.max_association_dt_s);
}

sensor_msgs::CameraInfo cameraInfoMsg(const io::CameraConfig& c, const ros::Time& stamp, const std::string& frame_id) {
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
    return io::decodeDepth(view, {io::DepthEncoding::kFloat32Metres, 1.0, 0.0}, what);
  }
  if (encoding == "16UC1" || encoding == "mono16") {
    const cv::Mat view(height, width, CV_16UC1, const_cast<uint8_t*>(data), step);
    return io::decodeDepth(view, {io::DepthEncoding::kUInt16Scaled, 1000.0, 0.0}, what);  // REP 118: millimetres
  }
  throw Error(what + ": unsupported depth encoding '" + encoding + "' (32FC1 metres or 16UC1 millimetres)");
}

BagFrameSource::BagFrameSource(const std::string& path, double max_dt, const TumBagLayout& layout)
    : path_(path), layout_(layout) {
  if (!std::filesystem::is_regular_file(path)) throw Error("bag not found: " + path);
  try {
    bag_ = std::make_unique<rosbag::Bag>(path, rosbag::bagmode::Read);
    view_ = std::make_unique<rosbag::View>(*bag_);
    std::vector<double> rgb_stamps, depth_stamps;
    for (const rosbag::MessageInstance& m : *view_) {
      if (m.getTopic() == layout.rgb_topic && m.isType<sensor_msgs::Image>()) {
        rgb_.push_back(m);
      } else if (m.getTopic() == layout.depth_topic && m.isType<sensor_msgs::Image>()) {
        depth_.push_back(m);
      } else if (!camera_ && m.getTopic() == layout.rgb_info_topic && m.isType<sensor_msgs::CameraInfo>()) {
        camera_ = recordedCameraOf(*m.instantiate<sensor_msgs::CameraInfo>(), path + " " + layout.rgb_info_topic);
      } else if (m.getTopic() == layout.tf_topic && m.isType<tf2_msgs::TFMessage>()) {
        const auto tf = m.instantiate<tf2_msgs::TFMessage>();
        for (const auto& t : tf->transforms) {
          if (t.child_frame_id != layout.groundtruth_frame) continue;
          io::StampedPose p;
          p.stamp = t.header.stamp.toSec();
          p.pose.translation() = Eigen::Vector3d(t.transform.translation.x, t.transform.translation.y, t.transform.translation.z);
          p.pose.linear() = Eigen::Quaterniond(t.transform.rotation.w, t.transform.rotation.x, t.transform.rotation.y,
                                               t.transform.rotation.z).normalized().toRotationMatrix();
          groundtruth_.push_back(p);
        }
      }
    }
    auto stamp = [](const rosbag::MessageInstance& m) {
      return m.instantiate<sensor_msgs::Image>()->header.stamp.toSec();
    };
    for (const auto& m : rgb_) rgb_stamps.push_back(stamp(m));
    for (const auto& m : depth_) depth_stamps.push_back(stamp(m));
    if (rgb_.empty()) throw Error("bag " + path + " has no sensor_msgs/Image on " + layout.rgb_topic);
    if (depth_.empty()) throw Error("bag " + path + " has no sensor_msgs/Image on " + layout.depth_topic);
    pairs_ = io::associateStamps(rgb_stamps, depth_stamps, max_dt);
    if (pairs_.empty()) throw Error("bag " + path + ": no rgb/depth pair within " + std::to_string(max_dt) + " s");
  } catch (const rosbag::BagException& e) {
    throw Error("cannot read bag " + path + ": " + e.what());
  }
  std::sort(groundtruth_.begin(), groundtruth_.end(),
            [](const io::StampedPose& a, const io::StampedPose& b) { return a.stamp < b.stamp; });
}

io::RgbdFrame BagFrameSource::load(size_t i) const {
  if (i >= pairs_.size()) throw Error("frame index out of range in " + path_);
  try {
    const auto rgb = rgb_[pairs_[i].first].instantiate<sensor_msgs::Image>();
    const auto depth = depth_[pairs_[i].second].instantiate<sensor_msgs::Image>();
    const std::string wr = path_ + " " + layout_.rgb_topic, wd = path_ + " " + layout_.depth_topic;
    checkSize(static_cast<int>(rgb->width), static_cast<int>(rgb->height), rgb->step,
              rgb->encoding == "mono8" ? 1 : 3, rgb->data.size(), wr);
    checkSize(static_cast<int>(depth->width), static_cast<int>(depth->height), depth->step,
              depth->encoding == "32FC1" ? 4 : 2, depth->data.size(), wd);
    io::RgbdFrame f;
    f.index = i;
    f.stamp = rgb->header.stamp.toSec();
    f.rgb_path = wr;
    f.depth_path = wd;
    f.bgr = colourToBgr(rgb->encoding, static_cast<int>(rgb->width), static_cast<int>(rgb->height), rgb->step,
                        rgb->data.data(), wr);
    f.depth_m = depthToMetres(depth->encoding, static_cast<int>(depth->width), static_cast<int>(depth->height),
                              depth->step, depth->data.data(), wd);
    if (f.bgr.size() != f.depth_m.size()) throw Error(path_ + ": colour and depth images differ in size");
    return f;
  } catch (const rosbag::BagException& e) {
    throw Error("cannot read bag " + path_ + ": " + e.what());
  }
}

double BagFrameSource::depthStamp(size_t i) const {
  return depth_[pairs_[i].second].instantiate<sensor_msgs::Image>()->header.stamp.toSec();
}

}  // namespace geoyolo::ros_io
