// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/dense/dense_eval.h"

#include <pcl/kdtree/kdtree_flann.h>

#include <algorithm>
#include <set>
#include <tuple>
#include <unordered_set>

namespace geoyolo::dense {

double distanceToBoxSurface(const synth::Box& box, const Eigen::Vector3d& p) {
  const Eigen::Vector3d q = box.R_wb.cast<double>().transpose() * (p - box.center.cast<double>());
  const Eigen::Vector3d d = q.cwiseAbs() - box.half.cast<double>();
  const double outside = d.cwiseMax(0.0).norm();
  const double inside = std::min(d.maxCoeff(), 0.0);
  return std::abs(outside + inside);  // |signed distance|: the same for solids and shells
}

bool insideBox(const synth::Box& box, const Eigen::Vector3d& p, double margin) {
  const Eigen::Vector3d q = box.R_wb.cast<double>().transpose() * (p - box.center.cast<double>());
  return (q.cwiseAbs() - box.half.cast<double>()).maxCoeff() <= margin;
}

DenseMetrics evaluateSyntheticMap(const Cloud& cloud, const synth::SyntheticScene& scene,
                                  const std::vector<double>& frame_times, const std::vector<double>& keyframe_times,
                                  const camera::Intrinsics& K, const DenseEvalOptions& o) {
  DenseMetrics m;
  m.points = cloud.size();
  std::set<uint16_t> moving;
  for (const synth::InstanceInfo& in : scene.instances()) {
    for (double t : frame_times) {
      if (scene.isMoving(in.id, t)) {
        moving.insert(in.id);
        break;
      }
    }
  }
  const double t0 = frame_times.empty() ? 0.0 : frame_times.front();
  std::vector<synth::Box> static_boxes;
  for (const synth::Box& b : scene.boxesAt(t0))
    if (!moving.count(b.instance)) static_boxes.push_back(b);
  std::vector<synth::Box> swept;
  for (double t : frame_times)
    for (const synth::Box& b : scene.boxesAt(t))
      if (moving.count(b.instance)) swept.push_back(b);
  // Axis-aligned bound of the swept volume: most points skip the box tests.
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = Eigen::Vector3d::Constant(-1e9);
  for (const synth::Box& b : swept) {
    const Eigen::Vector3d ext = (b.R_wb.cwiseAbs() * b.half).cast<double>() + Eigen::Vector3d::Constant(o.ghost_margin_m);
    lo = lo.cwiseMin(b.center.cast<double>() - ext);
    hi = hi.cwiseMax(b.center.cast<double>() + ext);
  }

  std::vector<double> dist;
  dist.reserve(cloud.size());
  double sum = 0;
  for (const auto& pt : cloud.points) {
    const Eigen::Vector3d p(pt.x, pt.y, pt.z);
    double d = 1e9;
    for (const synth::Box& b : static_boxes) d = std::min(d, distanceToBoxSurface(b, p));
    dist.push_back(d);
    sum += d;
    if (d <= o.static_tolerance_m) continue;
    if ((p.array() < lo.array()).any() || (p.array() > hi.array()).any()) continue;
    for (const synth::Box& b : swept) {
      if (insideBox(b, p, o.ghost_margin_m)) {
        ++m.ghosts;
        break;
      }
    }
  }
  if (!dist.empty()) {
    m.accuracy_mean_m = sum / dist.size();
    std::nth_element(dist.begin(), dist.begin() + dist.size() / 2, dist.end());
    m.accuracy_median_m = dist[dist.size() / 2];
    m.ghost_ratio = static_cast<double>(m.ghosts) / dist.size();
  }

  // Hidden background: static surface points that a moving object covered in
  // a keyframe, found by rendering the view with and without the movers.
  std::unordered_set<int64_t> seen;
  std::vector<Eigen::Vector3d> hidden;
  for (double t : keyframe_times) {
    const std::vector<synth::Box> all = scene.boxesAt(t);
    std::vector<synth::Box> still;
    for (const synth::Box& b : all)
      if (!moving.count(b.instance)) still.push_back(b);
    const Eigen::Isometry3d T_wc = scene.cameraPose(t);
    const synth::RenderedView full = synth::renderView(all, T_wc, K);
    const synth::RenderedView bg = synth::renderView(still, T_wc, K);
    for (int v = 0; v < K.height; v += o.sample_step_px) {
      for (int u = 0; u < K.width; u += o.sample_step_px) {
        if (!moving.count(full.labels.at<uint16_t>(v, u))) continue;
        const double z = bg.depth_m.at<float>(v, u);
        if (!(z > 0.4 && z < o.max_depth_m)) continue;
        const Eigen::Vector3d p = T_wc * Eigen::Vector3d((u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z);
        const Eigen::Vector3i key = (p / 0.02).array().floor().cast<int>();
        const int64_t h = (static_cast<int64_t>(key.x() & 0x1FFFFF) << 42) |
                          (static_cast<int64_t>(key.y() & 0x1FFFFF) << 21) | (key.z() & 0x1FFFFF);
        if (seen.insert(h).second) hidden.push_back(p);
      }
    }
  }
  m.hidden_samples = hidden.size();
  if (!hidden.empty() && !cloud.empty()) {
    pcl::KdTreeFLANN<pcl::PointXYZRGB> tree;
    auto shared = std::make_shared<Cloud>(cloud);
    tree.setInputCloud(shared);
    size_t covered = 0;
    std::vector<int> idx(1);
    std::vector<float> d2(1);
    for (const Eigen::Vector3d& p : hidden) {
      pcl::PointXYZRGB q;
      q.x = p.x(), q.y = p.y(), q.z = p.z();
      if (tree.nearestKSearch(q, 1, idx, d2) == 1 && d2[0] <= o.completeness_radius_m * o.completeness_radius_m)
        ++covered;
    }
    m.completeness = static_cast<double>(covered) / hidden.size();
  }
  return m;
}

}  // namespace geoyolo::dense
