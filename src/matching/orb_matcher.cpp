// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/common/rotation.h"
#include "geoyolo_slam/matching/orb_matcher.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "geoyolo_slam/features/orb_extractor.h"

namespace geoyolo::matching {

using features::descriptorDistance;

namespace {

constexpr int kHistogramBins = 30;

// Rotation consistency: matches vote with the difference of their keypoint
// angles; only the three strongest bins survive (ORB-SLAM).
class RotationHistogram {
 public:
  void add(float angle1, float angle2, size_t index) {
    float rot = angle1 - angle2;
    if (rot < 0) rot += 360.0f;
    int bin = static_cast<int>(std::round(rot * kHistogramBins / 360.0f));
    if (bin == kHistogramBins) bin = 0;
    bins_[static_cast<size_t>(bin)].push_back(index);
  }
  /// Indices in bins other than the three largest.
  std::vector<size_t> rejected() const {
    std::array<size_t, 3> best{0, 0, 0};
    std::array<int, 3> best_idx{-1, -1, -1};
    for (int i = 0; i < kHistogramBins; ++i) {
      const size_t s = bins_[static_cast<size_t>(i)].size();
      if (s > best[0]) {
        best = {s, best[0], best[1]};
        best_idx = {i, best_idx[0], best_idx[1]};
      } else if (s > best[1]) {
        best = {best[0], s, best[1]};
        best_idx = {best_idx[0], i, best_idx[1]};
      } else if (s > best[2]) {
        best[2] = s;
        best_idx[2] = i;
      }
    }
    // Weak second / third bins are not kept (less than 10 % of the first).
    if (best[1] < 0.1 * best[0]) best_idx[1] = best_idx[2] = -1;
    else if (best[2] < 0.1 * best[0]) best_idx[2] = -1;
    std::vector<size_t> out;
    for (int i = 0; i < kHistogramBins; ++i) {
      if (i == best_idx[0] || i == best_idx[1] || i == best_idx[2]) continue;
      out.insert(out.end(), bins_[static_cast<size_t>(i)].begin(), bins_[static_cast<size_t>(i)].end());
    }
    return out;
  }

