// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/mapping/map_sync.h"

#include <algorithm>
#include <cstring>
#include <unordered_map>
#include <unordered_set>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::mapping {

std::vector<map::MapPointPtr> connectKeyFrame(const map::KeyFramePtr& kf, const features::ScaleInfo& scales) {
  std::vector<map::MapPointPtr> created;
  for (size_t i = 0; i < kf->mapPoints().size(); ++i) {
    const map::MapPointPtr& mp = kf->mapPoint(i);
    if (!mp || mp->isBad()) continue;
    if (!mp->isObservedBy(kf.get())) {
      mp->addObservation(kf.get(), i);
      mp->updateNormalAndDepth(scales);
      mp->computeDistinctiveDescriptor();
    } else {
      created.push_back(mp);  // made by tracking for this keyframe
    }
  }
  kf->updateConnections();
  return created;
}

namespace {

PointStatus statusOf(const map::MapPoint& mp) {
  PointStatus s;
  s.id = mp.id();
  s.visible = mp.visibleCount();
  s.found = mp.foundCount();
  s.moving_probability = mp.movingProbability();
  s.flags = static_cast<uint8_t>((mp.isExcludedByBelief() ? PointStatus::kExcluded : 0) |
                                 (mp.isProvisional() ? PointStatus::kProvisional : 0));
  return s;
}

// Checks a packet's arrays and pose (throwing geoyolo::Error prefixed by
// `what`) and makes its keyframe, in no map yet and without points.
map::KeyFramePtr keyFrameOfPacket(const KeyFramePacket& p, const camera::PinholeCamera& cam, const std::string& what) {
  const features::FeatureSet& in = p.features;
  const size_t n = in.keypoints.size();
  if (in.points.size() != n || in.depth.size() != n || p.point_ids.size() != n ||
      static_cast<size_t>(in.descriptors.rows) != n || (n > 0 && in.descriptors.cols != 32) ||
      in.instance.size() != n || in.excluded.size() != n) {
    throw Error(what + "keyframe " + std::to_string(p.id) + ": feature arrays of different lengths (" +
                std::to_string(n) + " keypoints)");
  }
  if (!p.T_cw.matrix().allFinite()) throw Error(what + "keyframe " + std::to_string(p.id) + ": pose is not finite");
  features::FeatureSet features = in;
  features.restoreDerived(cam);
  auto kf = std::make_shared<map::KeyFrame>(p.id, p.frame_id, p.stamp, std::move(features),
                                            std::vector<map::MapPointPtr>(n), p.T_cw);
  kf->objects = p.objects;
  if (p.anchor) kf->setAnchor();
  return kf;
}

PointState pointStateOf(const map::MapPoint& mp) {
  PointState ps;
  ps.id = mp.id();
  ps.reference_kf = mp.referenceKeyFrame() ? mp.referenceKeyFrame()->id() : 0;
  ps.position = mp.position();
  ps.normal = mp.normal();
  ps.min_distance = mp.rawMinDistance();
  ps.max_distance = mp.rawMaxDistance();
  std::memcpy(ps.descriptor.data(), mp.descriptor(), 32);
  return ps;
}

void applyStatus(const PointStatus& s, map::MapPoint& mp) {
  mp.setTrackingCounts(s.visible, s.found);
  mp.setMovingBelief(s.moving_probability, (s.flags & PointStatus::kExcluded) != 0);
  mp.setProvisional((s.flags & PointStatus::kProvisional) != 0);
}

}  // namespace

KeyFramePacket packKeyFrame(const map::KeyFrame& kf, const map::Map& map, uint64_t since_frame,
                            const std::vector<uint64_t>& also) {
  KeyFramePacket p;
  p.id = kf.id();
  p.frame_id = kf.frameId();
  p.stamp = kf.stamp();
  p.T_cw = kf.pose();
  p.anchor = kf.isAnchor();
  p.features = kf.features();
  p.objects = kf.objects;
  const size_t n = kf.mapPoints().size();
  p.point_ids.assign(n, -1);
  std::unordered_set<uint64_t> listed;
  auto addStatus = [&](const map::MapPoint& mp) {
    if (!mp.isBad() && listed.insert(mp.id()).second) p.statuses.push_back(statusOf(mp));
  };
  for (size_t i = 0; i < n; ++i) {
    const map::MapPointPtr& mp = kf.mapPoint(i);
    if (!mp || mp->isBad()) continue;
    p.point_ids[i] = static_cast<int64_t>(mp->id());
    const auto& obs = mp->observations();
    const auto it = obs.find(const_cast<map::KeyFrame*>(&kf));
    if (mp->firstKeyFrameId() == kf.id() && obs.size() == 1 && it != obs.end() && it->second == i) {
      p.new_points.push_back({mp->id(), static_cast<uint32_t>(i), mp->position()});
    }
    addStatus(*mp);
  }
  for (const map::MapPointPtr& mp : map.mapPoints()) {
    if (mp->track_reference_frame >= since_frame || mp->last_frame_seen >= since_frame) addStatus(*mp);
  }
  for (uint64_t id : also) {
    if (const map::KeyFramePtr k = map.keyframeById(id)) {
      for (const map::MapPointPtr& mp : k->mapPoints()) {
        if (mp) addStatus(*mp);
      }
    }
  }
  return p;
}

