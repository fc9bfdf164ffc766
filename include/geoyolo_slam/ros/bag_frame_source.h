// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <memory>
#include <optional>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <string>
#include <vector>

#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/io/frame_source.h"
#include "geoyolo_slam/ros/tum_bag_writer.h"

namespace geoyolo::ros_io {

/// Frames of a rosbag in the TUM layout (topics of TumBagLayout): colour
/// rgb8 / bgr8 / mono8, depth 32FC1 metres or 16UC1 millimetres (REP 118),
/// associated by stamp within max_dt; groundtruth from /tf (world -> kinect)
/// when present. Messages are indexed once and decoded on demand.
class BagFrameSource : public io::FrameSource {
 public:
  /// Throws geoyolo::Error for a missing / unreadable bag or one without the
  /// colour or depth topic.
  BagFrameSource(const std::string& path, double max_dt, const TumBagLayout& layout = {});

  size_t size() const override { return pairs_.size(); }
  io::RgbdFrame load(size_t i) const override;
  double depthStamp(size_t i) const override;
  const io::Trajectory& groundtruth() const override { return groundtruth_; }
  size_t unmatchedRgb() const override { return rgb_.size() - pairs_.size(); }
  std::string name() const override { return path_; }
  /// The first camera_info on the colour camera's info topic, if the bag has one.
  const camera::RecordedCamera* recordedCamera() const override { return camera_ ? &*camera_ : nullptr; }

 private:
  std::string path_;
  TumBagLayout layout_;
  std::unique_ptr<rosbag::Bag> bag_;
  std::unique_ptr<rosbag::View> view_;
  std::vector<rosbag::MessageInstance> rgb_, depth_;
  std::vector<std::pair<size_t, size_t>> pairs_;
  io::Trajectory groundtruth_;
  std::optional<camera::RecordedCamera> camera_;
};

/// A TUM/Bonn folder or a TUM-layout bag, by what `path` is, read with the
/// config's association tolerance and depth encoding.
std::unique_ptr<io::FrameSource> openFrameSource(const std::string& path, const camera::CameraConfig& camera);

}  // namespace geoyolo::ros_io
