// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <geoyolo_slam/ObjectMasks.h>

#include "geoyolo_slam/detection/segmentation.h"

namespace geoyolo::ros_io {

/// Segmentation <-> geoyolo_slam/ObjectMasks (labels as 16UC1 image).
geoyolo_slam::ObjectMasks toMasksMsg(const detection::Segmentation& seg, const std_msgs::Header& header);
/// Throws geoyolo::Error for a label image that is not 16UC1 or inconsistent.
detection::Segmentation fromMasksMsg(const geoyolo_slam::ObjectMasks& msg);

}  // namespace geoyolo::ros_io
