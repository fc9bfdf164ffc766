// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <thread>
#include <utility>
#include <vector>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/mapping/loop_detector.h"
#include "geoyolo_slam/mapping/replica_protocol.h"
#include "geoyolo_slam/optimization/local_bundle_adjustment.h"

namespace geoyolo::mapping {

struct LoopCorrectionStats {
  bool applied = false;
  size_t group_keyframes = 0;   ///< the loop keyframe and its covisible ones, moved with it
  size_t fused_points = 0;      ///< duplicates of the candidate's side's points merged
  size_t loop_connections = 0;  ///< covisibility edges the fusion made across the loop
  size_t graph_keyframes = 0, graph_edges = 0;
  int iterations = 0;
  double max_keyframe_move_m = 0;  ///< largest change of a keyframe's camera centre
  size_t points_moved = 0;
  /// The global BA after it (LoopParams::global_ba): iterations, -1 none.
  int global_ba_iterations = -1;
};

/// ORB-SLAM's CorrectLoop for RGB-D (SE(3), no scale), under the map lock:
///  1. the loop keyframe and its covisible keyframes take the pose the loop
///     gives (each keeps its pose relative to the loop keyframe), and their
///     points move with them;
///  2. the duplicated points are fused: the verified matches, then the
///     points of the candidate and its covisible keyframes projected into
///     each keyframe of that group; the new covisibility edges are the loop
///     connections;
///  3. the essential graph (spanning tree, covisibility edges with at least
///     `strong_covisibility` shared points, the loop connections and the
///     edges of earlier loops) is optimized (optimizePoseGraph) with the
///     candidate fixed;
///  4. every map point moves with its reference keyframe.
/// `loop_edges` holds the keyframe pairs of earlier loops; this loop's pair
/// is added. `erased_log`: the points the fusion erased, with their
/// survivors, for a map update to another replica.
LoopCorrectionStats correctLoop(const LoopEvent& loop, map::Map& map, const camera::PinholeCamera& cam,
                                const features::ScaleInfo& scales,
                                std::vector<std::pair<uint64_t, uint64_t>>& loop_edges, TimingLog* timing = nullptr,
                                std::vector<ErasedPoint>* erased_log = nullptr, int strong_covisibility = 100);

/// The global BA after a corrected loop (LoopParams::global_ba), timed as
/// `loop.global_ba`; takes the map's lock itself, not while it solves.
/// Skipped (returns -1) on a map with more than `max_keyframes` active
/// keyframes (0: no bound). Returns its iterations (0 when it had nothing
/// to solve or diverged and was dropped). `with_factors` false leaves out
/// the back-end factors `params` turns on for local BA
/// (LoopParams::global_ba_factors).
/// `abort` as optimization::globalBundleAdjustment's (then it returns 0).
int globalBundleAdjustmentAfterLoop(map::Map& map, const camera::PinholeCamera& cam,
                                    const features::ScaleInfo& scales, const optimization::LocalBaParams& params,
                                    int max_keyframes, bool with_factors, TimingLog* timing = nullptr,
                                    const std::atomic<bool>* abort = nullptr);

/// The global BA after a loop in a thread of its own (ORB-SLAM3's), so that
/// local mapping goes on meanwhile: keyframes and points made while it
/// solves follow its correction when it writes back. A loop corrected while
/// one runs aborts it (its result, from before that correction, is
/// dropped) and starts another. `done` is called in the BA's thread after
/// the write-back, with its iterations (0: nothing solved, dropped or
/// aborted; -1: skipped, the map too large).
class GlobalBaThread {
 public:
  using Done = std::function<void(int iterations)>;
  GlobalBaThread(map::Map& map, const camera::PinholeCamera& cam, const features::ScaleInfo& scales,
                 TimingLog* timing = nullptr);
  ~GlobalBaThread();
  GlobalBaThread(const GlobalBaThread&) = delete;
  GlobalBaThread& operator=(const GlobalBaThread&) = delete;

  void start(const optimization::LocalBaParams& params, int max_keyframes, bool with_factors, Done done);
  /// Aborts a running one and waits for its thread.
  void stop();
  /// Aborts a running one without waiting: call it under the map's lock
  /// before correcting the map, so that its older result is not written
  /// over the correction (it checks under that lock before writing).
  void requestAbort() { abort_ = true; }
  /// Waits until the running one is done (a run's end: its result kept).
  void wait();

 private:
  map::Map& map_;
  const camera::PinholeCamera& cam_;
  const features::ScaleInfo& scales_;
  TimingLog* timing_;
  std::thread thread_;
  std::atomic<bool> abort_{false};
};

}  // namespace geoyolo::mapping
