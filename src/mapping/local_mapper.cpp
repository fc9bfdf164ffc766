// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/mapping/local_mapper.h"

#include <cstdio>

#include <Eigen/SVD>
#include <cmath>
#include <unordered_set>

#include "geoyolo_slam/mapping/map_sync.h"
#include "geoyolo_slam/matching/orb_matcher.h"

namespace geoyolo::mapping {

namespace {

// Epipolar links a keyframe keeps at most (16 bytes each).
constexpr size_t kMaxEpipolarLinks = 500;

// Linear (DLT) triangulation of normalised-plane observations x1, x2 (pixels
// through K^-1) with projection matrices P1 = [R1 t1], P2 = [R2 t2].
bool triangulate(const Eigen::Vector3d& x1, const Eigen::Vector3d& x2, const Eigen::Isometry3d& T1,
                 const Eigen::Isometry3d& T2, Eigen::Vector3d& out) {
  const Eigen::Matrix<double, 3, 4> P1 = T1.matrix().topRows<3>(), P2 = T2.matrix().topRows<3>();
  Eigen::Matrix4d A;
  A.row(0) = x1.x() * P1.row(2) - P1.row(0);
  A.row(1) = x1.y() * P1.row(2) - P1.row(1);
  A.row(2) = x2.x() * P2.row(2) - P2.row(0);
  A.row(3) = x2.y() * P2.row(2) - P2.row(1);
  const Eigen::JacobiSVD<Eigen::Matrix4d> svd(A, Eigen::ComputeFullV);
  const Eigen::Vector4d X = svd.matrixV().col(3);
  if (std::abs(X.w()) < 1e-12) return false;
  out = X.head<3>() / X.w();
  return out.allFinite();
}

// Observation of p_w in a keyframe within chi-square bounds.
bool consistent(const map::KeyFrame& kf, size_t idx, const Eigen::Vector3d& p_w, const camera::PinholeCamera& cam,
                const features::ScaleInfo& scales) {
  const Eigen::Vector3d pc = kf.pose() * p_w;
  if (pc.z() <= 0) return false;
  const Eigen::Vector2d uv = cam.project(pc);
  const auto& f = kf.features();
  const double sigma2 = scales.sigma2[static_cast<size_t>(f.keypoints[idx].octave)];
  double e2 = (uv.x() - f.points[idx].x) * (uv.x() - f.points[idx].x) + (uv.y() - f.points[idx].y) * (uv.y() - f.points[idx].y);
  if (f.u_right[idx] > 0) {
    const double er = uv.x() - cam.bf() / pc.z() - f.u_right[idx];
    return (e2 + er * er) <= 7.8 * sigma2;
  }
  return e2 <= 5.991 * sigma2;
}

}  // namespace

bool shouldCullRecentPoint(const map::MapPoint& mp, uint64_t current_keyframe_id) {
  const uint64_t age = current_keyframe_id - mp.firstKeyFrameId();
  return mp.foundRatio() < 0.25f || (age >= 2 && mp.numObservations() <= 1);
}

LocalMapper::LocalMapper(map::Map& map, const camera::PinholeCamera& cam, const features::ScaleInfo& scales,
                         const LocalMappingParams& params, TimingLog* timing)
    : map_(map), cam_(cam), scales_(scales), params_(params), timing_(timing) {}

LocalMapper::~LocalMapper() {
  stop();
  // With a back-end factor on, say how much of it there was (docs/backend.md).
  const BackendTotals& b = backend_totals_;
  if ((params_.ba.rigid_segments || params_.ba.epipolar) && b.solves > 0) {
    const double n = static_cast<double>(b.solves);
    std::fprintf(stderr,
                 "geoyolo: backend: %lu local BAs; per BA %.1f rigid-segment factors (%.1f dropped as outliers), "
                 "%.1f epipolar (%.1f dropped)\n",
                 static_cast<unsigned long>(b.solves), b.rigid / n, b.rigid_outliers / n, b.epipolar / n,
                 b.epipolar_outliers / n);
  }
}

void LocalMapper::start() {
  if (worker_.joinable()) return;
  stopping_ = false;
  worker_ = std::thread(&LocalMapper::run, this);
}

void LocalMapper::stop() {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    stopping_ = true;
  }
  queue_cv_.notify_all();
  if (worker_.joinable()) worker_.join();
}

