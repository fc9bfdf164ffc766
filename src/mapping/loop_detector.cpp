// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/mapping/loop_detector.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <climits>
#include <unordered_set>

#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/map/frame.h"
#include "geoyolo_slam/matching/orb_matcher.h"

namespace geoyolo::mapping {

namespace {

constexpr int kMaxDescriptorDistance = 50;  // ORB-SLAM's TH_LOW
constexpr double kRatio = 0.75;
constexpr double kGroupRatio = 0.75;        // groups under this share of the best group's score are dropped
constexpr double kChi2TwoDof = 5.991;
constexpr float kGuidedRadiusPx = 10.0f;    // ORB-SLAM's loop search by projection
constexpr int kDirectIndexLevelsUp = 2;

bool usablePoint(const map::MapPointPtr& mp) { return mp && !mp->isBad() && mp->movingProbability() <= 0.5; }

/// World -> camera transform taking the points X (world) onto P (camera):
/// least squares over the given pairs (Umeyama, no scale).
Eigen::Isometry3d fitRigid(const std::vector<Eigen::Vector3d>& X, const std::vector<Eigen::Vector3d>& P,
                           const size_t* pick, size_t n) {
  Eigen::Matrix3Xd src(3, static_cast<Eigen::Index>(n)), dst(3, static_cast<Eigen::Index>(n));
  for (size_t k = 0; k < n; ++k) {
    src.col(static_cast<Eigen::Index>(k)) = X[pick[k]];
    dst.col(static_cast<Eigen::Index>(k)) = P[pick[k]];
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.matrix() = Eigen::umeyama(src, dst, false);
  return T;
}

}  // namespace

LoopDetector::LoopDetector(std::shared_ptr<const place::Vocabulary> vocabulary, const camera::PinholeCamera& cam,
                           const features::ScaleInfo& scales, const LoopParams& params, TimingLog* timing)
    : vocabulary_(std::move(vocabulary)),
      cam_(cam),
      scales_(scales),
      params_(params),
      timing_(timing),
      database_(vocabulary_->size()),
      rng_(params.seed) {}

const LoopDetector::Indexed& LoopDetector::index(const map::KeyFrame& kf) {
  auto it = indexed_.find(kf.id());
  if (it != indexed_.end()) return it->second;
  Indexed x;
  const std::vector<uint8_t> use = place::staticFeatures(kf);
  vocabulary_->transform(kf.features().descriptors, x.bow, &x.direct, kDirectIndexLevelsUp, &use);
  return indexed_.emplace(kf.id(), std::move(x)).first->second;
}

void LoopDetector::add(const map::KeyFrame& kf) {
  if (kf.isBad()) return;
  database_.add(kf.id(), index(kf).bow);
  ++keyframes_seen_;
}

std::optional<LoopEvent> LoopDetector::process(const map::KeyFramePtr& kf, const map::Map& map) {
  ScopedTimer timer(timing_, "loop.detect");
  const Indexed& query = index(*kf);
  ++keyframes_seen_;
  struct AddOnExit {
    place::KeyFrameDatabase& db;
    uint64_t id;
    const place::BowVector& bow;
    ~AddOnExit() { db.add(id, bow); }
  } add{database_, kf->id(), query.bow};
  if (!params_.enabled || kf->isBad()) return std::nullopt;
  if (keyframes_seen_ <= static_cast<size_t>(params_.min_keyframes_between) ||
      (last_loop_keyframe_ > 0 && kf->id() < last_loop_keyframe_ + static_cast<uint64_t>(params_.min_keyframes_between))) {
    groups_.clear();
    return std::nullopt;
  }

  // 1. Candidates: at least as like the keyframe as its least like covisible one.
  std::unordered_set<uint64_t> exclude{kf->id()};
  double min_score = 1.0;
  bool any_covisible = false;
  for (map::KeyFrame* c : kf->covisibleOrdered()) {
    exclude.insert(c->id());
    if (c->isBad()) continue;
    const auto it = indexed_.find(c->id());
    if (it == indexed_.end()) continue;
    min_score = std::min(min_score, place::Vocabulary::score(query.bow, it->second.bow));
    any_covisible = true;
  }
  if (!any_covisible) min_score = 0.0;
  place::KeyFrameDatabase::Query q;
  q.min_score = min_score;
  q.exclude = &exclude;
  const std::vector<place::KeyFrameDatabase::Candidate> found = database_.query(query.bow, q);
  std::unordered_map<uint64_t, double> score_of;
  for (const auto& c : found) score_of[c.id] = c.score;

  // Grouped by covisibility: each candidate's group scores its members.
  struct Grouped {
    map::KeyFramePtr best;
    double accumulated;
  };
  std::vector<Grouped> grouped;
  double best_accumulated = 0;
  for (const auto& c : found) {
    map::KeyFramePtr ckf = map.keyframeById(c.id);
    if (!ckf || ckf->isBad()) continue;
    double acc = c.score, best_score = c.score;
    map::KeyFramePtr best = ckf;
    for (map::KeyFrame* n : ckf->bestCovisible(10)) {
      const auto it = score_of.find(n->id());
      if (it == score_of.end() || n->isBad()) continue;
      acc += it->second;
      if (it->second > best_score) {
        best_score = it->second;
        if (auto p = map.keyframeById(n->id())) best = p;
      }
    }
    grouped.push_back({best, acc});
    best_accumulated = std::max(best_accumulated, acc);
  }
  std::vector<map::KeyFramePtr> kept;
  for (const Grouped& g : grouped) {
    if (g.accumulated < kGroupRatio * best_accumulated) continue;
    if (std::find(kept.begin(), kept.end(), g.best) == kept.end()) kept.push_back(g.best);
  }

  // 2. Consistency with the groups of the keyframes before.
  std::vector<std::pair<std::set<uint64_t>, int>> groups;
  std::vector<map::KeyFramePtr> enough;
  for (const map::KeyFramePtr& c : kept) {
    std::set<uint64_t> group{c->id()};
    for (map::KeyFrame* n : c->covisibleOrdered()) group.insert(n->id());
    int count = 0;
    bool consistent = false;
    for (const auto& [previous, previous_count] : groups_) {
      const bool shares = std::any_of(group.begin(), group.end(), [&](uint64_t id) { return previous.count(id) > 0; });
      if (!shares) continue;
      consistent = true;
      count = std::max(count, previous_count + 1);
    }
    if (!consistent) count = 0;
    if (count >= params_.consistency && std::find(enough.begin(), enough.end(), c) == enough.end()) enough.push_back(c);
    groups.emplace_back(std::move(group), count);
  }
  groups_ = std::move(groups);
  const size_t first_record = candidates_.size();
  for (const map::KeyFramePtr& c : kept) {
    const bool is_enough = std::find(enough.begin(), enough.end(), c) != enough.end();
    candidates_.push_back({kf->stamp(), c->stamp(), is_enough ? CandidateRecord::kConsistent : CandidateRecord::kDatabase});
  }
  auto recordVerified = [&](const map::KeyFramePtr& c) {
    for (size_t k = first_record; k < candidates_.size(); ++k) {
      if (candidates_[k].candidate_stamp == c->stamp()) candidates_[k].stage = CandidateRecord::kVerified;
    }
  };

  // 3. Geometric verification, best group first.
  for (const map::KeyFramePtr& c : enough) {
    ++consistent_candidates_;
    std::optional<LoopEvent> event = verify(kf, c);
    if (!event) continue;
    recordVerified(c);
    event->score = score_of.count(c->id()) ? score_of[c->id()] : 0.0;
    ++loops_;
    last_loop_keyframe_ = kf->id();
    groups_.clear();
    return event;
  }
  return std::nullopt;
}

bool LoopDetector::fits(const features::FeatureSet& features, size_t i, const Eigen::Vector3d& X,
                        const Eigen::Isometry3d& T_cw) const {
  const Eigen::Vector3d q = T_cw * X;
  if (q.z() <= 0 || !features.hasDepth(i)) return false;
  const Eigen::Vector2d uv = cam_.project(q);
  const double du = uv.x() - features.points[i].x, dv = uv.y() - features.points[i].y;
  const double sigma2 = scales_.sigma2[static_cast<size_t>(features.keypoints[i].octave)];
  const double z = features.depth[i];
  return du * du + dv * dv <= kChi2TwoDof * sigma2 && std::abs(q.z() - z) <= 0.04 + 0.01 * z * z;
}

int LoopDetector::refitRigid(map::Frame& f) const {
  // The pose from the matches' 3D-3D pairs (the features' depths against
  // the points), not from their reprojections alone: across a wall 2-3 m
  // away a sideways shift and a turn reproject alike, and the virtual
  // stereo residual hardly tells them apart. On sitting_loop the
  // reprojection refinement had moved a loop pose 4-6 cm from the truth
  // that the 3D-3D fit held to 7 mm.
  std::vector<Eigen::Vector3d> P, X;
  std::vector<size_t> feature, in;
  for (size_t i = 0; i < f.size(); ++i) {
    if (!f.map_points[i] || !f.features.hasDepth(i)) continue;
    feature.push_back(i);
    P.push_back(cam_.backProject(f.features.points[i].x, f.features.points[i].y, f.features.depth[i]));
    X.push_back(f.map_points[i]->position());
  }
  for (int round = 0; round < 3; ++round) {
    in.clear();
    for (size_t k = 0; k < feature.size(); ++k) {
      if (fits(f.features, feature[k], X[k], f.T_cw)) in.push_back(k);
    }
    if (in.size() < 3) break;
    f.T_cw = fitRigid(X, P, in.data(), in.size());
  }
  int inliers = 0;
  for (size_t i = 0; i < f.size(); ++i) {
    f.outlier[i] = f.map_points[i] && !(f.features.hasDepth(i) && fits(f.features, i, f.map_points[i]->position(), f.T_cw));
    inliers += f.map_points[i] && !f.outlier[i];
  }
  return inliers;
}

int LoopDetector::guidedSearch(map::Frame& f, const std::vector<map::MapPointPtr>& points) const {
  std::unordered_set<const map::MapPoint*> have;
  for (const auto& mp : f.map_points) {
    if (mp) have.insert(mp.get());
  }
  std::vector<matching::ProjectedPoint> projected;
  for (const map::MapPointPtr& mp : points) {
    if (have.count(mp.get())) continue;
    matching::ProjectedPoint p;
    if (!matching::predictProjection(*mp, f.T_cw, cam_, scales_, 0.5f, p)) continue;
    p.point = mp;
    projected.push_back(std::move(p));
  }
  matching::searchLocalPoints(f, projected, kGuidedRadiusPx, scales_);
  return refitRigid(f);
}

std::optional<LoopEvent> LoopDetector::verify(const map::KeyFramePtr& kf, const map::KeyFramePtr& candidate) {
  ScopedTimer timer(timing_, "loop.verify");
  const Indexed& a = index(*kf);
  const Indexed& b = index(*candidate);
  const features::FeatureSet& fa = kf->features();
  const features::FeatureSet& fb = candidate->features();

  // Descriptor matches under the same direct-index node: the keyframe's
  // features with depth against the candidate's static map points.
  std::unordered_map<const map::MapPoint*, std::pair<size_t, int>> best_for_point;  // -> (feature, distance)
  std::vector<std::pair<size_t, map::MapPointPtr>> matches;
  auto ia = a.direct.begin();
  auto ib = b.direct.begin();
  std::vector<std::pair<size_t, map::MapPointPtr>> raw;
  while (ia != a.direct.end() && ib != b.direct.end()) {
    if (ia->first < ib->first) {
      ++ia;
      continue;
    }
    if (ib->first < ia->first) {
      ++ib;
      continue;
    }
    for (uint32_t i : ia->second) {
      if (!fa.hasDepth(i) || (i < fa.excluded.size() && fa.excluded[i])) continue;
      int best = INT_MAX, second = INT_MAX;
      map::MapPointPtr best_mp;
      for (uint32_t j : ib->second) {
        const map::MapPointPtr& mp = candidate->mapPoint(j);
        if (!usablePoint(mp)) continue;
        const int d = features::descriptorDistance(fa.descriptor(i), fb.descriptor(j));
        if (d < best) {
          second = best;
          best = d;
          best_mp = mp;
        } else if (d < second) {
          second = d;
        }
      }
      if (!best_mp || best > kMaxDescriptorDistance || best >= kRatio * second) continue;
      auto [it, inserted] = best_for_point.try_emplace(best_mp.get(), i, best);
      if (!inserted && best < it->second.second) it->second = {i, best};
      raw.emplace_back(i, best_mp);
    }
    ++ia;
    ++ib;
  }
  for (const auto& [i, mp] : raw) {
    if (best_for_point.at(mp.get()).first == i) matches.emplace_back(i, mp);
  }
  if (static_cast<int>(matches.size()) < params_.min_matches) return std::nullopt;

  // SE(3) RANSAC on the 3D-3D pairs: the keyframe's depths, the map's points.
  std::vector<Eigen::Vector3d> P(matches.size()), X(matches.size());
  for (size_t k = 0; k < matches.size(); ++k) {
    const size_t i = matches[k].first;
    P[k] = cam_.backProject(fa.points[i].x, fa.points[i].y, fa.depth[i]);
    X[k] = matches[k].second->position();
  }
  auto inlier = [&](const Eigen::Isometry3d& T, size_t k) { return fits(fa, matches[k].first, X[k], T); };
  const size_t n = matches.size();
  size_t best_inliers = 0;
  Eigen::Isometry3d best_T = Eigen::Isometry3d::Identity();
  for (int it = 0; it < params_.ransac_iterations; ++it) {
    size_t pick[3];
    for (int s = 0; s < 3; ++s) {
      rng_ = rng_ * 1664525u + 1013904223u;
      pick[s] = (rng_ >> 8) % n;
    }
    if (pick[0] == pick[1] || pick[1] == pick[2] || pick[0] == pick[2]) continue;
    const Eigen::Vector3d e1 = X[pick[1]] - X[pick[0]], e2 = X[pick[2]] - X[pick[0]];
    if (e1.cross(e2).norm() < 1e-4) continue;  // nearly collinear: the pose is not determined
    const Eigen::Isometry3d T = fitRigid(X, P, pick, 3);
    size_t count = 0;
    for (size_t k = 0; k < n; ++k) count += inlier(T, k);
    if (count > best_inliers) best_inliers = count, best_T = T;
  }
  if (static_cast<int>(best_inliers) < params_.min_inliers) return std::nullopt;
  std::vector<size_t> in;
  for (size_t k = 0; k < n; ++k) {
    if (inlier(best_T, k)) in.push_back(k);
  }
  best_T = fitRigid(X, P, in.data(), in.size());

  // The RANSAC inliers, then the guided search by projection (both fitted
  // on the 3D-3D pairs: refitRigid).
  map::Frame f;
  f.id = kf->frameId();
  f.features = fa;
  f.map_points.assign(fa.size(), nullptr);
  f.outlier.assign(fa.size(), 0);
  for (size_t k : in) f.map_points[matches[k].first] = matches[k].second;
  f.T_cw = best_T;
  refitRigid(f);
  for (size_t i = 0; i < f.size(); ++i) {
    if (f.outlier[i]) f.map_points[i].reset(), f.outlier[i] = 0;
  }
  std::vector<map::MapPointPtr> group_points;  // the candidate's and its covisible keyframes' static points
  {
    std::unordered_set<const map::MapPoint*> seen;
    std::vector<map::KeyFrame*> group{candidate.get()};
    for (map::KeyFrame* c : candidate->bestCovisible(10)) group.push_back(c);
    for (map::KeyFrame* g : group) {
      if (g->isBad()) continue;
      for (const map::MapPointPtr& mp : g->mapPoints()) {
        if (usablePoint(mp) && seen.insert(mp.get()).second) group_points.push_back(mp);
      }
    }
  }
  guidedSearch(f, group_points);
  LoopEvent e;
  for (size_t i = 0; i < f.size(); ++i) {
    if (f.map_points[i] && !f.outlier[i]) e.matched_points.emplace_back(i, f.map_points[i]);
  }
  e.inliers = static_cast<int>(e.matched_points.size());
  if (e.inliers < params_.min_projected) return std::nullopt;
  // The keyframes covisible with kf must find the same place where the
  // loop puts them: a loop seen through a corner of the image fits its few
  // matches well and its neighbours' views badly.
  if (params_.covisible_checks > 0) {
    int agree = 0, tried = 0;
    const Eigen::Isometry3d T_wk = kf->pose().inverse();
    for (map::KeyFrame* c : kf->bestCovisible(static_cast<size_t>(params_.covisible_checks) + 2)) {
      if (c->isBad()) continue;
      ++tried;
      map::Frame g;
      g.id = c->frameId();
      g.features = c->features();
      g.map_points.assign(g.features.size(), nullptr);
      g.outlier.assign(g.features.size(), 0);
      const Eigen::Isometry3d predicted = c->pose() * T_wk * f.T_cw;
      g.T_cw = predicted;
      const int found = guidedSearch(g, group_points);
      const Eigen::Isometry3d d = predicted.inverse() * g.T_cw;
      const double angle = Eigen::AngleAxisd(d.rotation()).angle();
      if (found >= params_.min_projected / 2 && d.translation().norm() <= params_.agreement_m &&
          angle <= params_.agreement_deg * M_PI / 180.0) {
        ++agree;
      }
      if (agree >= params_.covisible_checks) break;
    }
    e.covisible_agreeing = agree;
    if (agree < params_.covisible_checks && tried >= params_.covisible_checks) return std::nullopt;
  }
  e.keyframe_id = kf->id();
  e.candidate_id = candidate->id();
  e.keyframe_stamp = kf->stamp();
  e.candidate_stamp = candidate->stamp();
  e.matches = static_cast<int>(n);
  e.ransac_inliers = static_cast<int>(best_inliers);
  e.T_cw_loop = f.T_cw;
  e.T_cw_before = kf->pose();
  return e;
}

}  // namespace geoyolo::mapping
