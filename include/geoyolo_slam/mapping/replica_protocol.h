// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <utility>
#include <vector>

#include "geoyolo_slam/features/feature_set.h"
#include "geoyolo_slam/map/tracked_object.h"

/// Tracking and local mapping as two map replicas (docs/architecture.md 11): tracking
/// sends each new keyframe as a KeyFramePacket, local mapping answers with a
/// MapUpdatePacket of what it changed. ROS-free; the ROS messages
/// geoyolo_slam/Keyframe and geoyolo_slam/MapUpdate carry the same fields
/// (ros/keyframe_msg.h).
///
/// Who owns what:
/// - tracking creates keyframes and the points made from their depth (odd
///   point ids), and owns the tracking counters and the moving beliefs;
/// - local mapping owns positions, descriptors, normals and distance ranges,
///   keyframe poses, the keyframe-to-point associations of the keyframes it
///   touched, the points it creates by triangulation (even ids), fusion and
///   culling.
/// A keyframe that local mapping has not answered yet keeps tracking's
/// associations; an update names only keyframes it processed.
namespace geoyolo::mapping {

/// A point local mapping erased: culled, or fused into `replacement`, which
/// then also took its tracking counters.
struct ErasedPoint {
  uint64_t id = 0, replacement = 0;  ///< 0: none
  int visible = 0, found = 0;
};

/// Tracking's view of one map point, sent with each keyframe.
struct PointStatus {
  uint64_t id = 0;
  int visible = 0, found = 0;
  double moving_probability = 0.5;
  uint8_t flags = 0;  ///< kExcluded | kProvisional
  static constexpr uint8_t kExcluded = 1, kProvisional = 2;
};

struct NewPoint {
  uint64_t id = 0;
  uint32_t feature = 0;  ///< the keyframe feature it was made from
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
};

struct KeyFramePacket {
  uint64_t id = 0, frame_id = 0;
  double stamp = 0;
  Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();
  bool anchor = false;             ///< the first keyframe of a new map (KeyFrame::isAnchor)
  features::FeatureSet features;       ///< keypoints, points, descriptors, depth, instance, excluded
  std::vector<int64_t> point_ids;  ///< per feature, -1 none
  std::vector<NewPoint> new_points;
  std::vector<PointStatus> statuses;
  std::vector<map::TrackedObject> objects;
};

/// Local mapping's state of one map point.
struct PointState {
  uint64_t id = 0, reference_kf = 0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::Zero();
  float min_distance = 0, max_distance = 0;  ///< raw range (MapPoint::rawMinDistance)
  std::array<uint8_t, 32> descriptor{};
};

struct KeyFrameState {
  uint64_t id = 0;
  std::vector<int64_t> point_ids;  ///< per feature, -1 none
};

struct MapUpdatePacket {
  uint64_t keyframe_id = 0;  ///< the keyframe whose processing this answers
  /// Pose (world -> camera) of every keyframe, culled ones through the tree.
  std::vector<std::pair<uint64_t, Eigen::Isometry3d>> poses;
  std::vector<uint64_t> culled_keyframes;
  std::vector<KeyFrameState> keyframes;  ///< complete associations of the touched keyframes
  std::vector<PointState> points;        ///< every point those associations name
  std::vector<ErasedPoint> erased_points;
  /// Covisibility edges (keyframe id, shared points) of the processed keyframe.
  std::vector<std::pair<uint64_t, int>> connections;
  /// After a loop correction: `keyframes` holds every active keyframe and
  /// `points` every point; the receiver then re-weighs the covisibility of
  /// every keyframe, as the correction did.
  bool whole_map = false;
};

/// The whole replica at one moment, for a local mapping node that starts
/// mid-run (a respawned one, or one that missed a keyframe): it loads this
/// and answers the keyframes that follow. Built from the packet types
/// above, plus the graph that packets and updates only ever change.
struct MapSnapshot {
  struct Graph {
    uint64_t parent = 0;  ///< spanning-tree parent, 0 none
    bool culled = false;
    Eigen::Isometry3d T_cp = Eigen::Isometry3d::Identity();  ///< culled: pose relative to the parent
    std::vector<std::pair<uint64_t, int>> connections;        ///< covisibility (keyframe, weight), in order
  };
  /// Every keyframe, culled ones too, in id order: features, pose, anchor,
  /// objects and associations (none for culled ones). new_points and
  /// statuses are empty: the points are below.
  std::vector<KeyFramePacket> keyframes;
  std::vector<Graph> graph;  ///< per keyframe
  std::vector<PointState> points;            ///< every active point
  std::vector<PointStatus> statuses;         ///< per point: tracking's counters and belief
  std::vector<uint64_t> first_keyframes;     ///< per point: the keyframe that made it
  uint64_t newestKeyFrame() const { return keyframes.empty() ? 0 : keyframes.back().id; }
};

}  // namespace geoyolo::mapping