void LocalMapper::enqueue(const map::KeyFramePtr& kf) {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    queue_.push_back(kf);
    idle_ = false;
  }
  queue_cv_.notify_one();
}

size_t LocalMapper::queued() const {
  std::lock_guard<std::mutex> lock(queue_mutex_);
  return queue_.size();
}

void LocalMapper::run() {
  for (;;) {
    map::KeyFramePtr kf;
    {
      std::unique_lock<std::mutex> lock(queue_mutex_);
      queue_cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) break;  // stopping and drained
      kf = queue_.front();
      queue_.pop_front();
    }
    processKeyFrame(kf);
    std::lock_guard<std::mutex> lock(queue_mutex_);
    if (queue_.empty()) idle_ = true;
  }
}

void LocalMapper::processKeyFrame(const map::KeyFramePtr& kf) {
  ScopedTimer total(timing_, "mapping.keyframe_total");
  {
    std::lock_guard<std::mutex> lock(map_.mutex());
    insertKeyFrame(kf);
    cullRecentPoints(kf);
    {
      ScopedTimer t(timing_, "mapping.triangulation");
      createNewMapPoints(kf);
    }
    {
      ScopedTimer t(timing_, "mapping.fusion");
      fuseWithNeighbours(kf);
    }
  }
  if (params_.bundle_adjustment && map_.numActiveKeyFrames() > 2) {
    ScopedTimer t(timing_, "mapping.local_ba");
    const auto stats = optimization::localBundleAdjustment(kf, map_, cam_, scales_, params_.ba);
    // A row of timing.csv: count = solves, values = iterations per solve.
    if (timing_) timing_->add("mapping.local_ba_iterations", static_cast<double>(stats.iterations));
    if (timing_ && stats.reprojection_only_ms >= 0) {
      // backend.time_reprojection_only: the factors' cost on identical windows.
      timing_->add("mapping.local_ba_paired_with_factors", stats.with_factors_ms);
      timing_->add("mapping.local_ba_paired_reprojection_only", stats.reprojection_only_ms);
      if (stats.reprojection_only_ms > 0) {
        timing_->add("mapping.local_ba_paired_ratio", stats.with_factors_ms / stats.reprojection_only_ms);
      }
    }
    BackendTotals& b = backend_totals_;
    ++b.solves;
    b.rigid += static_cast<uint64_t>(stats.rigid_factors);
    b.rigid_outliers += static_cast<uint64_t>(stats.rigid_outliers);
    b.epipolar += static_cast<uint64_t>(stats.epipolar_factors);
    b.epipolar_outliers += static_cast<uint64_t>(stats.epipolar_outliers);
    if (stats.rejected && ++rejected_ba_ <= 5) {
      std::fprintf(stderr, "geoyolo: local BA at keyframe %lu diverged (non-finite): its result was dropped\n",
                   static_cast<unsigned long>(kf->id()));
    }
  }
  {
    std::lock_guard<std::mutex> lock(map_.mutex());
    {
      ScopedTimer t(timing_, "mapping.keyframe_culling");
      cullKeyFrames(kf);
    }
    eraseBadPoints();
  }
  if (done_) done_(kf);
}

void LocalMapper::insertKeyFrame(const map::KeyFramePtr& kf) {
  for (map::MapPointPtr& mp : connectKeyFrame(kf, scales_)) recent_points_.push_back(std::move(mp));
}

