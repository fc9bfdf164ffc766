// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/dense/point_picker.h"

#include <cmath>
#include <algorithm>
#include <cstdio>
#include <cstdlib>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::dense {

PointPicker::PointPicker(double snap_radius_m) : snap_radius_m_(snap_radius_m), cloud_(new Cloud) {
  if (!(snap_radius_m >= 0) || !std::isfinite(snap_radius_m))
    throw Error("point picking: snap radius must be a finite distance >= 0 m, not " + std::to_string(snap_radius_m));
}

void PointPicker::setCloud(const Cloud& cloud) {
  Cloud::Ptr finite(new Cloud);
  finite->reserve(cloud.size());
  for (const auto& p : cloud.points)
    if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)) finite->push_back(p);
  cloud_ = finite;
  index_stale_ = true;  // built at the next pick: a live map changes far more often than it is clicked
}

const Pick& PointPicker::pick(const Eigen::Vector3d& clicked) {
  if (!clicked.allFinite()) throw Error("point picking: the clicked point is not finite");
  Pick p;
  p.index = static_cast<int>(picks_.size()) + 1;
  p.clicked = p.point = clicked;
  if (lod_) {
    io::CloudPoint c;
    double d = 0;
    const std::array<float, 3> q{static_cast<float>(clicked.x()), static_cast<float>(clicked.y()),
                                 static_cast<float>(clicked.z())};
    if (lod_->nearest(q, static_cast<float>(snap_radius_m_), c, &d)) {
      p.point = Eigen::Vector3d(c.x, c.y, c.z);
      p.snapped = true;
      p.snap_distance_m = (p.point - clicked).norm();
      p.r = c.r, p.g = c.g, p.b = c.b;
    }
  } else if (!cloud_->empty()) {
    if (index_stale_) {
      // An octree with leaves of the snap radius builds 2-4x faster than a
      // kd-tree on large maps (scripts/geoyolo bench pick); its search is exact.
      const double leaf_m = snap_radius_m_ > 0 ? snap_radius_m_ : 0.05;
      tree_ = std::make_unique<pcl::octree::OctreePointCloudSearch<pcl::PointXYZRGB>>(leaf_m);
      tree_->setInputCloud(cloud_);
      tree_->addPointsFromInputCloud();
      index_stale_ = false;
    }
    pcl::PointXYZRGB q;
    q.x = static_cast<float>(clicked.x()), q.y = static_cast<float>(clicked.y()), q.z = static_cast<float>(clicked.z());
    std::vector<int> idx(1);
    std::vector<float> sq(1);
    if (tree_->nearestKSearch(q, 1, idx, sq) == 1 && std::sqrt(sq[0]) <= snap_radius_m_) {
      const pcl::PointXYZRGB& c = (*cloud_)[idx[0]];
      p.point = Eigen::Vector3d(c.x, c.y, c.z);
      p.snapped = true;
      p.snap_distance_m = (p.point - clicked).norm();
      p.r = c.r, p.g = c.g, p.b = c.b;
    }
  }
  if (!picks_.empty()) {
    p.to_previous_m = (p.point - picks_.back().point).norm();
    p.path_length_m = picks_.back().path_length_m + p.to_previous_m;
    p.to_first_m = (p.point - picks_.front().point).norm();
  }
  picks_.push_back(p);
  return picks_.back();
}

void PointPicker::reset() {
  if (picks_.empty()) return;
  finished_.push_back(std::move(picks_));
  picks_.clear();
}

namespace {
const char* const kCsvHeader =
    "measurement,index,x_m,y_m,z_m,snapped,snap_distance_m,to_previous_m,path_length_m,to_first_m\n";
}  // namespace

void PointPicker::keepEarlier(const std::string& csv_text) {
  const std::string header = kCsvHeader;
  if (csv_text.compare(0, header.size(), header) != 0)
    throw Error("point picking: not a measurements file (its first line is not \"" +
                header.substr(0, header.size() - 1) + "\")");
  std::string rows = csv_text.substr(header.size());
  if (!rows.empty() && rows.back() != '\n') rows += '\n';
  int last = 0;
  for (size_t at = 0; at < rows.size();) {
    const size_t end = rows.find('\n', at);
    last = std::max(last, std::atoi(rows.c_str() + at));
    at = end + 1;
  }
  earlier_rows_ = rows;
  first_measurement_ = last + 1;
}

std::string PointPicker::csv() const {
  std::string out = kCsvHeader + earlier_rows_;
  char line[256];
  auto rows = [&](int measurement, const std::vector<Pick>& picks) {
    for (const Pick& p : picks) {
      std::snprintf(line, sizeof(line), "%d,%d,%.4f,%.4f,%.4f,%d,%.4f,%.4f,%.4f,%.4f\n", measurement, p.index,
                    p.point.x(), p.point.y(), p.point.z(), p.snapped ? 1 : 0, p.snap_distance_m, p.to_previous_m,
                    p.path_length_m, p.to_first_m);
      out += line;
    }
  };
  for (size_t m = 0; m < finished_.size(); ++m) rows(first_measurement_ + static_cast<int>(m), finished_[m]);
  rows(measurement(), picks_);
  return out;
}

}  // namespace geoyolo::dense
