// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/features/feature_set.h"

#include <algorithm>
#include <cmath>

namespace geoyolo::features {

void FeatureSet::assignDepthAndGrid(const cv::Mat& depth_m, const camera::PinholeCamera& cam) {
  const size_t n = keypoints.size();
  depth.assign(n, 0.0f);
  u_right.assign(n, -1.0f);
  for (size_t i = 0; i < n; ++i) {
    const int u = cvRound(keypoints[i].pt.x), v = cvRound(keypoints[i].pt.y);
    if (depth_m.empty() || u < 0 || v < 0 || u >= depth_m.cols || v >= depth_m.rows) continue;
    const float z = depth_m.at<float>(v, u);
    if (z > 0) {
      depth[i] = z;
      u_right[i] = points[i].x - static_cast<float>(cam.bf()) / z;
    }
  }
  buildGrid(cam);
}

void FeatureSet::restoreDerived(const camera::PinholeCamera& cam) {
  const size_t n = keypoints.size();
  u_right.assign(n, -1.0f);
  for (size_t i = 0; i < n; ++i) {
    if (depth[i] > 0) u_right[i] = points[i].x - static_cast<float>(cam.bf()) / depth[i];
  }
  buildGrid(cam);
}

void FeatureSet::buildGrid(const camera::PinholeCamera& cam) {
  const size_t n = keypoints.size();
  min_x_ = static_cast<float>(cam.minX());
  min_y_ = static_cast<float>(cam.minY());
  inv_cell_w_ = kCols / static_cast<float>(cam.maxX() - cam.minX());
  inv_cell_h_ = kRows / static_cast<float>(cam.maxY() - cam.minY());
  grid_.assign(kCols * kRows, {});
  for (size_t i = 0; i < n; ++i) {
    const int cx = static_cast<int>(std::floor((points[i].x - min_x_) * inv_cell_w_));
    const int cy = static_cast<int>(std::floor((points[i].y - min_y_) * inv_cell_h_));
    if (cx < 0 || cy < 0 || cx >= kCols || cy >= kRows) continue;
    grid_[static_cast<size_t>(cy * kCols + cx)].push_back(static_cast<uint32_t>(i));
  }
}

void FeatureSet::assignInstances(const cv::Mat& labels, int margin_px) {
  instance.assign(keypoints.size(), 0);
  boundary.assign(keypoints.size(), 0);
  excluded.assign(keypoints.size(), 0);
  if (labels.empty()) return;
  const int m = std::max(0, margin_px), d = (m * 7 + 5) / 10;  // d: the diagonal step, m / sqrt(2)
  const int du[8] = {m, -m, 0, 0, d, d, -d, -d}, dv[8] = {0, 0, m, -m, d, -d, d, -d};
  auto at = [&](int u, int v) -> uint16_t {
    return (u >= 0 && v >= 0 && u < labels.cols && v < labels.rows) ? labels.at<uint16_t>(v, u) : 0;
  };
  for (size_t i = 0; i < keypoints.size(); ++i) {
    const int u = cvRound(keypoints[i].pt.x), v = cvRound(keypoints[i].pt.y);
    uint16_t l = at(u, v), other = 0;
    for (int k = 0; k < 8 && m > 0 && !other; ++k) {
      const uint16_t s = at(u + du[k], v + dv[k]);
      if (!s || s == l) continue;
      if (!l) l = s;
      else other = s;
    }
    instance[i] = l;
    boundary[i] = other;
  }
}

void FeatureSet::featuresInArea(float u, float v, float r, int min_level, int max_level,
                                std::vector<size_t>& out) const {
  out.clear();
  if (grid_.empty()) return;
  const int x0 = std::max(0, static_cast<int>(std::floor((u - min_x_ - r) * inv_cell_w_)));
  const int x1 = std::min(kCols - 1, static_cast<int>(std::ceil((u - min_x_ + r) * inv_cell_w_)));
  const int y0 = std::max(0, static_cast<int>(std::floor((v - min_y_ - r) * inv_cell_h_)));
  const int y1 = std::min(kRows - 1, static_cast<int>(std::ceil((v - min_y_ + r) * inv_cell_h_)));
  if (x0 > x1 || y0 > y1) return;
  const float r2 = r * r;
  for (int cy = y0; cy <= y1; ++cy) {
    for (int cx = x0; cx <= x1; ++cx) {
      for (uint32_t i : grid_[static_cast<size_t>(cy * kCols + cx)]) {
        const int level = keypoints[i].octave;
        if (min_level >= 0 && level < min_level) continue;
        if (max_level >= 0 && level > max_level) continue;
        if (!excluded.empty() && excluded[i]) continue;
        const float dx = points[i].x - u, dy = points[i].y - v;
        if (dx * dx + dy * dy <= r2) out.push_back(i);
      }
    }
  }
}

}  // namespace geoyolo::features
