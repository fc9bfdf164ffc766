// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>

#include <optional>
#include <string>

#include "geoyolo_slam/camera/camera_config.h"

namespace geoyolo::ros_io {

/// The camera a node works with (the tracking, local mapping and dense
/// nodes all call it, so that they agree): the config's, replaced by the
/// first camera_info on `topic` (resolved in `nh`, remappable) if one comes
/// within `wait_s` (camera::adoptRecordedCamera: a warning naming both when they
/// disagree; the OpenNI driver defaults never replace a calibration). The
/// player publishes one, latched, before it plays; a camera driver or
/// `rosbag play` publishes one with every image. No camera_info in time (or
/// wait_s 0): the config's, with a warning when wait_s > 0. Logs which it
/// took, as `who`. Throws geoyolo::Error when the recorded intrinsics cannot
/// be a camera's (camera::checkIntrinsics).
camera::CameraConfig resolveCamera(ros::NodeHandle nh, const std::string& topic, camera::CameraConfig config,
                                   double wait_s, const std::string& who);

/// ~camera_info_wait_s of a node (default 3 s; negative refused).
double cameraInfoWait(ros::NodeHandle& pnh);

}  // namespace geoyolo::ros_io