map::KeyFramePtr unpackKeyFrame(const KeyFramePacket& packet, map::Map& map, const camera::PinholeCamera& cam,
                                const features::ScaleInfo& scales,
                                const std::unordered_map<uint64_t, uint64_t>& replaced) {
  const map::KeyFramePtr kf = keyFrameOfPacket(packet, cam, "");
  const size_t n = packet.point_ids.size();
  if (map.keyframeById(packet.id)) throw Error("keyframe " + std::to_string(packet.id) + " arrived twice");
  std::unordered_set<uint32_t> new_features;
  for (const NewPoint& np : packet.new_points) {
    if (np.feature >= n || !np.position.allFinite() || map.mapPointById(np.id) || !new_features.insert(np.feature).second) {
      throw Error("keyframe " + std::to_string(packet.id) + ": bad new point " + std::to_string(np.id));
    }
  }
  for (const auto& s : packet.statuses) {
    if (const map::MapPointPtr mp = map.mapPointById(s.id)) applyStatus(s, *mp);
  }
  map.addKeyFrame(kf);
  std::unordered_map<uint64_t, size_t> status_of;
  for (size_t k = 0; k < packet.statuses.size(); ++k) status_of[packet.statuses[k].id] = k;
  for (const NewPoint& np : packet.new_points) {
    auto mp = std::make_shared<map::MapPoint>(np.id, np.position, kf.get());
    mp->addObservation(kf.get(), np.feature);
    kf->setMapPoint(np.feature, mp);
    mp->computeDistinctiveDescriptor();
    mp->updateNormalAndDepth(scales);
    const auto st = status_of.find(np.id);
    if (st != status_of.end()) applyStatus(packet.statuses[st->second], *mp);
    map.addMapPoint(mp);
  }
  std::unordered_set<const map::MapPoint*> used;
  for (size_t i = 0; i < n; ++i) {
    if (kf->mapPoint(i)) used.insert(kf->mapPoint(i).get());
  }
  for (size_t i = 0; i < n; ++i) {
    if (packet.point_ids[i] < 0 || kf->mapPoint(i)) continue;
    uint64_t id = static_cast<uint64_t>(packet.point_ids[i]);
    map::MapPointPtr mp = map.mapPointById(id);
    // Erased here since tracking matched it: follow the fusion chain.
    for (int hops = 0; !mp && hops < 8; ++hops) {
      const auto it = replaced.find(id);
      if (it == replaced.end() || it->second == 0) break;
      id = it->second;
      mp = map.mapPointById(id);
    }
    if (!mp || mp->isBad() || !used.insert(mp.get()).second) continue;
    kf->setMapPoint(i, mp);
  }
  return kf;
}

