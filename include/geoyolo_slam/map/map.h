// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <mutex>
#include <set>
#include <vector>

#include "geoyolo_slam/map/keyframe.h"
#include "geoyolo_slam/map/map_point.h"

namespace geoyolo::map {

/// The sparse map: every keyframe (culled ones too, for the trajectory) and
/// the active map points.
///
/// Threading: the map has exactly one lock, mutex(). Tracking holds it while
/// it reads the local map and while it inserts a keyframe; local mapping holds
/// it while it changes the map (new points, fusion, culling, writing back BA
/// results) but not while a bundle adjustment is being solved, so tracking
/// is never held up by an optimization.
class Map {
 public:
  std::mutex& mutex() { return mutex_; }

  uint64_t newKeyFrameId() { return next_kf_id_++; }
  uint64_t newMapPointId() { return next_mp_id_++; }

  void addKeyFrame(const KeyFramePtr& kf);
  void addMapPoint(const MapPointPtr& mp) { points_.insert(mp); }
  void eraseMapPoint(const MapPointPtr& mp) { points_.erase(mp); }

  /// Active (not culled) keyframes in creation order.
  std::vector<KeyFramePtr> keyframes() const;
  /// Every keyframe ever created, culled ones included.
  const std::vector<KeyFramePtr>& allKeyFrames() const { return all_keyframes_; }
  const std::set<MapPointPtr>& mapPoints() const { return points_; }
  size_t numActiveKeyFrames() const;
  KeyFramePtr keyframeById(uint64_t id) const;

 private:
  mutable std::mutex mutex_;
  uint64_t next_kf_id_ = 1, next_mp_id_ = 1;
  std::vector<KeyFramePtr> all_keyframes_;
  std::set<MapPointPtr> points_;
};

}  // namespace geoyolo::map
