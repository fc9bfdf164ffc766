// SPDX-License-Identifier: GPL-3.0-or-later
// SlamNodelet, LocalMappingNodelet, DenseNodelet, DetectionNodelet: the nodes in a nodelet
// manager (zero-copy images from a driver or the player in the same process).
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>

#include "geoyolo_slam/ros/dense_ros.h"
#include "geoyolo_slam/ros/detection_ros.h"
#include "geoyolo_slam/ros/mapping_ros.h"
#include "geoyolo_slam/ros/slam_ros.h"

namespace geoyolo::ros_io {

/// A ROS wrapper (SlamRos, DenseRos, DetectionRos) hosted by a nodelet:
/// built in onInit, destroyed (outputs written) when the nodelet unloads.
template <typename Wrapper>
class HostNodelet : public nodelet::Nodelet {
 public:
  explicit HostNodelet(const char* what) : what_(what) {}

 private:
  void onInit() override {
    try {
      wrapper_ = std::make_unique<Wrapper>(getNodeHandle(), getPrivateNodeHandle());
    } catch (const std::exception& e) {
      NODELET_FATAL("geoyolo %s: %s", what_, e.what());
      throw;
    }
  }
  const char* what_;
  std::unique_ptr<Wrapper> wrapper_;
};

class SlamNodelet : public HostNodelet<SlamRos> {
 public:
  SlamNodelet() : HostNodelet("slam") {}
};
class DenseNodelet : public HostNodelet<DenseRos> {
 public:
  DenseNodelet() : HostNodelet("dense") {}
};
class DetectionNodelet : public HostNodelet<DetectionRos> {
 public:
  DetectionNodelet() : HostNodelet("detection") {}
};
class LocalMappingNodelet : public HostNodelet<MappingRos> {
 public:
  LocalMappingNodelet() : HostNodelet("local mapping") {}
};

}  // namespace geoyolo::ros_io

PLUGINLIB_EXPORT_CLASS(geoyolo::ros_io::SlamNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(geoyolo::ros_io::DenseNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(geoyolo::ros_io::DetectionNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(geoyolo::ros_io::LocalMappingNodelet, nodelet::Nodelet)