MapUpdatePacket collectMapUpdate(const map::Map& map, const map::KeyFrame& kf, std::vector<ErasedPoint> erased,
                                 std::unordered_set<uint64_t>& reported_bad, bool whole_map) {
  MapUpdatePacket u;
  u.keyframe_id = kf.id();
  u.whole_map = whole_map;
  u.erased_points = std::move(erased);
  const uint64_t tag = kf.id();
  std::unordered_set<const map::KeyFrame*> covisible(kf.covisibleOrdered().begin(), kf.covisibleOrdered().end());
  std::unordered_set<uint64_t> listed;
  for (map::KeyFrame* k : kf.covisibleOrdered()) u.connections.emplace_back(k->id(), kf.weight(k));
  for (const map::KeyFramePtr& k : map.allKeyFrames()) {
    u.poses.emplace_back(k->id(), k->isBad() ? k->poseThroughTree() : k->pose());
    if (k->isBad()) {
      if (reported_bad.insert(k->id()).second) u.culled_keyframes.push_back(k->id());
      continue;
    }
    const bool touched = whole_map || k.get() == &kf || covisible.count(k.get()) || k->ba_local_kf == tag ||
                         k->ba_fixed_kf == tag || k->fuse_target_kf == tag;
    if (!touched) continue;
    KeyFrameState s;
    s.id = k->id();
    s.point_ids.assign(k->mapPoints().size(), -1);
    for (size_t i = 0; i < k->mapPoints().size(); ++i) {
      const map::MapPointPtr& mp = k->mapPoint(i);
      if (!mp || mp->isBad()) continue;
      s.point_ids[i] = static_cast<int64_t>(mp->id());
      if (!listed.insert(mp->id()).second) continue;
      u.points.push_back(pointStateOf(*mp));
    }
    u.keyframes.push_back(std::move(s));
  }
  return u;
}

void refreshAllConnections(map::Map& map) {
  for (const map::KeyFramePtr& kf : map.allKeyFrames()) {
    if (!kf->isBad()) kf->updateConnections();
  }
}

MapSnapshot takeMapSnapshot(const map::Map& map) {
  MapSnapshot snap;
  snap.keyframes.reserve(map.allKeyFrames().size());
  for (const map::KeyFramePtr& kf : map.allKeyFrames()) {
    KeyFramePacket p;
    p.id = kf->id();
    p.frame_id = kf->frameId();
    p.stamp = kf->stamp();
    p.T_cw = kf->pose();
    p.anchor = kf->isAnchor();
    p.features = kf->features();
    p.objects = kf->objects;
    p.point_ids.assign(kf->mapPoints().size(), -1);
    MapSnapshot::Graph g;
    g.parent = kf->parent() ? kf->parent()->id() : 0;
    g.culled = kf->isBad();
    g.T_cp = kf->poseToParent();
    if (!kf->isBad()) {
      for (size_t i = 0; i < kf->mapPoints().size(); ++i) {
        const map::MapPointPtr& mp = kf->mapPoint(i);
        if (mp && !mp->isBad()) p.point_ids[i] = static_cast<int64_t>(mp->id());
      }
      for (map::KeyFrame* k : kf->covisibleOrdered()) g.connections.emplace_back(k->id(), kf->weight(k));
    }
    snap.keyframes.push_back(std::move(p));
    snap.graph.push_back(std::move(g));
  }
  for (const map::MapPointPtr& mp : map.mapPoints()) {
    if (mp->isBad()) continue;
    snap.points.push_back(pointStateOf(*mp));
    snap.statuses.push_back(statusOf(*mp));
    snap.first_keyframes.push_back(mp->firstKeyFrameId());
  }
  return snap;
}

