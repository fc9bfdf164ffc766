// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <geoyolo_slam/LoopEvent.h>
#include <visualization_msgs/Marker.h>

#include <string>
#include <vector>

#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/mapping/loop_detector.h"

namespace geoyolo::ros_io {

/// The loop as a message (docs/loop_closing.md). Under the map lock (the
/// candidate's camera centre is read from `map`).
geoyolo_slam::LoopEvent toLoopMsg(const mapping::LoopEvent& loop, const map::Map& map, const std::string& frame_id,
                                  bool corrected);

/// Every loop so far as one rviz marker: a line from each loop keyframe's
/// camera to the candidate's it saw (the latest message of each).
visualization_msgs::Marker loopMarker(const std::vector<geoyolo_slam::LoopEvent>& loops, const std::string& frame_id);

}  // namespace geoyolo::ros_io
