// SPDX-License-Identifier: GPL-3.0-or-later
// SlamNodelet, DenseNodelet, DetectionNodelet: the nodes in a nodelet
// manager (zero-copy images from a driver or the player in the same process).
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>

#include "geoyolo_slam/ros/dense_ros.h"
#include "geoyolo_slam/ros/detection_ros.h"
#include "geoyolo_slam/ros/slam_ros.h"

namespace geoyolo::ros_io {

class SlamNodelet : public nodelet::Nodelet {
 private:
  void onInit() override {
    try {
      slam_ = std::make_unique<SlamRos>(getNodeHandle(), getPrivateNodeHandle());
    } catch (const std::exception& e) {
      NODELET_FATAL("geoyolo: %s", e.what());
      throw;
    }
  }
  std::unique_ptr<SlamRos> slam_;  // writes outputs when the nodelet is unloaded
};

class DenseNodelet : public nodelet::Nodelet {
 private:
  void onInit() override {
    try {
      dense_ = std::make_unique<DenseRos>(getNodeHandle(), getPrivateNodeHandle());
    } catch (const std::exception& e) {
      NODELET_FATAL("geoyolo dense: %s", e.what());
      throw;
    }
  }
  std::unique_ptr<DenseRos> dense_;  // saves the map when the nodelet is unloaded
};

class DetectionNodelet : public nodelet::Nodelet {
 private:
  void onInit() override {
    try {
      detection_ = std::make_unique<DetectionRos>(getNodeHandle(), getPrivateNodeHandle());
    } catch (const std::exception& e) {
      NODELET_FATAL("geoyolo detection: %s", e.what());
      throw;
    }
  }
  std::unique_ptr<DetectionRos> detection_;
};

}  // namespace geoyolo::ros_io

PLUGINLIB_EXPORT_CLASS(geoyolo::ros_io::SlamNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(geoyolo::ros_io::DenseNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(geoyolo::ros_io::DetectionNodelet, nodelet::Nodelet)
