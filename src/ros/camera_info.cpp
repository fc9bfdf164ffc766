// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/camera_info.h"

#include <ros/topic.h>

#include <algorithm>
#include <cstdio>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/ros/sensor_conversions.h"

namespace geoyolo::ros_io {

camera::CameraConfig resolveCamera(ros::NodeHandle nh, const std::string& topic, camera::CameraConfig config,
                                   double wait_s, const std::string& who) {
  const std::string resolved = nh.resolveName(topic);
  char intrinsics[160];
  auto describe = [&intrinsics](const camera::CameraConfig& c) {
    std::snprintf(intrinsics, sizeof intrinsics, "%dx%d, fx %.2f fy %.2f cx %.2f cy %.2f", c.width, c.height, c.fx,
                  c.fy, c.cx, c.cy);
    return intrinsics;
  };
  if (wait_s <= 0) {
    ROS_INFO("geoyolo %s: intrinsics of the config (%s); %s not read (~camera_info_wait_s 0)", who.c_str(),
             describe(config), resolved.c_str());
    return config;
  }
  const auto info = ros::topic::waitForMessage<sensor_msgs::CameraInfo>(resolved, nh, ros::Duration(wait_s));
  if (!info) {
    ROS_WARN("geoyolo %s: no camera_info on %s within %.1f s: the config's intrinsics (%s)", who.c_str(),
             resolved.c_str(), wait_s, describe(config));
    return config;
  }
  const std::optional<camera::RecordedCamera> recorded = recordedCameraOf(*info, resolved);
  if (!recorded) {
    ROS_WARN("geoyolo %s: %s says the camera is uncalibrated (K = 0): the config's intrinsics (%s)", who.c_str(),
             resolved.c_str(), describe(config));
    return config;
  }
  const std::string warning = camera::adoptRecordedCamera(config, *recorded);
  if (!warning.empty()) ROS_WARN("geoyolo %s: %s", who.c_str(), warning.c_str());
  ROS_INFO("geoyolo %s: intrinsics %s (%s)", who.c_str(), describe(config),
           camera::isOpenNiDefault(*recorded) && !warning.empty() ? "the config's" : resolved.c_str());
  return config;
}

double cameraInfoWait(ros::NodeHandle& pnh) {
  double wait_s = 3.0;
  pnh.param("camera_info_wait_s", wait_s, 3.0);
  if (!(wait_s >= 0)) throw Error("~camera_info_wait_s must be 0 (the config's intrinsics) or positive");
  return wait_s;
}

}  // namespace geoyolo::ros_io
