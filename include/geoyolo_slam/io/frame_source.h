// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "geoyolo_slam/camera/camera_config.h"
#include "geoyolo_slam/io/trajectory_io.h"
#include "geoyolo_slam/io/tum_dataset.h"

namespace geoyolo::io {

/// A sequence of associated rgb/depth frames with optional groundtruth:
/// a TUM/Bonn folder (TumFolderSource) or a rosbag (ros_io::BagFrameSource).
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual size_t size() const = 0;
  /// Frame i: BGR8 colour, CV_32F depth in metres. Throws geoyolo::Error
  /// naming the file / topic when it cannot be decoded.
  virtual RgbdFrame load(size_t i) const = 0;
  virtual double depthStamp(size_t i) const = 0;
  virtual const Trajectory& groundtruth() const = 0;
  virtual size_t unmatchedRgb() const = 0;
  virtual std::string name() const = 0;
  /// The intrinsics recorded with the frames (a bag's camera_info), or null.
  virtual const camera::RecordedCamera* recordedCamera() const { return nullptr; }
};

class TumFolderSource : public FrameSource {
 public:
  TumFolderSource(const std::string& folder, const TumDatasetReader::Options& options) : reader_(folder, options) {}
  size_t size() const override { return reader_.size(); }
  RgbdFrame load(size_t i) const override { return reader_.load(i); }
  double depthStamp(size_t i) const override { return reader_.records()[i].depth_stamp; }
  const Trajectory& groundtruth() const override { return reader_.groundtruth(); }
  size_t unmatchedRgb() const override { return reader_.unmatchedRgb(); }
  std::string name() const override { return reader_.folder(); }
  const TumDatasetReader& reader() const { return reader_; }

 private:
  TumDatasetReader reader_;
};

}  // namespace geoyolo::io