void loadMapSnapshot(const MapSnapshot& snap, map::Map& map, const camera::PinholeCamera& cam) {
  if (!map.allKeyFrames().empty() || !map.mapPoints().empty()) throw Error("map snapshot: the map is not empty");
  const size_t nk = snap.keyframes.size(), np = snap.points.size();
  if (snap.graph.size() != nk || snap.statuses.size() != np || snap.first_keyframes.size() != np) {
    throw Error("map snapshot: " + std::to_string(nk) + " keyframes with " + std::to_string(snap.graph.size()) +
                " graph entries, " + std::to_string(np) + " points with " + std::to_string(snap.statuses.size()) +
                " statuses and " + std::to_string(snap.first_keyframes.size()) + " first keyframes");
  }
  uint64_t last = 0;
  for (const KeyFramePacket& p : snap.keyframes) {
    if (p.id <= last) throw Error("map snapshot: keyframe " + std::to_string(p.id) + " out of order");
    last = p.id;
    map.addKeyFrame(keyFrameOfPacket(p, cam, "map snapshot: "));
  }
  auto keyframe = [&](uint64_t id, const char* what) -> map::KeyFrame* {
    if (id == 0) return nullptr;
    const map::KeyFramePtr k = map.keyframeById(id);
    if (!k) throw Error(std::string("map snapshot: ") + what + " names keyframe " + std::to_string(id) + ", not in it");
    return k.get();
  };
  for (size_t k = 0; k < np; ++k) {
    const PointState& s = snap.points[k];
    if (!s.position.allFinite() || map.mapPointById(s.id)) throw Error("map snapshot: bad point " + std::to_string(s.id));
    auto mp = std::make_shared<map::MapPoint>(s.id, s.position, keyframe(snap.first_keyframes[k], "a point"));
    mp->setReferenceKeyFrame(keyframe(s.reference_kf, "a point"));
    mp->setNormalAndRange(s.normal, s.min_distance, s.max_distance);
    mp->setDescriptor(s.descriptor.data());
    applyStatus(snap.statuses[k], *mp);
    map.addMapPoint(mp);
  }
  for (size_t k = 0; k < nk; ++k) {
    const KeyFramePacket& p = snap.keyframes[k];
    const MapSnapshot::Graph& g = snap.graph[k];
    const map::KeyFramePtr kf = map.keyframeById(p.id);
    for (size_t i = 0; i < p.point_ids.size(); ++i) {
      if (p.point_ids[i] < 0) continue;
      const map::MapPointPtr mp = map.mapPointById(static_cast<uint64_t>(p.point_ids[i]));
      if (!mp || g.culled) throw Error("map snapshot: keyframe " + std::to_string(p.id) + " names point " +
                                       std::to_string(p.point_ids[i]) + (g.culled ? " though culled" : ", not in it"));
      if (mp->isObservedBy(kf.get())) throw Error("map snapshot: point " + std::to_string(mp->id()) + " twice in keyframe " + std::to_string(p.id));
      kf->setMapPoint(i, mp);
      mp->addObservation(kf.get(), i);
    }
    std::vector<std::pair<map::KeyFrame*, int>> edges;
    for (const auto& [id, w] : g.connections) edges.emplace_back(keyframe(id, "a covisibility edge"), w);
    if (!g.T_cp.matrix().allFinite()) throw Error("map snapshot: keyframe " + std::to_string(p.id) + ": pose to parent is not finite");
    kf->restoreGraph(std::move(edges), keyframe(g.parent, "a parent"), g.culled, g.T_cp);
  }
}

