// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/bag_frame_source.h"
#include "geoyolo_slam/ros/sensor_conversions.h"

#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>

#include <Eigen/Geometry>
#include <cstring>
#include <filesystem>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/depth.h"

namespace geoyolo::ros_io {

std::unique_ptr<io::FrameSource> openFrameSource(const std::string& path, const camera::CameraConfig& camera) {
  if (std::filesystem::is_directory(path)) {
    return std::make_unique<io::TumFolderSource>(
        path, io::TumDatasetReader::Options{camera.max_association_dt_s, camera.depth});
  }
  return std::make_unique<BagFrameSource>(path, camera.max_association_dt_s);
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
    checkImageSize(static_cast<int>(rgb->width), static_cast<int>(rgb->height), rgb->step,
              rgb->encoding == "mono8" ? 1 : 3, rgb->data.size(), wr);
    checkImageSize(static_cast<int>(depth->width), static_cast<int>(depth->height), depth->step,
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
