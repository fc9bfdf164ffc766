// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Geometry>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "geoyolo_slam/dense/restoration.h"
#include "geoyolo_slam/map/tracked_object.h"

namespace octomap {
class OcTree;
}

namespace geoyolo::dense {

using Cloud = pcl::PointCloud<pcl::PointXYZRGB>;

struct DenseParams {
  RestorationParams restoration;
  bool remove_moving = true;   ///< false: fuse raw frames (the naive baseline)
  bool restore = true;         ///< fill the removed pixels (8.1 + 8.2); false leaves them out
  bool drop_undecided_prior_dynamic = true;  ///< a person not judged yet stays out of the static map
  int mask_dilation_px = 4;
  int source_keyframes = 6;    ///< earlier keyframes warped into a new keyframe's holes
  int max_image_keyframes = 12;  ///< keyframes whose images are kept; older ones keep only their cloud
  /// Keyframes whose clouds are kept apart (moved by each pose update); the
  /// older ones are merged, at their pose then, into one voxelized cloud that
  /// no longer moves (0: all kept apart). Memory then grows with the space
  /// seen, not with the length of the recording.
  int max_cloud_keyframes = 30;
  int pixel_step = 2;          ///< back-projection stride (pixels)
  double voxel_m = 0.02;       ///< voxel grid (centroid) of the fused cloud
  int sor_k = 16;              ///< statistical outlier removal: neighbours
  double sor_std = 2.0;        ///< drop points beyond mean + sor_std * std of the neighbour distance
  bool octomap = true;
  double octomap_resolution_m = 0.05;
  bool carve_cloud = true;     ///< drop cloud points whose OctoMap voxel was later seen through (free)
  double repose_translation_m = 0.01, repose_rotation_deg = 0.5;  ///< pose change that re-fuses
};

/// One keyframe as the dense mapper receives it (from the tracker, or a
/// geoyolo_slam/Keyframe message).
struct DenseKeyFrameInput {
  uint64_t id = 0;
  double stamp = 0;
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();  ///< camera to map
  cv::Mat bgr;      ///< CV_8UC3
  cv::Mat depth_m;  ///< CV_32FC1 metres, 0 / NaN = invalid
  cv::Mat labels;   ///< CV_16UC1 instance labels or empty
  std::vector<map::TrackedObject> objects;  ///< motion states of the labelled instances
};

/// What happened to one keyframe.
struct KeyFrameReport {
  bool accepted = false;
  std::string message;  ///< why it was skipped, empty when accepted
  size_t removed_pixels = 0, warped = 0, interpolated = 0, unfilled = 0, points = 0;
  double restore_ms = 0, fuse_ms = 0;
};

struct PoseUpdateReport {
  size_t updated = 0, unchanged = 0;
  /// Poses of frozen keyframes. Their points are in the frozen cloud, each
  /// with the keyframe it came from, and move with it: `frozen_moved` of
  /// them changed (a loop's correction reaches the whole cloud).
  size_t frozen = 0, frozen_moved = 0;
  std::vector<uint64_t> unknown_ids;  ///< poses for keyframes the mapper never received
};

/// The dense static map (docs/architecture.md 8): per keyframe, moving pixels removed
/// and restored, back-projected into a keyframe-local cloud kept with its
/// pose; the map is the union of those clouds under the current (optimized)
/// poses, voxel-downsampled and outlier-filtered, with an OctoMap whose free
/// space carving erases what later views see through. Images are kept for the
/// newest `max_image_keyframes` only, clouds apart for the newest
/// `max_cloud_keyframes` (older ones are frozen into one cloud: memory stays
/// bounded); pose updates re-fuse from the local clouds. All public calls
/// lock one mutex.
class DenseMapper {
 public:
  DenseMapper(const camera::Intrinsics& K, const DenseParams& params);
  ~DenseMapper();

  /// Restores and fuses one keyframe. Bad input (wrong types, no valid depth,
  /// a non-finite pose, a repeated id) is reported, never thrown: the map survives.
  KeyFrameReport addKeyFrame(const DenseKeyFrameInput& kf);
  /// Moves keyframes to optimized poses (camera to map).
  PoseUpdateReport updatePoses(const std::map<uint64_t, Eigen::Isometry3d>& T_wc);
  /// Forgets keyframes (their points leave the map).
  size_t removeKeyFrames(const std::vector<uint64_t>& ids);
  /// A static cloud saved with a map (map frame; staticCloudBeside): it
  /// joins the frozen cloud, its voxels occupied in the OctoMap, and the
  /// keyframes of the new run fuse and carve on top of it. Returns the
  /// points it holds after the voxel grid.
  size_t loadStaticCloud(const Cloud& cloud);

  /// The fused static cloud in the map frame (voxel grid, SOR, carving).
  Cloud::Ptr cloud();
  /// The occupancy map under the current poses (rebuilt when poses moved).
  const octomap::OcTree* octree();
  /// Writes static_cloud.ply, static_cloud.pcd (binary) and static_map.bt
  /// into `dir`, each atomically; throws geoyolo::Error naming the path.
  void save(const std::string& dir);

  size_t keyframes() const;
  size_t keyframesWithImages() const;
  /// Keyframes whose points were merged into the frozen cloud (max_cloud_keyframes).
  size_t keyframesFrozen() const;
  const DenseParams& params() const { return params_; }
  /// The last restored keyframe's images (for overlays and tests).
  RestoredImage lastRestored() const;

 private:
  struct Entry {
    uint64_t id;
    double stamp;
    Eigen::Isometry3d T_wc, T_wc_fused;  ///< current pose; pose the OctoMap saw it at
    Cloud::Ptr local;                    ///< background, camera frame, voxelized
    std::map<int, Cloud::Ptr> objects;   ///< kept objects' points by track id (dropped if one moves later)
    cv::Mat bgr, depth_m, removed;       ///< kept for the newest keyframes only
    cv::Mat labels;
    std::vector<map::TrackedObject> tracked;
    bool frozen = false;                 ///< its points are in frozen_ (local and objects released)
  };
  Cloud::Ptr fuseLocked();
  /// Background and kept objects of e in the map frame, at its current pose.
  void appendInMapFrame(const Entry& e, Cloud& out) const;
  /// Merges the oldest clouds beyond max_cloud_keyframes into frozen_.
  void freezeOldClouds();
  void rebuildOctreeIfStale();
  void insertIntoOctree(const Entry& e);

  camera::Intrinsics K_;
  DenseParams params_;
  mutable std::mutex mutex_;
  std::map<uint64_t, Entry> entries_;
  /// Map frame, voxelized: the points of frozen keyframes, each labelled
  /// with its keyframe's id (0: a cloud loaded with a saved map) so that a
  /// pose update moves it with that keyframe.
  pcl::PointCloud<pcl::PointXYZRGBL>::Ptr frozen_;
  size_t frozen_count_ = 0;
  std::set<int> moved_tracks_;  ///< objects ever judged moving
  std::unique_ptr<octomap::OcTree> octree_;
  bool octree_stale_ = false;
  Cloud::Ptr cached_;
  RestoredImage last_;
};

/// Where the dense static cloud of a saved map file lives: beside it,
/// `<map file>.static_cloud.pcd` (`--save-map`, `~save_map`).
std::string staticCloudBeside(const std::string& map_file);

/// Cloud files: .ply and .pcd (binary), chosen by extension. Saving is atomic.
void saveCloud(const Cloud& cloud, const std::string& path);
Cloud::Ptr loadCloud(const std::string& path);

}  // namespace geoyolo::dense
