// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/mapping/local_mapper.h"
#include "geoyolo_slam/mapping/loop_correction.h"
#include "geoyolo_slam/mapping/loop_detector.h"
#include "geoyolo_slam/mapping/map_sync.h"
#include "geoyolo_slam/system/slam_config.h"
#include "geoyolo_slam/tracking/tracker.h"

namespace geoyolo::system {

/// How tracking and local mapping share time.
enum class MappingMode {
  kLockstep,  ///< local mapping runs inline after each keyframe: deterministic (tests, ATE)
  kThreaded,  ///< local mapping in its own thread; tracking never waits (live camera)
  kRemote     ///< local mapping elsewhere (the local_mapping node) on a map replica: keyframes leave
              ///< as packets through setRemoteMapping(), updates come back through applyMapUpdate()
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
                            std::vector<map::TrackedObject>* objects = nullptr);
  /// Lets local mapping finish its queue (threaded mode) before results are read.
  void finish();

  /// kRemote: where keyframe packets go (called from processFrame(), outside
  /// the map lock). `lockstep`: local mapping is answered before the next
  /// frame (the in-process replica, the lockstep ROS graph), and counts as
  /// busy for tracking.lockstep_mapping_busy_frames after each keyframe, as
  /// in kLockstep; otherwise it is idle when every keyframe sent is answered.
  using RemoteSink = std::function<void(const mapping::KeyFramePacket&)>;
  void setRemoteMapping(RemoteSink sink, bool lockstep);
  /// kRemote: local mapping's answer, applied to the replica (any thread).
  /// Returns the number of keyframes whose associations it replaced.
  size_t applyMapUpdate(const mapping::MapUpdatePacket& update);
  /// kRemote: the newest keyframe sent, and the newest one answered.
  uint64_t lastKeyFrameSent() const { return last_sent_.load(); }
  uint64_t lastKeyFrameAnswered() const { return last_answered_.load(); }

  /// kRemote: local mapping that answers nothing for `seconds` (0: never)
  /// while keyframes wait counts as lost: tracking stops waiting for it
  /// (keyframes are made as if it were idle, and still sent) until it
  /// answers again or a restarted one loads mapSnapshot().
  void setRemoteMappingTimeout(double seconds);
  double remoteMappingTimeout() {
    std::lock_guard<std::mutex> lock(health_mutex_);
    return remote_timeout_s_;
  }
  struct RemoteMappingHealth {
    bool lost = false;
    size_t losses = 0, resyncs = 0;
    double lost_s = 0;           ///< seconds lost, the current loss included
    uint64_t waiting_since = 0;  ///< the oldest keyframe unanswered when it was lost
  };
  /// kRemote: checks the timeout now (processFrame does too) and reports.
  RemoteMappingHealth remoteMappingHealth();
  /// kRemote: tracking's whole replica, for a local mapping node that starts
  /// over (mapping::MappingServer::load); every keyframe in it counts as
  /// answered. Call between frames (the tracking node's callback thread).
  mapping::MapSnapshot mapSnapshot();

  io::Trajectory frameTrajectory();
  io::Trajectory keyframeTrajectory();
  /// Current camera-to-map pose of every keyframe ever made, culled ones
  /// included (through the spanning tree), by keyframe id.
  std::map<uint64_t, Eigen::Isometry3d> keyframePoses();
  /// The sparse map as a binary PLY (x, y, z, moving_probability,
  /// observations per point; excluded points included), written atomically.
  /// Returns the number of points.
  size_t writeMapPoints(const std::string& path);

  /// Saved maps (mapping/map_file.h). saveMap: the whole map, written
  /// atomically; call after finish() (threaded mode) or between frames.
  /// Returns the file's size in bytes.
  size_t saveMap(const std::string& path);
  struct LoadedMap {
    size_t keyframes = 0, points = 0, bytes = 0;
    std::string note;  ///< e.g. saved with another vocabulary ("" none)
  };
  /// Before the first frame: loads a saved map into this system's empty map.
  /// kRemote: into tracking's replica; local mapping then loads
  /// mapSnapshot() (MappingServer::load), as a restarted one does.
  /// Tracking starts lost and relocalizes in it (Tracker::adoptLoadedMap);
  /// `localization_only`: no keyframe is added to it. Throws geoyolo::Error
  /// naming the file on a bad file or one saved with another camera or ORB
  /// pyramid.
  LoadedMap loadMap(const std::string& path, bool localization_only);

  TimingLog& timing() { return timing_; }
  const tracking::Tracker& tracker() const { return *tracker_; }
  /// Loops detected so far (lockstep and threaded local mapping, with a
  /// vocabulary and loop.enabled). Under the map lock, or after finish().
  const std::vector<mapping::LoopEvent>& loops() const { return loops_; }
  const mapping::LoopDetector* loopDetector() const { return loop_detector_.get(); }
  const std::vector<mapping::LoopCorrectionStats>& loopCorrections() const { return corrections_; }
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
  std::unique_ptr<mapping::LoopDetector> loop_detector_;
  std::vector<mapping::LoopEvent> loops_;  ///< map lock
  std::vector<mapping::LoopCorrectionStats> corrections_;  ///< map lock, one per loop when loop.correct
  std::vector<std::pair<uint64_t, uint64_t>> loop_edges_;
  /// The global BA after a loop, threaded mapping (loop.global_ba_thread).
  std::unique_ptr<mapping::GlobalBaThread> global_ba_;
  uint64_t vocabulary_checksum_ = 0;  ///< of the vocabulary in use, 0 none
  size_t frames_ = 0, last_keyframe_frame_ = 0;
  // kRemote
  void sendKeyFrame(const map::KeyFramePtr& kf);
  RemoteSink remote_sink_;
  bool remote_lockstep_ = true;
  uint64_t last_packet_frame_ = 0;
  std::vector<uint64_t> late_masks_;  ///< keyframes that got masks since the last packet (map lock)
  std::atomic<uint64_t> last_sent_{0}, last_answered_{0};
  bool remoteMappingWaited();  ///< a keyframe is unanswered and local mapping is not lost
  void noteAnswer(uint64_t answered);
  std::mutex health_mutex_;  ///< the fields below (answers come from any thread)
  double remote_timeout_s_ = 0;
  std::chrono::steady_clock::time_point waiting_since_, lost_at_;
  bool waiting_ = false;
  RemoteMappingHealth health_;
};

}  // namespace geoyolo::system
