// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <atomic>
#include <functional>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/map/map.h"

namespace geoyolo::optimization {

struct LocalBaParams {
  int first_iterations = 5;   ///< with Huber kernels, before outlier removal
  int second_iterations = 10; ///< after outlier removal
  /// Each round stops early once an iteration lowers the cost by less than
  /// this fraction (Ceres' function_tolerance; its own default is 1e-6).
  double function_tolerance = 1e-6;
  int threads = 2;
  /// The window: kf and its best covisible keyframes, at most this many
  /// (0: every covisible one, as ORB-SLAM). Bounds the cost where a crowd
  /// makes many keyframes that all see one another.
  int max_local_keyframes = 20;
  /// Keyframes outside the window that see its points enter as fixed
  /// poses, at most this many (those with the most such observations first).
  int max_fixed_keyframes = 20;
  /// Rigid-segment factors e_s (ba_terms.h) between points of objects judged
  /// static, consecutive window keyframes that both see the object.
  bool rigid_segments = false;
  /// People and animals (the prior-dynamic class group) are no rigid bodies
  /// even standing still: off, only other objects give segments.
  bool rigid_prior_dynamic = false;
  int rigid_pairs_per_object = 6;     ///< pairs per object and keyframe pair
  double rigid_min_separation_m = 0.1;  ///< shorter segments say little about rotation
  int max_rigid_factors = 300;
  /// Epipolar factors e_d on KeyFrame::epipolar_links between window keyframes.
  bool epipolar = false;
  int max_epipolar_factors = 300;
  /// Benchmark only (`backend.time_reprojection_only`): with a factor on,
  /// also solve the same window with reprojection alone, from the same
  /// start and without writing it back, so the factors' cost is measured
  /// on identical problems (LocalBaStats::*_ms) rather than across runs
  /// whose keyframes differ.
  bool time_reprojection_only = false;
};

/// TrackedObject::group of detection::ClassGroup::kPriorDynamic (a layer
/// above; system/slam_config.cpp checks that they agree).
constexpr uint8_t kPriorDynamicGroup = 2;

struct LocalBaStats {
  int keyframes = 0, fixed_keyframes = 0, points = 0, observations = 0, outliers_removed = 0;
  int rigid_factors = 0, epipolar_factors = 0;  ///< in the problem
  int rigid_outliers = 0, epipolar_outliers = 0;  ///< dropped after the first pass
  double initial_cost = 0, final_cost = 0;
  int iterations = 0;  ///< Levenberg-Marquardt iterations of both rounds
  bool rejected = false;  ///< the solve diverged (non-finite): nothing was written back
  bool aborted = false;   ///< stopped on request (globalBundleAdjustment's `abort`): nothing was written back
  /// Global BA: keyframes and points made while it solved, moved with
  /// their spanning-tree parent's / reference keyframe's correction.
  int keyframes_followed = 0, points_followed = 0;
  /// With LocalBaParams::time_reprojection_only and a factor on: the
  /// gathering and solve of this window with the factors, and of the same
  /// window with reprojection only (ms); otherwise negative.
  double with_factors_ms = -1, reprojection_only_ms = -1;
};

/// Local bundle adjustment around `kf` (ORB-SLAM's LocalBundleAdjustment):
/// optimizes the poses of kf and its covisible keyframes (the best
/// max_local_keyframes) and every map point they see; keyframes that see
/// those points but are not in the window enter as fixed poses (at most
/// max_fixed_keyframes); the first keyframe is always fixed (gauge). Ceres:
/// Levenberg-Marquardt with the points eliminated by Schur complement (a
/// dense reduced camera system up to 60 free poses, SuiteSparse above),
/// analytic Jacobians for a left perturbation of each pose (the pose
/// optimizer's), Huber kernels, information from the pyramid level;
/// observations whose chi-square exceeds 7.815 / 5.991 after the first pass
/// are dropped from the map. With params.rigid_segments / params.epipolar,
/// the rigid-segment and epipolar factors of DESIGN.md 7 join the problem
/// (ba_terms.h); theirs above 12.59 / 3.841 leave the second pass.
///
/// Locking: the problem is gathered and the result written back under
/// map.mutex(); the solve itself runs without the lock, so tracking goes on.
LocalBaStats localBundleAdjustment(const map::KeyFramePtr& kf, map::Map& map, const camera::PinholeCamera& cam,
                                   const features::ScaleInfo& scales, const LocalBaParams& params = {});

/// Global bundle adjustment (ORB-SLAM's after a loop correction): every
/// active keyframe and every static point they see, with the first keyframe
/// of the map (and of each new map after a loss) fixed. The same residuals,
/// rounds, outlier rule and locking as local BA, and the back-end factors
/// `params` turns on, over every keyframe of the map (their caps scaled by
/// the map's keyframes over max_local_keyframes); the window bounds of
/// `params` are not used.
///
/// It may run beside local mapping (mapping::GlobalBaThread): keyframes made
/// while it solved then take their spanning-tree parent's correction, and
/// points made meanwhile their reference keyframe's (ORB-SLAM's merge after
/// a global BA); a keyframe local BA moved meanwhile takes the global
/// result. `abort`, when set during the solve, stops it and nothing is
/// written back. `after_gathering` runs once the problem is gathered,
/// before the solve, without the map's lock (tests: local mapping's work
/// meanwhile).
LocalBaStats globalBundleAdjustment(map::Map& map, const camera::PinholeCamera& cam,
                                    const features::ScaleInfo& scales, const LocalBaParams& params = {},
                                    const std::atomic<bool>* abort = nullptr,
                                    const std::function<void()>& after_gathering = {});

}  // namespace geoyolo::optimization