size_t applyMapUpdate(const MapUpdatePacket& update, map::Map& map) {
  for (const auto& [id, T_cw] : update.poses) {
    const map::KeyFramePtr kf = map.keyframeById(id);
    if (kf && !kf->isBad() && T_cw.matrix().allFinite()) kf->setPose(T_cw);
  }
  // Points named by the touched keyframes: created when new here (before
  // the erased points, whose survivors may be new), geometry from local
  // mapping. Descriptors and reference keyframes are set last: fusions and
  // rewired associations below recompute or move them.
  for (const PointState& s : update.points) {
    if (!s.position.allFinite()) continue;
    map::MapPointPtr mp = map.mapPointById(s.id);
    if (mp && mp->isBad()) {
      map.eraseMapPoint(mp);  // lost here, alive in local mapping: take its state afresh
      mp.reset();
    }
    if (!mp) {
      const map::KeyFramePtr ref = map.keyframeById(s.reference_kf);
      mp = std::make_shared<map::MapPoint>(s.id, s.position, ref && !ref->isBad() ? ref.get() : nullptr);
      map.addMapPoint(mp);
    }
    mp->setPosition(s.position);
    mp->setNormalAndRange(s.normal, s.min_distance, s.max_distance);
  }
  // Chains (p into q, q into r, in one step) end at the survivor.
  std::unordered_map<uint64_t, uint64_t> into;
  for (const ErasedPoint& e : update.erased_points) into[e.id] = e.replacement;
  auto survivor = [&](uint64_t id) -> map::MapPointPtr {
    for (int hops = 0; id != 0 && hops < 16; ++hops) {
      const auto it = into.find(id);
      if (it == into.end()) {
        const map::MapPointPtr mp = map.mapPointById(id);
        return mp && !mp->isBad() ? mp : nullptr;
      }
      id = it->second;
    }
    return nullptr;
  };
  // A point erased here recorded its counters when it was erased, those of
  // the points fused into it before included. Known points are fused
  // straight into the final survivor below (with their own counters), so a
  // point never seen here passes on only its own share.
  std::unordered_map<uint64_t, std::pair<int, int>> absorbed;
  for (const ErasedPoint& e : update.erased_points) {
    if (!e.replacement) continue;
    auto& a = absorbed[e.replacement];
    a.first += e.visible, a.second += e.found;
  }
  for (const ErasedPoint& e : update.erased_points) {
    const map::MapPointPtr mp = map.mapPointById(e.id);
    const map::MapPointPtr rep = e.replacement ? survivor(e.replacement) : nullptr;
    if (!mp) {
      // Made and erased within one step of local mapping: never seen here.
      if (rep) {
        const auto it = absorbed.find(e.id);
        const int v = e.visible - (it == absorbed.end() ? 0 : it->second.first);
        const int f = e.found - (it == absorbed.end() ? 0 : it->second.second);
        rep->setTrackingCounts(rep->visibleCount() + std::max(v, 0), rep->foundCount() + std::max(f, 0));
      }
      continue;
    }
    if (rep) {
      mp->replaceWith(rep, mp);
    } else {
      mp->setBad();
    }
    map.eraseMapPoint(mp);
  }
  std::vector<map::KeyFramePtr> touched;
  for (const KeyFrameState& s : update.keyframes) {
    const map::KeyFramePtr kf = map.keyframeById(s.id);
    if (!kf || kf->isBad() || s.point_ids.size() != kf->mapPoints().size()) continue;
    for (size_t i = 0; i < s.point_ids.size(); ++i) {
      const map::MapPointPtr cur = kf->mapPoint(i);
      if (cur && s.point_ids[i] >= 0 && cur->id() == static_cast<uint64_t>(s.point_ids[i])) continue;
      if (cur) {
        kf->eraseMapPoint(i);
        cur->eraseObservation(kf.get(), false);
      }
      if (s.point_ids[i] < 0) continue;
      const map::MapPointPtr mp = map.mapPointById(static_cast<uint64_t>(s.point_ids[i]));
      if (!mp || mp->isBad()) continue;
      const auto it = mp->observations().find(kf.get());
      if (it != mp->observations().end() && it->second != i && kf->mapPoint(it->second) == mp) {
        kf->eraseMapPoint(it->second);  // local mapping moved it to another feature
      }
      kf->setMapPoint(i, mp);
      mp->addObservation(kf.get(), i);
    }
    touched.push_back(kf);
  }
  // Local mapping's descriptor and reference keyframe hold: a fusion above
  // recomputed the survivor's descriptor, rewiring may have moved a reference.
  for (const PointState& s : update.points) {
    const map::MapPointPtr mp = map.mapPointById(s.id);
    if (!mp || mp->isBad()) continue;
    mp->setDescriptor(s.descriptor.data());
    const map::KeyFramePtr ref = map.keyframeById(s.reference_kf);
    if (ref && !ref->isBad()) mp->setReferenceKeyFrame(ref.get());
  }
  // Local mapping re-weighs the covisibility of the keyframe it processed
  // only (its insertion and fusion; culling drops edges): the same here, so
  // that both replicas choose the same local maps.
  if (const map::KeyFramePtr kf = map.keyframeById(update.keyframe_id); kf && !kf->isBad()) {
    std::vector<std::pair<map::KeyFrame*, int>> edges;
    for (const auto& [id, w] : update.connections) {
      const map::KeyFramePtr k = map.keyframeById(id);
      if (k && !k->isBad() && k != kf) edges.emplace_back(k.get(), w);
    }
    kf->setConnections(std::move(edges));
  }
  for (uint64_t id : update.culled_keyframes) {
    if (const map::KeyFramePtr kf = map.keyframeById(id)) kf->setBad();
  }
  std::vector<map::MapPointPtr> bad;
  for (const map::MapPointPtr& mp : map.mapPoints()) {
    if (mp->isBad()) bad.push_back(mp);
  }
  for (const map::MapPointPtr& mp : bad) map.eraseMapPoint(mp);
  if (update.whole_map) refreshAllConnections(map);  // as correctLoop did on local mapping's replica
  return touched.size();
}

}  // namespace geoyolo::mapping

