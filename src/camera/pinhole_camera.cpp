// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/camera/pinhole_camera.h"

#include <opencv2/calib3d.hpp>

namespace geoyolo::camera {

PinholeCamera::PinholeCamera(const camera::CameraConfig& c)
    : fx_(c.fx), fy_(c.fy), cx_(c.cx), cy_(c.cy), bf_(0.0), width_(c.width), height_(c.height) {
  // 4 cm virtual baseline, close to the Kinect's projector-camera baseline.
  bf_ = 0.04 * c.fx;
  K_ = (cv::Mat_<double>(3, 3) << fx_, 0, cx_, 0, fy_, cy_, 0, 0, 1);
  dist_ = cv::Mat(1, 5, CV_64F);
  for (int i = 0; i < 5; ++i) dist_.at<double>(i) = c.distortion[static_cast<size_t>(i)];
  distorted_ = c.hasDistortion();
  k1_ = c.distortion[0], k2_ = c.distortion[1], p1_ = c.distortion[2], p2_ = c.distortion[3], k3_ = c.distortion[4];
  min_x_ = 0, max_x_ = width_, min_y_ = 0, max_y_ = height_;
  if (distorted_) {
    std::vector<cv::Point2f> corners = {{0, 0}, {float(width_), 0}, {0, float(height_)}, {float(width_), float(height_)}};
    cv::undistortPoints(corners, corners, K_, dist_, cv::noArray(), K_);
    min_x_ = std::min(corners[0].x, corners[2].x);
    max_x_ = std::max(corners[1].x, corners[3].x);
    min_y_ = std::min(corners[0].y, corners[1].y);
    max_y_ = std::max(corners[2].y, corners[3].y);
  }
}

void PinholeCamera::undistort(const std::vector<cv::KeyPoint>& raw, std::vector<cv::Point2f>& out) const {
  out.resize(raw.size());
  for (size_t i = 0; i < raw.size(); ++i) out[i] = raw[i].pt;
  if (!distorted_ || raw.empty()) return;
  cv::undistortPoints(out, out, K_, dist_, cv::noArray(), K_);
}

Eigen::Vector2d PinholeCamera::distort(const Eigen::Vector2d& uv) const {
  if (!distorted_) return uv;
  const double x = (uv.x() - cx_) / fx_, y = (uv.y() - cy_) / fy_;
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (k1_ + r2 * (k2_ + r2 * k3_));
  const double xd = x * radial + 2 * p1_ * x * y + p2_ * (r2 + 2 * x * x);
  const double yd = y * radial + p1_ * (r2 + 2 * y * y) + 2 * p2_ * x * y;
  return {fx_ * xd + cx_, fy_ * yd + cy_};
}

}  // namespace geoyolo::camera
