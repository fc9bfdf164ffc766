// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>

namespace geoyolo::map {

/// True motion state of an object (docs/architecture.md 5), decided at keyframes.
enum class MotionState : uint8_t { kUnknown = 0, kStatic = 1, kMoving = 2 };

/// A segmented object followed across frames (class + IoU of the box with
/// the box predicted from the object's image velocity).
struct TrackedObject {
  uint16_t label = 0;      ///< value in this frame's label image
  int track_id = -1;       ///< the same physical object in every frame
  std::string class_name;
  uint8_t group = 0;       ///< detection::ClassGroup
  cv::Rect box;
  MotionState state = MotionState::kUnknown;
  double outlier_ratio = -1;  ///< of the last decision (-1: none yet)
  uint64_t frame_id = 0;      ///< frame of `box`
  cv::Point2f velocity{0, 0};  ///< of the box centre, px per frame (predicts the box for association)
};

}  // namespace geoyolo::map
