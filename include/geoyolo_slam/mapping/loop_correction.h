// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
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
/// to solve or diverged and was dropped).
int globalBundleAdjustmentAfterLoop(map::Map& map, const camera::PinholeCamera& cam,
                                    const features::ScaleInfo& scales, const optimization::LocalBaParams& params,
                                    int max_keyframes, TimingLog* timing = nullptr);

}  // namespace geoyolo::mapping
