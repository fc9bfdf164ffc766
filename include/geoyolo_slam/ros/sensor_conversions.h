// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ros/time.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>

#include "geoyolo_slam/camera/camera_config.h"

/// sensor_msgs <-> OpenCV and camera types: images and camera_info. No
/// roscpp (the runner reads bags with these and links no ROS node library).
namespace geoyolo::ros_io {

/// Throws naming `what` unless width x height pixels of bytes_per_pixel fit
/// rows of `step` bytes within data_size (a truncated or inconsistent image).
void checkImageSize(int width, int height, size_t step, size_t bytes_per_pixel, size_t data_size,
                    const std::string& what);

/// Converts sensor_msgs image bytes to OpenCV: colour to BGR8, depth to
/// CV_32F metres (16UC1 read as millimetres). Throws naming `what` for an
/// unsupported encoding or inconsistent size.
cv::Mat colourToBgr(const std::string& encoding, int width, int height, size_t step, const uint8_t* data,
                    const std::string& what);

/// camera_info of a config (plumb_bob, K, R = I, P).
sensor_msgs::CameraInfo cameraInfoMsg(const camera::CameraConfig& camera, const ros::Time& stamp,
                                      const std::string& frame_id);

/// An OpenCV image as a sensor_msgs/Image (rows copied, no padding).
sensor_msgs::Image toImageMsg(const cv::Mat& image, const std::string& encoding, const ros::Time& stamp,
                              const std::string& frame_id);

cv::Mat depthToMetres(const std::string& encoding, int width, int height, size_t step, const uint8_t* data,
                      const std::string& what);

/// The intrinsics of a camera_info message (K, image size, plumb_bob D);
/// none for an all-zero K ("uncalibrated", sensor_msgs/CameraInfo).
std::optional<camera::RecordedCamera> recordedCameraOf(const sensor_msgs::CameraInfo& info, const std::string& source);

}  // namespace geoyolo::ros_io