void LocalMapper::cullRecentPoints(const map::KeyFramePtr& kf) {
  for (auto it = recent_points_.begin(); it != recent_points_.end();) {
    const map::MapPointPtr& mp = *it;
    const uint64_t age = kf->id() - mp->firstKeyFrameId();
    if (mp->isBad()) {
      it = recent_points_.erase(it);
    } else if (shouldCullRecentPoint(*mp, kf->id())) {
      mp->setBad();
      it = recent_points_.erase(it);
    } else if (age >= 3) {
      it = recent_points_.erase(it);  // survived its probation
    } else {
      ++it;
    }
  }
}

void LocalMapper::createNewMapPoints(const map::KeyFramePtr& kf) {
  const Eigen::Vector3d c1 = kf->cameraCenter();
  const float ratio_factor = 1.5f * scales_.scale_factor;
  const Eigen::Isometry3d T1 = kf->pose();
  const Eigen::Matrix3d R1t = T1.rotation().transpose();
  for (map::KeyFrame* k2 : kf->bestCovisible(static_cast<size_t>(params_.triangulation_neighbours))) {
    const Eigen::Vector3d c2 = k2->cameraCenter();
    if ((c2 - c1).norm() < cam_.bf() / cam_.fx()) continue;  // baseline below the virtual stereo one
    const Eigen::Isometry3d T2 = k2->pose();
    const Eigen::Matrix3d R2t = T2.rotation().transpose();
    for (const auto& [i1, i2] : matching::searchForTriangulation(*kf, *k2, cam_, scales_)) {
      const auto& f1 = kf->features();
      const auto& f2 = k2->features();
      const Eigen::Vector3d x1((f1.points[i1].x - cam_.cx()) / cam_.fx(), (f1.points[i1].y - cam_.cy()) / cam_.fy(), 1);
      const Eigen::Vector3d x2((f2.points[i2].x - cam_.cx()) / cam_.fx(), (f2.points[i2].y - cam_.cy()) / cam_.fy(), 1);
      const double cos_rays = (R1t * x1).normalized().dot((R2t * x2).normalized());
      // Parallax that a depth reading gives, if any (virtual stereo baseline).
      const double cos_depth1 = f1.hasDepth(i1) ? std::cos(2 * std::atan2(cam_.bf() / cam_.fx() / 2, f1.depth[i1])) : 2.0;
      const double cos_depth2 = f2.hasDepth(i2) ? std::cos(2 * std::atan2(cam_.bf() / cam_.fx() / 2, f2.depth[i2])) : 2.0;
      const double cos_depth = std::min(cos_depth1, cos_depth2);
      // A pair that gives no point keeps its epipolar constraint for local BA.
      auto keepLink = [&] {
        if (!params_.ba.epipolar || kf->epipolar_links.size() >= kMaxEpipolarLinks) return;
        if ((!f1.excluded.empty() && f1.excluded[i1]) || (!f2.excluded.empty() && f2.excluded[i2])) return;
        kf->epipolar_links.push_back({k2->id(), static_cast<uint32_t>(i1), static_cast<uint32_t>(i2)});
      };
      Eigen::Vector3d p;
      if (cos_rays < cos_depth && cos_rays > 0 && cos_rays < 0.9998) {
        if (!triangulate(x1, x2, T1, T2, p)) {
          keepLink();
          continue;
        }
      } else if (cos_depth1 < cos_depth2) {
        p = T1.inverse() * cam_.backProject(f1.points[i1].x, f1.points[i1].y, f1.depth[i1]);
      } else if (cos_depth2 < 2.0) {
        p = T2.inverse() * cam_.backProject(f2.points[i2].x, f2.points[i2].y, f2.depth[i2]);
      } else {
        keepLink();
        continue;  // no parallax and no depth
      }
      if (!consistent(*kf, i1, p, cam_, scales_) || !consistent(*k2, i2, p, cam_, scales_)) continue;
      // Scale consistency: distance ratio vs. pyramid level ratio.
      const double d1 = (p - c1).norm(), d2 = (p - c2).norm();
      if (d1 == 0 || d2 == 0) continue;
      const double ratio_dist = d2 / d1;
      const double ratio_octave = scales_.scale[static_cast<size_t>(f1.keypoints[i1].octave)] /
                                  scales_.scale[static_cast<size_t>(f2.keypoints[i2].octave)];
      if (ratio_dist * ratio_factor < ratio_octave || ratio_dist > ratio_octave * ratio_factor) continue;
      auto mp = std::make_shared<map::MapPoint>(map_.newMapPointId(), p, kf.get());
      mp->addObservation(kf.get(), i1);
      mp->addObservation(k2, i2);
      kf->setMapPoint(i1, mp);
      k2->setMapPoint(i2, mp);
      mp->computeDistinctiveDescriptor();
      mp->updateNormalAndDepth(scales_);
      map_.addMapPoint(mp);
      recent_points_.push_back(mp);
    }
  }
}

