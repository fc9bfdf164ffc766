// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <algorithm>
#include <cstdint>
#include <mutex>
#include <set>
#include <unordered_map>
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
  uint64_t newMapPointId() {
    const uint64_t id = next_mp_id_;
    next_mp_id_ += mp_id_stride_;
    return id;
  }
  /// Map point ids first, first + stride, ... A tracking replica and the
  /// local mapping node that both create points use disjoint sequences.
  void setMapPointIds(uint64_t first, uint64_t stride) {
    next_mp_id_ = first;
    mp_id_stride_ = stride;
  }

  /// After loading a saved map: the next keyframe and point ids come after
  /// every id in it (points keep their sequence: first + k * stride).
  void continueIdsAfter(uint64_t keyframe_id, uint64_t map_point_id) {
    next_kf_id_ = std::max(next_kf_id_, keyframe_id + 1);
    if (next_mp_id_ <= map_point_id) next_mp_id_ += ((map_point_id - next_mp_id_) / mp_id_stride_ + 1) * mp_id_stride_;
  }

  void addKeyFrame(const KeyFramePtr& kf);
  void addMapPoint(const MapPointPtr& mp) {
    points_.insert(mp);
    by_id_[mp->id()] = mp;
    ++points_added_;
  }
  /// How many points were ever added: changes whenever a point is made.
  uint64_t pointsAdded() const { return points_added_; }
  void eraseMapPoint(const MapPointPtr& mp) {
    points_.erase(mp);
    const auto it = by_id_.find(mp->id());
    if (it != by_id_.end() && it->second == mp) by_id_.erase(it);
  }
  /// An active map point by id, or null.
  MapPointPtr mapPointById(uint64_t id) const {
    const auto it = by_id_.find(id);
    return it == by_id_.end() ? nullptr : it->second;
  }

  /// Active (not culled) keyframes in creation order.
  std::vector<KeyFramePtr> keyframes() const;
  /// Every keyframe ever created, culled ones included.
  const std::vector<KeyFramePtr>& allKeyFrames() const { return all_keyframes_; }
  const std::set<MapPointPtr>& mapPoints() const { return points_; }
  size_t numActiveKeyFrames() const;
  KeyFramePtr keyframeById(uint64_t id) const;

 private:
  mutable std::mutex mutex_;
  uint64_t next_kf_id_ = 1, next_mp_id_ = 1, mp_id_stride_ = 1, points_added_ = 0;
  std::vector<KeyFramePtr> all_keyframes_;
  std::set<MapPointPtr> points_;
  std::unordered_map<uint64_t, MapPointPtr> by_id_;
};

}  // namespace geoyolo::map