 private:
  std::array<std::vector<size_t>, kHistogramBins> bins_;
};

}  // namespace

bool predictProjection(const map::MapPoint& mp, const Eigen::Isometry3d& T_cw,
                       const camera::PinholeCamera& cam, const features::ScaleInfo& scales,
                       float min_view_cos, ProjectedPoint& out) {
  const Eigen::Vector3d& pw = mp.position();
  const Eigen::Vector3d pc = T_cw * pw;
  if (pc.z() <= 0.0) return false;
  const Eigen::Vector2d uv = cam.project(pc);
  if (!cam.inImage(uv.x(), uv.y())) return false;
  const Eigen::Vector3d center = T_cw.inverse().translation();
  const Eigen::Vector3d po = pw - center;
  const float dist = static_cast<float>(po.norm());
  if (dist < mp.minDistance() || dist > mp.maxDistance()) return false;
  const float view_cos = static_cast<float>(po.dot(mp.normal()) / dist);
  if (view_cos < min_view_cos) return false;
  out.u = static_cast<float>(uv.x());
  out.v = static_cast<float>(uv.y());
  out.u_right = static_cast<float>(uv.x() - cam.bf() / pc.z());
  out.level = mp.predictLevel(dist, scales);
  out.view_cos = view_cos;
  return true;
}

int searchByProjection(map::Frame& current, const map::Frame& last, float radius,
                       const camera::PinholeCamera& cam, const features::ScaleInfo& scales) {
  int matches = 0;
  RotationHistogram hist;
  std::vector<size_t> candidates;
  for (size_t i = 0; i < last.map_points.size(); ++i) {
    const map::MapPointPtr& mp = last.map_points[i];
    if (!mp || last.outlier[i] || mp->isBad() || mp->isExcluded()) continue;
    const Eigen::Vector3d pc = current.T_cw * mp->position();
    if (pc.z() <= 0) continue;
    const Eigen::Vector2d uv = cam.project(pc);
    if (!cam.inImage(uv.x(), uv.y())) continue;
    const int level = last.features.keypoints[i].octave;
    const float r = radius * scales.scale[static_cast<size_t>(level)];
    current.features.featuresInArea(static_cast<float>(uv.x()), static_cast<float>(uv.y()), r,
                                    std::max(0, level - 1), level + 1, candidates);
    int best = 256;
    size_t best_idx = 0;
    const float ur = static_cast<float>(uv.x() - cam.bf() / pc.z());
    for (size_t j : candidates) {
      if (current.map_points[j] && current.map_points[j]->numObservations() > 0) continue;
      if (current.features.u_right[j] > 0 && std::abs(ur - current.features.u_right[j]) > r) continue;
      const int d = descriptorDistance(mp->descriptor(), current.features.descriptor(j));
      if (d < best) best = d, best_idx = j;
    }
    if (best <= kDistHigh) {
      current.map_points[best_idx] = mp;
      current.outlier[best_idx] = 0;
      hist.add(last.features.keypoints[i].angle, current.features.keypoints[best_idx].angle, best_idx);
      ++matches;
    }
  }
  for (size_t j : hist.rejected()) {
    current.map_points[j].reset();
    --matches;
  }
  return matches;
}

int searchLocalPoints(map::Frame& frame, const std::vector<ProjectedPoint>& points, float radius,
                      const features::ScaleInfo& scales) {
  int matches = 0;
  std::vector<size_t> candidates;
  for (const ProjectedPoint& p : points) {
    // Points seen head-on are searched in a smaller window.
    const float r = radius * (p.view_cos > 0.998f ? 2.5f : 4.0f) * scales.scale[static_cast<size_t>(p.level)];
    frame.features.featuresInArea(p.u, p.v, r, p.level - 1, p.level, candidates);
    int best = 256, second = 256, best_level = -1, second_level = -1;
    size_t best_idx = 0;
    for (size_t j : candidates) {
      const map::MapPointPtr& existing = frame.map_points[j];
      if (existing && existing->numObservations() > 0) continue;
      if (frame.features.u_right[j] > 0 && std::abs(p.u_right - frame.features.u_right[j]) > r) continue;
      const int d = descriptorDistance(p.point->descriptor(), frame.features.descriptor(j));
      const int level = frame.features.keypoints[j].octave;
      if (d < best) {
        second = best, second_level = best_level;
        best = d, best_level = level, best_idx = j;
      } else if (d < second) {
        second = d, second_level = level;
      }
    }
    if (best > kDistHigh) continue;
    if (best_level == second_level && best > 0.8f * second) continue;
    frame.map_points[best_idx] = p.point;
    frame.outlier[best_idx] = 0;
    ++matches;
  }
  return matches;
}

int searchByDescriptors(const map::KeyFrame& kf, map::Frame& frame, float ratio) {
  RotationHistogram hist;
  std::vector<int> taken(frame.size(), -1);  // frame index -> kf index of its current match
  std::vector<int> taken_dist(frame.size(), 256);
  for (size_t i = 0; i < kf.mapPoints().size(); ++i) {
    const map::MapPointPtr& mp = kf.mapPoint(i);
    if (!mp || mp->isBad() || mp->isExcluded()) continue;
    const uint8_t* d1 = kf.features().descriptor(i);
    int best = 256, second = 256;
    size_t best_idx = 0;
    for (size_t j = 0; j < frame.size(); ++j) {
      if (!frame.features.excluded.empty() && frame.features.excluded[j]) continue;
      const int d = descriptorDistance(d1, frame.features.descriptor(j));
      if (d < best) second = best, best = d, best_idx = j;
      else if (d < second) second = d;
    }
    if (best > kDistLow + 20 || best >= ratio * second) continue;
    if (best >= taken_dist[best_idx]) continue;
    taken[best_idx] = static_cast<int>(i);
    taken_dist[best_idx] = best;
  }
  int matches = 0;
  for (size_t j = 0; j < frame.size(); ++j) {
    if (taken[j] < 0) continue;
    const size_t i = static_cast<size_t>(taken[j]);
    frame.map_points[j] = kf.mapPoint(i);
    frame.outlier[j] = 0;
    hist.add(kf.features().keypoints[i].angle, frame.features.keypoints[j].angle, j);
    ++matches;
  }
  for (size_t j : hist.rejected()) {
    frame.map_points[j].reset();
    --matches;
  }
  return matches;
}

Eigen::Matrix3d fundamental(const Eigen::Isometry3d& T_21, const camera::PinholeCamera& cam) {
  Eigen::Matrix3d K;
  K << cam.fx(), 0, cam.cx(), 0, cam.fy(), cam.cy(), 0, 0, 1;
  const Eigen::Vector3d t = T_21.translation();
  const Eigen::Matrix3d Kinv = K.inverse();
  return Kinv.transpose() * skew<double>(t) * T_21.rotation() * Kinv;
}

double epipolarDistance(const Eigen::Matrix3d& F21, const Eigen::Vector2d& x1, const Eigen::Vector2d& x2) {
  const Eigen::Vector3d l = F21 * Eigen::Vector3d(x1.x(), x1.y(), 1.0);
  const double norm = std::sqrt(l.x() * l.x() + l.y() * l.y());
  if (norm < 1e-12) return 0.0;
  return std::abs(l.x() * x2.x() + l.y() * x2.y() + l.z()) / norm;
}

std::vector<std::pair<size_t, size_t>> searchForTriangulation(const map::KeyFrame& k1, const map::KeyFrame& k2,
                                                              const camera::PinholeCamera& cam,
                                                              const features::ScaleInfo& scales) {
  const Eigen::Isometry3d T_21 = k2.pose() * k1.pose().inverse();
  const Eigen::Matrix3d F21 = fundamental(T_21, cam);
  const auto& f1 = k1.features();
  const auto& f2 = k2.features();
  std::vector<size_t> free2;
  for (size_t j = 0; j < f2.size(); ++j) {
    if (!k2.mapPoint(j)) free2.push_back(j);
  }
  std::vector<int> match_of2(f2.size(), -1), dist_of2(f2.size(), 256);
  for (size_t i = 0; i < f1.size(); ++i) {
    if (k1.mapPoint(i)) continue;
    const Eigen::Vector2d x1(f1.points[i].x, f1.points[i].y);
    const Eigen::Vector3d l = F21 * Eigen::Vector3d(x1.x(), x1.y(), 1.0);
    const double ln = std::sqrt(l.x() * l.x() + l.y() * l.y());
    if (ln < 1e-12) continue;
    int best = kDistLow + 1, second = 256;
    size_t best_j = 0;
    bool found = false;
    for (size_t j : free2) {
      const double e = std::abs(l.x() * f2.points[j].x + l.y() * f2.points[j].y + l.z()) / ln;
      // 3.84: chi-square 95 % with 1 dof, in units of the keypoint's level sigma.
      if (e * e >= 3.84 * scales.sigma2[static_cast<size_t>(f2.keypoints[j].octave)]) continue;
      const int d = descriptorDistance(f1.descriptor(i), f2.descriptor(j));
      if (d < best) second = best, best = d, best_j = j, found = true;
      else if (d < second) second = d;
    }
    if (!found || (second < 256 && best >= 0.8 * second)) continue;
    if (best < dist_of2[best_j]) {
      match_of2[best_j] = static_cast<int>(i);
      dist_of2[best_j] = best;
    }
  }
  RotationHistogram hist;
  std::vector<std::pair<size_t, size_t>> out;
  for (size_t j = 0; j < f2.size(); ++j) {
    if (match_of2[j] < 0) continue;
    hist.add(f1.keypoints[static_cast<size_t>(match_of2[j])].angle, f2.keypoints[j].angle, out.size());
    out.emplace_back(static_cast<size_t>(match_of2[j]), j);
  }
  std::vector<char> drop(out.size(), 0);
  for (size_t k : hist.rejected()) drop[k] = 1;
  std::vector<std::pair<size_t, size_t>> kept;
  for (size_t k = 0; k < out.size(); ++k) {
    if (!drop[k]) kept.push_back(out[k]);
  }
  return kept;
}

int fuse(const map::KeyFramePtr& kf, const std::vector<map::MapPointPtr>& points,
         const camera::PinholeCamera& cam, const features::ScaleInfo& scales, float radius) {
  int fused = 0;
  std::vector<size_t> candidates;
  const auto& f = kf->features();
  for (const map::MapPointPtr& mp : points) {
    if (!mp || mp->isBad() || mp->isObservedBy(kf.get())) continue;
    ProjectedPoint p;
    if (!predictProjection(*mp, kf->pose(), cam, scales, 0.5f, p)) continue;
    const float r = radius * scales.scale[static_cast<size_t>(p.level)];
    f.featuresInArea(p.u, p.v, r, -1, -1, candidates);
    int best = 256;
    size_t best_j = 0;
    for (size_t j : candidates) {
      const int level = f.keypoints[j].octave;
      if (level < p.level - 1 || level > p.level) continue;
      const float ex = p.u - f.points[j].x, ey = p.v - f.points[j].y;
      float e2 = ex * ex + ey * ey;
      if (f.u_right[j] > 0) {
        const float er = p.u_right - f.u_right[j];
        e2 += er * er;
        if (e2 * scales.inv_sigma2[static_cast<size_t>(level)] > 7.8f) continue;  // chi2 95 %, 3 dof
      } else if (e2 * scales.inv_sigma2[static_cast<size_t>(level)] > 5.99f) {  // 2 dof
        continue;
      }
      const int d = descriptorDistance(mp->descriptor(), f.descriptor(j));
      if (d < best) best = d, best_j = j;
    }
    if (best > kDistLow) continue;
    const map::MapPointPtr existing = kf->mapPoint(best_j);
    if (existing && !existing->isBad()) {
      if (existing->numObservations() > mp->numObservations()) mp->replaceWith(existing, mp);
      else existing->replaceWith(mp, existing);
    } else {
      mp->addObservation(kf.get(), best_j);
      kf->setMapPoint(best_j, mp);
    }
    ++fused;
  }
  return fused;
}

}  // namespace geoyolo::matching
