// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "geoyolo_slam/camera/camera_config.h"

namespace geoyolo::camera {

/// Pinhole projection u = fx X/Z + cx, v = fy Y/Z + cy on undistorted
/// coordinates; keypoints are undistorted once (Brown-Conrady model) so the
/// rest of the system never sees distortion.
class PinholeCamera {
 public:
  explicit PinholeCamera(const camera::CameraConfig& config);

  Eigen::Vector2d project(const Eigen::Vector3d& p_c) const {
    return {fx_ * p_c.x() / p_c.z() + cx_, fy_ * p_c.y() / p_c.z() + cy_};
  }
  Eigen::Vector3d backProject(double u, double v, double z) const {
    return {(u - cx_) * z / fx_, (v - cy_) * z / fy_, z};
  }
  /// Undistorts raw pixel positions (identity when there is no distortion).
  void undistort(const std::vector<cv::KeyPoint>& raw, std::vector<cv::Point2f>& out) const;
  /// The raw pixel (distorted, where images and masks live) of an
  /// undistorted position: the Brown-Conrady model applied forward.
  Eigen::Vector2d distort(const Eigen::Vector2d& uv) const;

  bool inImage(double u, double v) const {
    return u >= min_x_ && u < max_x_ && v >= min_y_ && v < max_y_;
  }

  double fx() const { return fx_; }
  double fy() const { return fy_; }
  double cx() const { return cx_; }
  double cy() const { return cy_; }
  /// Virtual stereo baseline times fx (ORB-SLAM's RGB-D "bf"): the depth
  /// becomes a right-image coordinate u_r = u - bf / z with pixel-like noise.
  double bf() const { return bf_; }
  int width() const { return width_; }
  int height() const { return height_; }
  double minX() const { return min_x_; }
  double maxX() const { return max_x_; }
  double minY() const { return min_y_; }
  double maxY() const { return max_y_; }

 private:
  double fx_, fy_, cx_, cy_, bf_;
  int width_, height_;
  cv::Mat K_, dist_;
  double k1_, k2_, p1_, p2_, k3_;
  bool distorted_;
  double min_x_, max_x_, min_y_, max_y_;  // undistorted image bounds
};

}  // namespace geoyolo::camera
