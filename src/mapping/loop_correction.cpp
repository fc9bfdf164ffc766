// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/mapping/loop_correction.h"

#include <algorithm>
#include <cstdio>
#include <map>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "geoyolo_slam/mapping/map_sync.h"
#include "geoyolo_slam/matching/orb_matcher.h"
#include "geoyolo_slam/optimization/pose_graph.h"

namespace geoyolo::mapping {

namespace {
constexpr float kFuseRadiusPx = 4.0f;  // ORB-SLAM's loop fusion radius
}  // namespace

LoopCorrectionStats correctLoop(const LoopEvent& loop, map::Map& map, const camera::PinholeCamera& cam,
                                const features::ScaleInfo& scales,
                                std::vector<std::pair<uint64_t, uint64_t>>& loop_edges, TimingLog* timing,
                                std::vector<ErasedPoint>* erased_log, int strong_covisibility) {
  ScopedTimer timer(timing, "loop.correction");
  LoopCorrectionStats stats;
  const map::KeyFramePtr kf = map.keyframeById(loop.keyframe_id);
  const map::KeyFramePtr candidate = map.keyframeById(loop.candidate_id);
  if (!kf || !candidate || kf->isBad() || candidate->isBad()) return stats;

  const std::vector<map::KeyFramePtr> active = map.keyframes();
  std::unordered_map<const map::KeyFrame*, size_t> index;
  std::vector<Eigen::Isometry3d> before(active.size());  // the poses as they were
  for (size_t k = 0; k < active.size(); ++k) {
    index[active[k].get()] = k;
    before[k] = active[k]->pose();
  }

  // 1. The loop keyframe's group takes the loop's pose, its points with it.
  std::vector<map::KeyFramePtr> group{kf};
  for (map::KeyFrame* c : kf->covisibleOrdered()) {
    if (c->isBad() || !index.count(c)) continue;
    if (auto p = map.keyframeById(c->id())) group.push_back(p);
  }
  std::unordered_set<const map::KeyFrame*> in_group;
  for (const auto& g : group) in_group.insert(g.get());
  if (in_group.count(candidate.get())) return stats;  // already connected: nothing to close
  const Eigen::Isometry3d T_wk = kf->pose().inverse();
  std::unordered_map<const map::MapPoint*, const map::KeyFrame*> moved_by;
  for (const map::KeyFramePtr& g : group) {
    const Eigen::Isometry3d T_new = g->pose() * T_wk * loop.T_cw_loop;
    const Eigen::Isometry3d back = T_new.inverse() * g->pose();  // old world -> new world, for its points
    for (const map::MapPointPtr& mp : g->mapPoints()) {
      if (!mp || mp->isBad() || moved_by.count(mp.get())) continue;
      mp->setPosition(back * mp->position());
      moved_by[mp.get()] = g.get();
    }
    g->setPose(T_new);
  }
  stats.group_keyframes = group.size();

  // 2. Fusion: the verified matches, then the candidate side's points.
  std::map<const map::KeyFrame*, std::set<uint64_t>, std::less<>> old_connections;
  for (const map::KeyFramePtr& g : group) {
    for (map::KeyFrame* c : g->covisibleOrdered()) old_connections[g.get()].insert(c->id());
  }
  for (const auto& [i, loop_mp] : loop.matched_points) {
    if (!loop_mp || loop_mp->isBad()) continue;
    const map::MapPointPtr existing = kf->mapPoint(i);
    if (existing == loop_mp) continue;
    if (existing && !existing->isBad()) {
      existing->replaceWith(loop_mp, existing);
    } else if (!loop_mp->isObservedBy(kf.get())) {
      loop_mp->addObservation(kf.get(), i);
      kf->setMapPoint(i, loop_mp);
    }
    ++stats.fused_points;
  }
  std::vector<map::MapPointPtr> loop_points;
  std::unordered_set<const map::MapPoint*> seen;
  std::vector<map::KeyFrame*> loop_side{candidate.get()};
  for (map::KeyFrame* c : candidate->bestCovisible(10)) loop_side.push_back(c);
  for (map::KeyFrame* c : loop_side) {
    if (c->isBad() || in_group.count(c)) continue;
    for (const map::MapPointPtr& mp : c->mapPoints()) {
      if (mp && !mp->isBad() && seen.insert(mp.get()).second) loop_points.push_back(mp);
    }
  }
  for (const map::KeyFramePtr& g : group) {
    stats.fused_points += static_cast<size_t>(matching::fuse(g, loop_points, cam, scales, kFuseRadiusPx));
  }
  std::vector<map::MapPointPtr> bad;
  for (const auto& mp : map.mapPoints()) {
    if (mp->isBad()) bad.push_back(mp);
  }
  for (const auto& mp : bad) {
    if (erased_log) {
      erased_log->push_back({mp->id(), mp->replacement() ? mp->replacement()->id() : 0, mp->visibleCount(),
                             mp->foundCount()});
    }
    map.eraseMapPoint(mp);
  }
  // The new edges across the loop.
  std::vector<optimization::PoseGraphEdge> edges;
  std::set<std::pair<size_t, size_t>> have;  // (min, max) index pairs with an edge
  auto addEdge = [&](size_t i, size_t j, const Eigen::Isometry3d& T_ij) {
    const auto key = std::minmax(i, j);
    if (i == j || !have.insert(key).second) return false;
    edges.push_back({i, j, T_ij, 1.0});
    return true;
  };
  for (const map::KeyFramePtr& g : group) {
    g->updateConnections();
  }
  for (const map::KeyFramePtr& g : group) {
    const size_t gi = index.at(g.get());
    const auto& old = old_connections[g.get()];
    for (map::KeyFrame* c : g->covisibleOrdered()) {
      if (c->isBad() || in_group.count(c) || old.count(c->id()) || !index.count(c)) continue;
      const size_t ci = index.at(c);
      // Measured now: the group's corrected poses against the loop side's.
      if (addEdge(gi, ci, g->pose() * c->pose().inverse())) ++stats.loop_connections;
    }
  }
  loop_edges.emplace_back(kf->id(), candidate->id());
  {
    const size_t ki = index.at(kf.get()), ci = index.at(candidate.get());
    if (addEdge(ki, ci, loop.T_cw_loop * candidate->pose().inverse())) ++stats.loop_connections;
  }

  // 3. The essential graph, measured from the poses before the correction.
  for (size_t k = 0; k < active.size(); ++k) {
    const map::KeyFrame* K = active[k].get();
    if (const map::KeyFrame* p = K->parent(); p && index.count(p)) {
      const size_t pi = index.at(p);
      addEdge(k, pi, before[k] * before[pi].inverse());
    }
    for (map::KeyFrame* c : K->covisibleOrdered()) {
      if (K->weight(c) < strong_covisibility) break;  // ordered by weight
      if (!index.count(c) || c->id() < K->id()) continue;
      const size_t ci = index.at(c);
      // Within the group both ends moved together; across the loop the new
      // edges above already hold.
      if (in_group.count(K) != in_group.count(c)) continue;
      addEdge(k, ci, before[k] * before[ci].inverse());
    }
  }
  for (const auto& [a, b] : loop_edges) {
    const map::KeyFramePtr A = map.keyframeById(a), B = map.keyframeById(b);
    if (!A || !B || !index.count(A.get()) || !index.count(B.get())) continue;
    if (A == kf && B == candidate) continue;
    const size_t ai = index.at(A.get()), bi = index.at(B.get());
    addEdge(ai, bi, before[ai] * before[bi].inverse());
  }
  std::vector<Eigen::Isometry3d> poses(active.size());
  for (size_t k = 0; k < active.size(); ++k) poses[k] = active[k]->pose();
  const std::vector<Eigen::Isometry3d> initial = poses;
  // Fixed: the candidate, and one keyframe in each part of the graph that
  // does not reach it (a map started after a loss, not yet joined).
  std::vector<char> fixed(active.size(), 0);
  {
    std::vector<std::vector<size_t>> adjacent(active.size());
    for (const auto& e : edges) adjacent[e.i].push_back(e.j), adjacent[e.j].push_back(e.i);
    std::vector<int> component(active.size(), -1);
    int next = 0;
    auto flood = [&](size_t start) {
      std::vector<size_t> stack{start};
      component[start] = next;
      while (!stack.empty()) {
        const size_t u = stack.back();
        stack.pop_back();
        for (size_t v : adjacent[u]) {
          if (component[v] < 0) component[v] = next, stack.push_back(v);
        }
      }
      ++next;
    };
    const size_t ci = index.at(candidate.get());
    flood(ci);
    fixed[ci] = 1;
    for (size_t k = 0; k < active.size(); ++k) {
      if (component[k] >= 0) continue;
      flood(k);
      fixed[k] = 1;
    }
  }
  const optimization::PoseGraphStats pg = optimization::optimizePoseGraph(poses, fixed, edges);
  stats.graph_keyframes = active.size();
  stats.graph_edges = edges.size();
  stats.iterations = pg.iterations;
  if (!pg.usable) {
    // Keep the group's correction only; the rest of the map stays as it was.
    std::fprintf(stderr, "geoyolo: loop correction: the essential graph did not converge; only the loop's "
                         "keyframes were moved\n");
    poses = initial;
  }
  for (size_t k = 0; k < active.size(); ++k) {
    stats.max_keyframe_move_m = std::max(
        stats.max_keyframe_move_m, (poses[k].inverse().translation() - before[k].inverse().translation()).norm());
    active[k]->setPose(poses[k]);
  }

  // 4. Each point with the keyframe it moves with: the one that moved it in
  // step 1, else its reference keyframe (or any active one observing it).
  for (const map::MapPointPtr& mp : map.mapPoints()) {
    const map::KeyFrame* r = nullptr;
    const auto m = moved_by.find(mp.get());
    if (m != moved_by.end()) r = m->second;
    if (!r || !index.count(r)) {
      r = mp->referenceKeyFrame();
      if (!r || r->isBad() || !index.count(r)) {
        r = nullptr;
        for (const auto& [o, i] : mp->observations()) {
          if (!o->isBad() && index.count(o)) {
            r = o;
            break;
          }
        }
      }
    }
    if (!r) continue;
    const size_t k = index.at(r);
    const Eigen::Isometry3d delta = poses[k].inverse() * initial[k];
    if (delta.isApprox(Eigen::Isometry3d::Identity(), 1e-12)) continue;
    mp->setPosition(delta * mp->position());
    mp->updateNormalAndDepth(scales);
    ++stats.points_moved;
  }
  // The fusion changed associations beyond the group: every keyframe's
  // covisibility from its points again (a replica does the same on the
  // update that carries this correction, MapUpdatePacket::whole_map).
  refreshAllConnections(map);
  stats.applied = true;
  return stats;
}

int globalBundleAdjustmentAfterLoop(map::Map& map, const camera::PinholeCamera& cam,
                                    const features::ScaleInfo& scales, const optimization::LocalBaParams& params,
                                    int max_keyframes, bool with_factors, TimingLog* timing,
                                    const std::atomic<bool>* abort) {
  size_t active = 0;
  {
    std::lock_guard<std::mutex> lock(map.mutex());
    active = map.numActiveKeyFrames();
  }
  if (max_keyframes > 0 && active > static_cast<size_t>(max_keyframes)) {
    std::fprintf(stderr, "geoyolo: no global BA after the loop: %zu keyframes (loop.global_ba_max_keyframes %d)\n",
                 active, max_keyframes);
    return -1;
  }
  optimization::LocalBaParams p = params;
  p.time_reprojection_only = false;
  if (!with_factors) p.rigid_segments = p.epipolar = false;
  ScopedTimer t(timing, "loop.global_ba");
  const optimization::LocalBaStats stats = optimization::globalBundleAdjustment(map, cam, scales, p, abort);
  if (stats.aborted) return 0;
  if (timing) {
    timing->add("loop.global_ba_rigid_factors", stats.rigid_factors);
    timing->add("loop.global_ba_epipolar_factors", stats.epipolar_factors);
  }
  if (stats.rejected) {
    std::fprintf(stderr, "geoyolo: the global BA after a loop diverged (non-finite): its result was dropped\n");
    return 0;
  }
  if (timing && (stats.keyframes_followed > 0 || stats.points_followed > 0)) {
    timing->add("loop.global_ba_keyframes_followed", stats.keyframes_followed);
    timing->add("loop.global_ba_points_followed", stats.points_followed);
  }
  return stats.iterations;
}

GlobalBaThread::GlobalBaThread(map::Map& map, const camera::PinholeCamera& cam, const features::ScaleInfo& scales,
                               TimingLog* timing)
    : map_(map), cam_(cam), scales_(scales), timing_(timing) {}

GlobalBaThread::~GlobalBaThread() { stop(); }

void GlobalBaThread::start(const optimization::LocalBaParams& params, int max_keyframes, bool with_factors,
                           Done done) {
  stop();
  abort_ = false;
  thread_ = std::thread([this, params, max_keyframes, with_factors, done = std::move(done)] {
    const int iterations =
        globalBundleAdjustmentAfterLoop(map_, cam_, scales_, params, max_keyframes, with_factors, timing_, &abort_);
    if (abort_.load()) {
      if (timing_) timing_->add("loop.global_ba_aborted", 1.0);
    }
    if (done) done(abort_.load() ? 0 : iterations);
  });
}

void GlobalBaThread::stop() {
  abort_ = true;
  if (thread_.joinable()) thread_.join();
}

void GlobalBaThread::wait() {
  if (thread_.joinable()) thread_.join();
}

}  // namespace geoyolo::mapping
