// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <functional>
#include <list>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/mapping/replica_protocol.h"
#include "geoyolo_slam/optimization/local_bundle_adjustment.h"

namespace geoyolo::mapping {

struct LocalMappingParams {
  int triangulation_neighbours = 10;
  float fusion_radius_px = 3.0f;
  double close_depth_m = 3.0;        ///< keyframe culling considers only closer points
  double redundancy_ratio = 0.9;     ///< keyframe culled when this share of its points is seen elsewhere
  bool bundle_adjustment = true;
  optimization::LocalBaParams ba;
};

/// Recent-point culling rule (ORB-SLAM): a point created `age` keyframes ago
/// goes when it was matched in under a quarter of the frames that should have
/// seen it, or when two keyframes later no second keyframe observes it.
bool shouldCullRecentPoint(const map::MapPoint& point, uint64_t current_keyframe_id);

/// Local mapping (ORB-SLAM's LocalMapping): inserts a keyframe into the
/// covisibility graph, culls recent map points, creates points by
/// triangulation with neighbour keyframes, fuses duplicates, runs local
/// bundle adjustment and culls redundant keyframes.
///
/// Two ways to drive it: processKeyFrame() inline (deterministic, lockstep)
/// or start() a worker thread that takes keyframes from enqueue(). The worker
/// thread is the only thread boundary of the class; the queue has its own
/// small lock, the map is changed under Map::mutex().
class LocalMapper {
 public:
  LocalMapper(map::Map& map, const camera::PinholeCamera& cam, const features::ScaleInfo& scales,
              const LocalMappingParams& params, TimingLog* timing = nullptr);
  ~LocalMapper();

  void processKeyFrame(const map::KeyFramePtr& kf);

  void start();
  void stop();  ///< finishes the queued keyframes, joins the thread
  void enqueue(const map::KeyFramePtr& kf);
  bool idle() const { return idle_.load(); }
  size_t queued() const;
  /// Where erased points are recorded, for a map replica elsewhere; null:
  /// not recorded.
  void setErasedLog(std::vector<ErasedPoint>* log) { erased_log_ = log; }
  /// Sums over the local BA solves (the back-end line at the end); read
  /// when the mapper is idle or stopped.
  struct BackendTotals {
    uint64_t solves = 0, rigid = 0, rigid_outliers = 0, epipolar = 0, epipolar_outliers = 0;
  };
  const BackendTotals& backendTotals() const { return backend_totals_; }
  /// Called at the end of processKeyFrame (in its thread), without the map
  /// lock: the next stage (loop detection) sees each keyframe once local
  /// mapping is done with it.
  using KeyFrameDone = std::function<void(const map::KeyFramePtr&)>;
  void setKeyFrameDone(KeyFrameDone done) { done_ = std::move(done); }

 private:
  void run();
  void insertKeyFrame(const map::KeyFramePtr& kf);
  void cullRecentPoints(const map::KeyFramePtr& kf);
  void createNewMapPoints(const map::KeyFramePtr& kf);
  void fuseWithNeighbours(const map::KeyFramePtr& kf);
  void cullKeyFrames(const map::KeyFramePtr& kf);
  void eraseBadPoints();

  map::Map& map_;
  const camera::PinholeCamera& cam_;
  const features::ScaleInfo& scales_;
  LocalMappingParams params_;
  TimingLog* timing_;
  std::list<map::MapPointPtr> recent_points_;
  size_t rejected_ba_ = 0;  ///< local BA solves that diverged and were dropped
  BackendTotals backend_totals_;
  std::vector<ErasedPoint>* erased_log_ = nullptr;
  KeyFrameDone done_;

  mutable std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::deque<map::KeyFramePtr> queue_;
  std::thread worker_;
  bool stopping_ = false;
  std::atomic<bool> idle_{true};
};

}  // namespace geoyolo::mapping
