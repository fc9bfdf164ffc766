// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <opencv2/core.hpp>

#include "geoyolo_slam/features/feature_set.h"

namespace geoyolo::map {

class KeyFrame;

/// Orders keyframes by id, not by address, so that every pass over a
/// keyframe container runs in the same order in every run (reproducible
/// lockstep results).
struct KeyFrameIdLess {
  bool operator()(const KeyFrame* a, const KeyFrame* b) const;
};
using ObservationMap = std::map<KeyFrame*, size_t, KeyFrameIdLess>;

/// A 3-D landmark. Not internally locked: every access from tracking or
/// local mapping happens under Map::mutex() (see Map).
class MapPoint {
 public:
  MapPoint(uint64_t id, const Eigen::Vector3d& position_w, KeyFrame* reference);

  uint64_t id() const { return id_; }
  const Eigen::Vector3d& position() const { return position_; }
  void setPosition(const Eigen::Vector3d& p) { position_ = p; }

  /// Keyframe -> index of the keypoint observing this point.
  const ObservationMap& observations() const { return observations_; }
  size_t numObservations() const { return observations_.size(); }
  void addObservation(KeyFrame* kf, size_t index) { observations_[kf] = index; }
  /// Drops kf's observation; a point left with one observation or none goes
  /// bad unless cull_lonely is false (a replica rewriting associations).
  void eraseObservation(KeyFrame* kf, bool cull_lonely = true);
  bool isObservedBy(KeyFrame* kf) const { return observations_.count(kf) > 0; }

  /// The observation descriptor with the least median distance to the others
  /// (ORB-SLAM's "most distinctive" descriptor).
  void computeDistinctiveDescriptor();
  const uint8_t* descriptor() const { return descriptor_.ptr<uint8_t>(); }
  /// For temporary points (not in the map) that have no observations.
  void setDescriptor(const uint8_t* d);
  /// Distance range for a point without observations, seen at `level` from `distance`.
  void setDistanceRange(float distance, int level, const features::ScaleInfo& scales);

  /// Mean viewing direction and the distance range [min, max] within which
  /// the point is detectable at some pyramid level (scale invariance).
  void updateNormalAndDepth(const features::ScaleInfo& scales);
  const Eigen::Vector3d& normal() const { return normal_; }
  float minDistance() const { return 0.8f * min_distance_; }
  float maxDistance() const { return 1.2f * max_distance_; }
  int predictLevel(float distance, const features::ScaleInfo& scales) const;

  bool isBad() const { return bad_; }
  /// Removes the point's observations from their keyframes and flags it bad.
  void setBad();
  /// Moves this point's observations to `other` (duplicate fusion) and flags it bad.
  void replaceWith(const std::shared_ptr<MapPoint>& other, const std::shared_ptr<MapPoint>& self);
  std::shared_ptr<MapPoint> replacement() const { return replaced_by_; }

  // Tracking statistics: in how many frames it was predicted visible / matched.
  void increaseVisible(int n = 1) { visible_ += n; }
  void increaseFound(int n = 1) { found_ += n; }
  float foundRatio() const { return static_cast<float>(found_) / static_cast<float>(visible_); }

  /// Belief that the point is on a moving object (docs/architecture.md 6), 0.5 at birth.
  double movingProbability() const { return moving_probability_; }
  // The belief is updated by dynamics::observeMotion (the rule lives with
  // the motion check, not in the map); while it exceeds the threshold the
  // point is excluded from tracking, BA and the dense map.
  bool isExcluded() const { return excluded_ || provisional_; }
  /// Real-time mode: a point made by a keyframe whose masks have not come
  /// yet is kept out of tracking and BA until they do (or time runs out).
  void setProvisional(bool p) { provisional_ = p; }
  bool isProvisional() const { return provisional_; }

  KeyFrame* referenceKeyFrame() const { return reference_; }
  void setReferenceKeyFrame(KeyFrame* kf) { reference_ = kf; }

  // State that travels between a tracking replica and local mapping
  // (map/map_sync.h): the raw distance range, tracking counters, belief.
  float rawMinDistance() const { return min_distance_; }
  float rawMaxDistance() const { return max_distance_; }
  void setNormalAndRange(const Eigen::Vector3d& normal, float min_distance, float max_distance) {
    normal_ = normal, min_distance_ = min_distance, max_distance_ = max_distance;
  }
  int visibleCount() const { return visible_; }
  int foundCount() const { return found_; }
  void setTrackingCounts(int visible, int found) { visible_ = visible, found_ = found; }
  bool isExcludedByBelief() const { return excluded_; }
  void setMovingBelief(double probability, bool excluded) { moving_probability_ = probability, excluded_ = excluded; }
  uint64_t firstKeyFrameId() const { return first_kf_id_; }

  // Per-pass markers that avoid repeated work without extra containers.
  uint64_t last_frame_seen = 0;       ///< frame id in which the point was last matched
  uint64_t track_reference_frame = 0; ///< frame id for which it is in the local map
  uint64_t fuse_candidate_kf = 0;     ///< keyframe id of the last fusion pass
  uint64_t ba_local_kf = 0;           ///< keyframe id of the last local BA that included it
  uint64_t masks_observed_kf = 0;     ///< keyframe id whose masks observed it (tracking)

 private:
  uint64_t id_;
  Eigen::Vector3d position_;
  Eigen::Vector3d normal_ = Eigen::Vector3d::Zero();
  cv::Mat descriptor_;
  ObservationMap observations_;
  float min_distance_ = 0, max_distance_ = 0;
  int visible_ = 1, found_ = 1;
  uint64_t first_kf_id_;
  KeyFrame* reference_;
  bool bad_ = false;
  double moving_probability_ = 0.5;
  bool excluded_ = false;
  bool provisional_ = false;
  std::shared_ptr<MapPoint> replaced_by_;
};

using MapPointPtr = std::shared_ptr<MapPoint>;

}  // namespace geoyolo::map