void LocalMapper::fuseWithNeighbours(const map::KeyFramePtr& kf) {
  std::vector<map::KeyFramePtr> targets;
  auto addTarget = [&](map::KeyFrame* k) {
    if (k->isBad() || k == kf.get() || k->fuse_target_kf == kf->id()) return;
    k->fuse_target_kf = kf->id();
    if (auto ptr = map_.keyframeById(k->id())) targets.push_back(ptr);
  };
  for (map::KeyFrame* k : kf->bestCovisible(10)) {
    addTarget(k);
    for (map::KeyFrame* k2 : k->bestCovisible(5)) addTarget(k2);
  }
  std::vector<map::MapPointPtr> own;
  for (const auto& mp : kf->mapPoints()) {
    if (mp && !mp->isBad()) own.push_back(mp);
  }
  std::vector<map::MapPointPtr> candidates;
  for (const map::KeyFramePtr& t : targets) {
    matching::fuse(t, own, cam_, scales_, params_.fusion_radius_px);
    for (const auto& mp : t->mapPoints()) {
      if (!mp || mp->isBad() || mp->fuse_candidate_kf == kf->id()) continue;
      mp->fuse_candidate_kf = kf->id();
      candidates.push_back(mp);
    }
  }
  matching::fuse(kf, candidates, cam_, scales_, params_.fusion_radius_px);
  for (const auto& mp : kf->mapPoints()) {
    if (!mp || mp->isBad()) continue;
    mp->computeDistinctiveDescriptor();
    mp->updateNormalAndDepth(scales_);
  }
  kf->updateConnections();
}

void LocalMapper::cullKeyFrames(const map::KeyFramePtr& kf) {
  for (map::KeyFrame* k : kf->covisibleOrdered()) {
    if (k->isAnchor() || k->isBad() || k->not_erase) continue;
    int close_points = 0, redundant = 0;
    const auto& f = k->features();
    for (size_t i = 0; i < k->mapPoints().size(); ++i) {
      const map::MapPointPtr& mp = k->mapPoint(i);
      if (!mp || mp->isBad()) continue;
      if (!f.hasDepth(i) || f.depth[i] > params_.close_depth_m) continue;
      ++close_points;
      if (mp->numObservations() <= 3) continue;
      const int level = f.keypoints[i].octave;
      int seen_elsewhere = 0;
      for (const auto& [other, idx] : mp->observations()) {
        if (other == k) continue;
        if (other->features().keypoints[idx].octave <= level + 1 && ++seen_elsewhere >= 3) break;
      }
      if (seen_elsewhere >= 3) ++redundant;
    }
    if (close_points > 0 && redundant > params_.redundancy_ratio * close_points) k->setBad();
  }
}

void LocalMapper::eraseBadPoints() {
  std::vector<map::MapPointPtr> bad;
  for (const auto& mp : map_.mapPoints()) {
    if (mp->isBad()) bad.push_back(mp);
  }
  for (const auto& mp : bad) {
    if (erased_log_) {
      erased_log_->push_back({mp->id(), mp->replacement() ? mp->replacement()->id() : 0, mp->visibleCount(),
                              mp->foundCount()});
    }
    map_.eraseMapPoint(mp);
  }
}

}  // namespace geoyolo::mapping
