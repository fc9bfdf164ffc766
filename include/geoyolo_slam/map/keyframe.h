// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <map>
#include <memory>
#include <set>
#include <vector>

#include "geoyolo_slam/features/feature_set.h"
#include "geoyolo_slam/map/map_point.h"
#include "geoyolo_slam/map/tracked_object.h"

namespace geoyolo::map {

/// A feature pair matched between two keyframes that gave no map point (no
/// depth, too little parallax): the epipolar factor of local BA
/// (DESIGN.md 7). Kept by the newer keyframe; `other` by id, since the other
/// keyframe may be culled.
struct EpipolarLink {
  uint64_t other_kf;
  uint32_t index, other_index;  ///< feature in this keyframe, in the other
};

/// A keyframe: features, the map points they observe, the pose, and its
/// place in the covisibility graph and spanning tree. Accessed under
/// Map::mutex() like MapPoint.
class KeyFrame {
 public:
  KeyFrame(uint64_t id, uint64_t frame_id, double stamp, features::FeatureSet features,
           std::vector<MapPointPtr> map_points, const Eigen::Isometry3d& T_cw);

  uint64_t id() const { return id_; }
  uint64_t frameId() const { return frame_id_; }
  double stamp() const { return stamp_; }
  const features::FeatureSet& features() const { return features_; }
  /// Instance labels and exclusion flags of the features, for masks that
  /// arrive after the keyframe was made (real-time mode); under the map lock.
  void assignInstances(const cv::Mat& labels, int margin_px = 0) { features_.assignInstances(labels, margin_px); }
  std::vector<uint8_t>& excludedFeatures() { return features_.excluded; }

  const Eigen::Isometry3d& pose() const { return T_cw_; }  ///< world -> camera
  void setPose(const Eigen::Isometry3d& T_cw) { T_cw_ = T_cw; }
  Eigen::Vector3d cameraCenter() const { return T_cw_.inverse().translation(); }

  const std::vector<MapPointPtr>& mapPoints() const { return map_points_; }
  const MapPointPtr& mapPoint(size_t i) const { return map_points_[i]; }
  void setMapPoint(size_t i, MapPointPtr mp) { map_points_[i] = std::move(mp); }
  void eraseMapPoint(size_t i) { map_points_[i].reset(); }

  /// Recomputes covisibility weights (shared map points, >= 15 or the best one)
  /// and, the first time, the spanning-tree parent.
  void updateConnections();
  /// Sets the covisibility edges (keyframe, shared points) as updateConnections()
  /// would have computed them, both directions (a map replica taking them
  /// from local mapping).
  void setConnections(std::vector<std::pair<KeyFrame*, int>> edges);
  std::vector<KeyFrame*> bestCovisible(size_t n) const;
  const std::vector<KeyFrame*>& covisibleOrdered() const { return ordered_; }
  int weight(KeyFrame* other) const;
  void eraseConnection(KeyFrame* other);

  KeyFrame* parent() const { return parent_; }
  const std::set<KeyFrame*, KeyFrameIdLess>& children() const { return children_; }

  /// Removes the keyframe from the graph (keyframe culling): observations
  /// dropped, children re-parented, pose kept relative to the parent so that
  /// frames referencing it still get a trajectory pose. Its features and
  /// map point associations are released (both become empty).
  void setBad();
  bool isBad() const { return bad_; }
  /// Keyframe 1, or the first keyframe of a new map started after tracking
  /// was lost (Tracker::restart): fixed in bundle adjustment, never culled,
  /// never given a spanning-tree parent.
  bool isAnchor() const { return anchor_; }
  void setAnchor() { anchor_ = true; }
  /// Pose of a (possibly culled) keyframe through its parent chain.
  Eigen::Isometry3d poseThroughTree() const;
  /// A culled keyframe's pose relative to its parent (identity otherwise).
  const Eigen::Isometry3d& poseToParent() const { return T_cp_; }
  /// A replica rebuilt from a snapshot (mapping::loadMapSnapshot): this
  /// keyframe's covisibility edges in their order, its spanning-tree parent
  /// and its culled state exactly as the source had them. Touches no other
  /// keyframe's edges; a live keyframe becomes its parent's child.
  void restoreGraph(std::vector<std::pair<KeyFrame*, int>> ordered_edges, KeyFrame* parent, bool culled,
                    const Eigen::Isometry3d& T_cp);

  std::vector<TrackedObject> objects;  ///< objects in view and their motion states at this keyframe
  /// Local mapping's matches without a 3D point (LocalMapper, with
  /// backend.epipolar on); not part of replicas or saved maps: only the
  /// process that runs local BA makes and uses them.
  std::vector<EpipolarLink> epipolar_links;
  bool not_erase = false;           ///< protected from culling while in use
  uint64_t ba_local_kf = 0;         ///< markers of local BA / local map passes
  uint64_t ba_fixed_kf = 0;
  uint64_t track_reference_frame = 0;
  uint64_t fuse_target_kf = 0;

 private:
  void addChild(KeyFrame* kf) { children_.insert(kf); }
  void eraseChild(KeyFrame* kf) { children_.erase(kf); }

  uint64_t id_, frame_id_;
  double stamp_;
  features::FeatureSet features_;
  std::vector<MapPointPtr> map_points_;
  Eigen::Isometry3d T_cw_;
  std::map<KeyFrame*, int, KeyFrameIdLess> weights_;
  std::vector<KeyFrame*> ordered_;
  KeyFrame* parent_ = nullptr;
  std::set<KeyFrame*, KeyFrameIdLess> children_;
  bool first_connection_ = true;
  bool bad_ = false;
  bool anchor_ = false;
  Eigen::Isometry3d T_cp_ = Eigen::Isometry3d::Identity();  // to parent, set when culled
};

using KeyFramePtr = std::shared_ptr<KeyFrame>;

}  // namespace geoyolo::map
