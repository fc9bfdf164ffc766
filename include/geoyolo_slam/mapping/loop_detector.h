// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <optional>
#include <set>
#include <unordered_map>
#include <vector>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/map/frame.h"
#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/place/keyframe_database.h"
#include "geoyolo_slam/place/vocabulary.h"

namespace geoyolo::mapping {

struct LoopParams {
  bool enabled = true;
  bool correct = true;       ///< correct the map (loop_correction.h), else only report the loops
  /// After a correction, a global bundle adjustment of the whole map
  /// (optimization::globalBundleAdjustment), in local mapping's thread.
  bool global_ba = false;
  /// Not on a map with more active keyframes than this (its cost grows
  /// with the map; 0: no bound).
  int global_ba_max_keyframes = 150;
  /// The global BA with the back-end factors local BA uses (backend.*).
  bool global_ba_factors = true;
  /// In a thread of its own (GlobalBaThread) where local mapping runs beside
  /// tracking (threaded mapping, the local mapping node); lockstep runs it
  /// in local mapping's thread: the same result in every run.
  bool global_ba_thread = false;
  /// Consecutive keyframes whose candidate groups (a candidate and its
  /// covisible keyframes) must share a keyframe before one is verified.
  int consistency = 3;
  /// Keyframes since the last loop (or the map's start) before another is looked for.
  int min_keyframes_between = 10;
  int min_matches = 20;      ///< descriptor matches with a candidate's points before RANSAC
  int min_inliers = 20;      ///< SE(3) RANSAC inliers
  int min_projected = 200;   ///< inliers after the guided search by projection and refinement
  int ransac_iterations = 200;
  /// Covisible keyframes of the loop keyframe that must find the loop's
  /// place where it puts them (within agreement_m, agreement_deg) after
  /// their own guided search.
  int covisible_checks = 2;
  double agreement_m = 0.03;
  double agreement_deg = 1.0;
  uint32_t seed = 1;         ///< RANSAC sampling: deterministic in lockstep
};

/// A verified loop: keyframe `keyframe_id` sees the place of `candidate_id`.
struct LoopEvent {
  uint64_t keyframe_id = 0, candidate_id = 0;
  double keyframe_stamp = 0, candidate_stamp = 0;
  double score = 0;        ///< BoW score of the two keyframes
  int matches = 0;         ///< descriptor matches tried by RANSAC
  int ransac_inliers = 0;
  int inliers = 0;         ///< after the guided search and refinement
  int covisible_agreeing = 0;  ///< covisible keyframes that found the place where the loop puts them
  /// The keyframe's pose (world -> camera) as the candidate's side of the
  /// map places it, and as it was: the loop's correction is the difference.
  Eigen::Isometry3d T_cw_loop = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_cw_before = Eigen::Isometry3d::Identity();
  /// Map points of the candidate's side matched to the keyframe's features
  /// (feature index -> point): the duplicates loop correction fuses.
  std::vector<std::pair<size_t, map::MapPointPtr>> matched_points;
  /// Translation of the correction (camera centre moved), metres.
  double correctionMetres() const {
    return (T_cw_loop.inverse().translation() - T_cw_before.inverse().translation()).norm();
  }
};

/// Loop detection (ORB-SLAM's DetectLoop and ComputeSim3, RGB-D: no scale):
///  1. the keyframe's static features (place::staticFeatures) become a BoW
///     vector; the database returns the keyframes scoring at least the
///     lowest score between the keyframe and its covisible ones, those
///     covisible with it left out, grouped by covisibility (a group's score
///     is the sum of its members', groups under 0.75 of the best dropped);
///  2. a candidate is kept only when its group shares a keyframe with a
///     group kept for the `consistency` keyframes before;
///  3. geometric verification: descriptor matches under the vocabulary's
///     direct index between the keyframe's features with depth and the
///     candidate's map points, SE(3) RANSAC on the 3D-3D pairs (the
///     keyframe's depths: no scale), pose refinement, then a guided search
///     by projection of the points of the candidate and its covisible
///     keyframes, and refinement again; accepted with min_projected inliers.
/// Call process() after local mapping has finished with each keyframe,
/// under the map lock.
class LoopDetector {
 public:
  LoopDetector(std::shared_ptr<const place::Vocabulary> vocabulary, const camera::PinholeCamera& cam,
               const features::ScaleInfo& scales, const LoopParams& params, TimingLog* timing = nullptr);

  /// Indexes kf without looking for a loop (a map loaded from elsewhere).
  void add(const map::KeyFrame& kf);
  /// Indexes kf and looks for a loop with an earlier keyframe.
  std::optional<LoopEvent> process(const map::KeyFramePtr& kf, const map::Map& map);

  const place::KeyFrameDatabase& database() const { return database_; }
  /// Candidates that passed the consistency test, and those verified.
  size_t consistentCandidates() const { return consistent_candidates_; }
  size_t loopsDetected() const { return loops_; }

  /// Every candidate the database gave (the best of each kept group), and
  /// how far it went: for precision / recall against the ground truth
  /// (scripts/loop_candidates.py). One record per candidate per keyframe.
  struct CandidateRecord {
    double keyframe_stamp = 0, candidate_stamp = 0;
    enum Stage : uint8_t { kDatabase = 0, kConsistent = 1, kVerified = 2 } stage = kDatabase;
  };
  const std::vector<CandidateRecord>& candidates() const { return candidates_; }

 private:
  struct Indexed {
    place::BowVector bow;
    place::FeatureVector direct;  ///< feature indices by node, for matching
  };
  const Indexed& index(const map::KeyFrame& kf);
  /// Projects `points` into f at f.T_cw, matches the unmatched features
  /// and refines the pose; returns the inliers.
  int guidedSearch(map::Frame& f, const std::vector<map::MapPointPtr>& points) const;
  /// Whether feature i (with depth) and point X agree at T_cw: reprojection
  /// within chi2 (2 dof) and depth within 4 cm + 1 % of z^2.
  bool fits(const features::FeatureSet& features, size_t i, const Eigen::Vector3d& X, const Eigen::Isometry3d& T_cw) const;
  /// f.T_cw refitted to its matches' 3D-3D pairs (3 gated rounds); marks
  /// the matches that do not fit as outliers; returns the inliers.
  int refitRigid(map::Frame& f) const;
  std::optional<LoopEvent> verify(const map::KeyFramePtr& kf, const map::KeyFramePtr& candidate);

  std::shared_ptr<const place::Vocabulary> vocabulary_;
  const camera::PinholeCamera& cam_;
  const features::ScaleInfo& scales_;
  LoopParams params_;
  TimingLog* timing_;
  place::KeyFrameDatabase database_;
  std::unordered_map<uint64_t, Indexed> indexed_;
  /// Candidate groups of the previous keyframe, each with the number of
  /// consecutive keyframes it has been consistent for.
  std::vector<std::pair<std::set<uint64_t>, int>> groups_;
  uint64_t last_loop_keyframe_ = 0;
  size_t keyframes_seen_ = 0;
  size_t consistent_candidates_ = 0, loops_ = 0;
  std::vector<CandidateRecord> candidates_;
  uint32_t rng_;
};

}  // namespace geoyolo::mapping
