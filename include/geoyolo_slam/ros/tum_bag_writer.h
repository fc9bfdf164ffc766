// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/io/tum_dataset.h"

namespace geoyolo::ros_io {

/// Topic and frame names of the official TUM RGB-D rosbags.
struct TumBagLayout {
  std::string rgb_topic = "/camera/rgb/image_color";
  std::string depth_topic = "/camera/depth/image";
  std::string rgb_info_topic = "/camera/rgb/camera_info";
  std::string depth_info_topic = "/camera/depth/camera_info";
  std::string tf_topic = "/tf";
  std::string camera_frame = "openni_rgb_optical_frame";  ///< depth is registered to rgb
  std::string world_frame = "world";
  std::string groundtruth_frame = "kinect";  ///< child frame of the groundtruth tf
};

struct BagWriteSummary {
  size_t frames = 0;
  size_t groundtruth_poses = 0;
};

/// Writes every associated frame of `dataset` into a ROS 1 bag: rgb as rgb8,
/// depth as 32FC1 metres (invalid = NaN, REP 118), a camera_info per image
/// built from `camera`, and the groundtruth (if any) as tf world -> kinect.
/// Bag time = dataset timestamps. The bag is written to a temporary name and
/// renamed at the end, so an interrupted conversion leaves no truncated bag.
/// Throws geoyolo::Error naming the file on any failure.
BagWriteSummary writeTumBag(const io::TumDatasetReader& dataset, const camera::CameraConfig& camera,
                            const std::string& bag_path, const TumBagLayout& layout = {});

}  // namespace geoyolo::ros_io
