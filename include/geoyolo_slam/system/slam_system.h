// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <map>
#include <memory>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/mapping/local_mapper.h"
#include "geoyolo_slam/system/slam_config.h"
#include "geoyolo_slam/tracking/tracker.h"

namespace geoyolo::system {

/// How tracking and local mapping share time.
enum class MappingMode {
  kLockstep,  ///< local mapping runs inline after each keyframe: deterministic (tests, ATE)
  kThreaded   ///< local mapping in its own thread; tracking never waits (live camera)
};

/// The ROS-free SLAM core as one object: tracker + local mapper over one map.
/// The single-process runner, the benchmarks and the tests drive it; the ROS
/// nodes wrap its parts.
class SlamSystem {
 public:
  SlamSystem(const SlamConfig& config, MappingMode mode);
  ~SlamSystem();

  tracking::TrackingResult processFrame(const cv::Mat& bgr, const cv::Mat& depth_m, double stamp,
                                        const detection::Segmentation* masks = nullptr);
  /// Real-time mode: masks of an earlier keyframe, by its stamp (see
  /// Tracker::applyKeyFrameMasks); returns the keyframe id or 0.
  uint64_t addKeyFrameMasks(double stamp, const detection::Segmentation& masks,
                            std::vector<map::TrackedObject>* objects = nullptr) {
    return tracker_->applyKeyFrameMasks(stamp, masks, objects);
  }
  /// Lets local mapping finish its queue (threaded mode) before results are read.
  void finish();

  io::Trajectory frameTrajectory();
  io::Trajectory keyframeTrajectory();
  /// Current camera-to-map pose of every keyframe ever made, culled ones
  /// included (through the spanning tree), by keyframe id.
  std::map<uint64_t, Eigen::Isometry3d> keyframePoses();
  /// The sparse map as a binary PLY (x, y, z, moving_probability,
  /// observations per point; excluded points included), written atomically.
  /// Returns the number of points.
  size_t writeMapPoints(const std::string& path);

  TimingLog& timing() { return timing_; }
  const tracking::Tracker& tracker() const { return *tracker_; }
  void setMotionCheckObserver(tracking::Tracker::MotionCheckObserver o) { tracker_->setMotionCheckObserver(std::move(o)); }
  map::Map& map() { return map_; }
  const camera::PinholeCamera& camera() const { return camera_; }

 private:
  SlamConfig config_;
  MappingMode mode_;
  TimingLog timing_;
  camera::PinholeCamera camera_;
  map::Map map_;
  std::unique_ptr<tracking::Tracker> tracker_;
  std::unique_ptr<mapping::LocalMapper> mapper_;
  size_t frames_ = 0, last_keyframe_frame_ = 0;
};

}  // namespace geoyolo::system