namespace geoyolo::mapping {

namespace {

std::string pointDifference(const map::MapPoint& a, const map::MapPoint& b, uint64_t up_to, bool counters) {
  const std::string id = "point " + std::to_string(a.id()) + ": ";
  if (a.position() != b.position()) return id + "position";
  if (std::memcmp(a.descriptor(), b.descriptor(), 32) != 0) return id + "descriptor";
  if (a.normal() != b.normal()) return id + "normal";
  if (a.rawMinDistance() != b.rawMinDistance() || a.rawMaxDistance() != b.rawMaxDistance()) return id + "range";
  if (counters && (a.visibleCount() != b.visibleCount() || a.foundCount() != b.foundCount())) {
    return id + "counters " + std::to_string(a.visibleCount()) + "/" + std::to_string(a.foundCount()) + " vs " +
           std::to_string(b.visibleCount()) + "/" + std::to_string(b.foundCount());
  }
  if (a.movingProbability() != b.movingProbability() || a.isExcluded() != b.isExcluded()) {
    return id + "belief " + std::to_string(a.movingProbability()) + (a.isExcluded() ? " excluded" : "") +
           (a.isProvisional() ? " provisional" : "") + " vs " + std::to_string(b.movingProbability()) +
           (b.isExcluded() ? " excluded" : "") + (b.isProvisional() ? " provisional" : "");
  }
  std::vector<std::pair<uint64_t, size_t>> oa, ob;
  for (const auto& [kf, i] : a.observations())
    if (kf->id() <= up_to) oa.emplace_back(kf->id(), i);
  for (const auto& [kf, i] : b.observations())
    if (kf->id() <= up_to) ob.emplace_back(kf->id(), i);
  if (oa != ob) return id + "observations";
  const uint64_t ra = a.referenceKeyFrame() ? a.referenceKeyFrame()->id() : 0;
  const uint64_t rb = b.referenceKeyFrame() ? b.referenceKeyFrame()->id() : 0;
  if (ra != rb) return id + "reference keyframe " + std::to_string(ra) + " vs " + std::to_string(rb);
  return "";
}

}  // namespace

std::string replicaDifference(const map::Map& a, const map::Map& b, uint64_t up_to, bool counters) {
  for (const map::KeyFramePtr& ka : a.allKeyFrames()) {
    if (ka->id() > up_to) continue;
    const map::KeyFramePtr kb = b.keyframeById(ka->id());
    const std::string id = "keyframe " + std::to_string(ka->id()) + ": ";
    if (!kb) return id + "missing";
    if (ka->isBad() != kb->isBad()) return id + "culled in one only";
    if (ka->isBad()) continue;
    if (!ka->pose().isApprox(kb->pose(), 0) && ka->pose().matrix() != kb->pose().matrix()) return id + "pose";
    for (size_t i = 0; i < ka->mapPoints().size(); ++i) {
      const map::MapPointPtr& pa = ka->mapPoint(i);
      const map::MapPointPtr& pb = kb->mapPoint(i);
      const bool ga = pa && !pa->isBad(), gb = pb && !pb->isBad();
      if (ga != gb || (ga && pa->id() != pb->id())) {
        return id + "feature " + std::to_string(i) + " -> " + (ga ? std::to_string(pa->id()) : "none") + " vs " +
               (gb ? std::to_string(pb->id()) : "none");
      }
    }
    const uint64_t pa = ka->parent() ? ka->parent()->id() : 0, pb = kb->parent() ? kb->parent()->id() : 0;
    if (pa != pb) return id + "parent " + std::to_string(pa) + " vs " + std::to_string(pb);
    std::vector<std::pair<uint64_t, int>> ca, cb;
    for (map::KeyFrame* k : ka->covisibleOrdered())
      if (k->id() <= up_to) ca.emplace_back(k->id(), ka->weight(k));
    for (map::KeyFrame* k : kb->covisibleOrdered())
      if (k->id() <= up_to) cb.emplace_back(k->id(), kb->weight(k));
    if (ca != cb) {
      std::string d = id + "covisibility";
      for (const auto& [k, w] : ca) d += " " + std::to_string(k) + ":" + std::to_string(w);
      d += " vs";
      for (const auto& [k, w] : cb) d += " " + std::to_string(k) + ":" + std::to_string(w);
      return d;
    }
  }
  for (const map::MapPointPtr& pa : a.mapPoints()) {
    if (pa->isBad()) continue;
    bool seen = false;
    for (const auto& [kf, i] : pa->observations()) seen = seen || kf->id() <= up_to;
    if (!seen) continue;
    const map::MapPointPtr pb = b.mapPointById(pa->id());
    if (!pb || pb->isBad()) return "point " + std::to_string(pa->id()) + ": missing in the second";
    const std::string d = pointDifference(*pa, *pb, up_to, counters);
    if (!d.empty()) return d;
  }
  for (const map::MapPointPtr& pb : b.mapPoints()) {
    if (!pb->isBad() && !a.mapPointById(pb->id())) return "point " + std::to_string(pb->id()) + ": missing in the first";
  }
  return "";
}

}  // namespace geoyolo::mapping
