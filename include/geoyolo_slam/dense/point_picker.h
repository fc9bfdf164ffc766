// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <pcl/octree/octree_search.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "geoyolo_slam/io/cloud_lod.h"

namespace geoyolo::dense {

/// One picked point of a measurement (docs/architecture.md 9: point picking and
/// measurement). Distances are in metres in the map frame.
struct Pick {
  int index = 0;                   ///< 1-based, in the order of the clicks
  Eigen::Vector3d clicked{0, 0, 0};  ///< where the click landed
  Eigen::Vector3d point{0, 0, 0};    ///< the map point it snapped to, or the click
  bool snapped = false;            ///< point is a point of the static cloud
  double snap_distance_m = 0;      ///< |point - clicked| when snapped
  uint8_t r = 0, g = 0, b = 0;     ///< the cloud point's colour when snapped
  double to_previous_m = 0;        ///< straight distance to the previous pick (0 for the first)
  double path_length_m = 0;        ///< sum of the distances from the first pick to this one
  double to_first_m = 0;           ///< straight distance to the first pick
};

/// Picks points of the static cloud and measures between them.
///
/// A click in rviz lands on the rendered splat of a point, a few millimetres
/// to a point size away from the point itself. The pick therefore snaps to
/// the nearest point of the cloud when one lies within `snap_radius_m`, so
/// the coordinates shown are those of the map; a click farther from the
/// cloud is kept as it is (and says so). Not thread-safe: one caller (the
/// node's callbacks) owns it.
class PointPicker {
 public:
  using Cloud = pcl::PointCloud<pcl::PointXYZRGB>;

  /// Throws geoyolo::Error when `snap_radius_m` is negative or not finite.
  explicit PointPicker(double snap_radius_m);

  /// Replaces the cloud picks snap to (the static map as last published).
  /// Non-finite points are skipped. Earlier picks keep their coordinates.
  /// The search index is built at the next pick, not here: a live map is
  /// republished every few seconds and clicked far less often.
  void setCloud(const Cloud& cloud);
  size_t cloudSize() const { return cloud_->size(); }
  /// Picks snap to the full resolution of a large cloud's LOD cache instead
  /// of the displayed cloud (a preview of it); nullptr: back to the cloud.
  void setFullResolution(std::shared_ptr<io::CloudLod> lod) { lod_ = std::move(lod); }
  bool fullResolution() const { return lod_ != nullptr; }

  /// Adds a pick at `clicked` (map frame). Throws geoyolo::Error for a
  /// non-finite point; the picks so far are unchanged then.
  const Pick& pick(const Eigen::Vector3d& clicked);

  /// Starts a new measurement: the picks so far move to the finished ones
  /// (still in csv()), the next pick is P1 again. The cloud stays.
  void reset();
  /// The picks of the current measurement.
  const std::vector<Pick>& picks() const { return picks_; }
  /// 1-based number of the current measurement.
  int measurement() const { return first_measurement_ + static_cast<int>(finished_.size()); }

  /// Keeps the measurements of an earlier session: `csv_text` is a file
  /// csv() wrote. Its rows stay at the top of csv() and numbering goes on
  /// after its last measurement. Throws geoyolo::Error, keeping nothing, when
  /// the text is not such a file (its first line is not csv()'s header).
  /// Call it before the first pick.
  void keepEarlier(const std::string& csv_text);

  /// Every pick of every measurement as CSV, a header line then one row per
  /// pick; the first column is the measurement's number.
  std::string csv() const;

 private:
  double snap_radius_m_;
  Cloud::Ptr cloud_;
  std::shared_ptr<io::CloudLod> lod_;
  std::unique_ptr<pcl::octree::OctreePointCloudSearch<pcl::PointXYZRGB>> tree_;
  bool index_stale_ = false;
  std::vector<Pick> picks_;
  std::vector<std::vector<Pick>> finished_;
  std::string earlier_rows_;   ///< rows of an earlier session's file
  int first_measurement_ = 1;  ///< number of this session's first measurement
};

}  // namespace geoyolo::dense
