// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/optimization/local_bundle_adjustment.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <unordered_map>
#include <unordered_set>

#include <Eigen/Geometry>

#include "geoyolo_slam/camera/depth_noise.h"
#include "geoyolo_slam/optimization/ba_terms.h"
#include "geoyolo_slam/optimization/reprojection_error.h"

namespace geoyolo::optimization {

namespace {

constexpr double kChi2Stereo = 7.815;
constexpr double kChi2Mono = 5.991;
constexpr double kChi2Segment = 12.592;  // 6 dof, 95 %
constexpr double kChi2Epipolar = 3.841;  // 1 dof
constexpr double kChi2SegmentAgreement = 16.27;  // 3 dof, 99.9 %
constexpr double kChi2DepthAgreement = 10.83;    // 1 dof, 99.9 %
constexpr size_t kMaxDenseSchurPoses = 60;
constexpr size_t kMaxLinkedFixedKeyFrames = 10;

// A rigid-segment factor: the slots of its two keyframes and two points.
struct BaSegment {
  size_t kf_slot[2], point_slot[2];
  SegmentMeasurement m[2];
  ceres::ResidualBlockId block = nullptr;
};

// An epipolar factor between two keyframe slots.
struct BaEpipolar {
  size_t kf_slot[2];
  Eigen::Vector2d x[2];
  double sqrt_info;
  ceres::ResidualBlockId block = nullptr;
};

struct BaObservation {
  size_t kf_slot, point_slot, feature_index;
  Observation obs;
  bool stereo;
  ceres::ResidualBlockId block = nullptr;
};

Eigen::Vector3d cameraPoint(const double* pose, const double* point) {
  return Eigen::Map<const RowMajor3>(pose) * Eigen::Map<const Eigen::Vector3d>(point) +
         Eigen::Map<const Eigen::Vector3d>(pose + 9);
}

// Reprojection residual over (pose, point) with analytic Jacobians.
class ReprojectionCost final : public ceres::CostFunction {
 public:
  explicit ReprojectionCost(const Observation& o) : obs_(o) {
    set_num_residuals(o.stereo() ? 3 : 2);
    mutable_parameter_block_sizes()->push_back(kPoseSize);
    mutable_parameter_block_sizes()->push_back(3);
  }
  bool Evaluate(double const* const* params, double* r, double** jacobians) const override {
    const Eigen::Vector3d pc = cameraPoint(params[0], params[1]);
    const bool in_front = obs_.residual(pc, r);
    if (!jacobians) return true;
    const int n = num_residuals();
    using PoseJ = Eigen::Matrix<double, Eigen::Dynamic, kPoseSize, Eigen::RowMajor>;
    using PointJ = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
    if (!in_front) {  // a constant residual
      if (jacobians[0]) Eigen::Map<PoseJ>(jacobians[0], n, kPoseSize).setZero();
      if (jacobians[1]) Eigen::Map<PointJ>(jacobians[1], n, 3).setZero();
      return true;
    }
    const Eigen::Matrix3d Jproj = obs_.sqrt_info * projectionJacobian(pc, obs_.fx, obs_.fy, obs_.bf, obs_.stereo());
    if (jacobians[0]) {
      Eigen::Map<PoseJ> J(jacobians[0], n, kPoseSize);
      J.leftCols<6>() = (Jproj * leftPerturbationJacobian(pc)).topRows(n);
      J.rightCols<6>().setZero();
    }
    if (jacobians[1]) {
      Eigen::Map<PointJ> J(jacobians[1], n, 3);
      J = (Jproj * Eigen::Map<const RowMajor3>(params[0])).topRows(n);
    }
    return true;
  }

 private:
  Observation obs_;
};

double observationChi2(const BaObservation& o, const double* pose, const double* point) {
  double r[3] = {0, 0, 0};
  o.obs.residual(cameraPoint(pose, point), r);
  return r[0] * r[0] + r[1] * r[1] + (o.stereo ? r[2] * r[2] : 0.0);
}

// Squared whitened residual of a block, without its loss.
double blockChi2(const ceres::Problem& problem, ceres::ResidualBlockId block) {
  double r[6] = {0, 0, 0, 0, 0, 0};
  double cost = 0;
  problem.EvaluateResidualBlock(block, /*apply_loss_function=*/false, &cost, r, nullptr);
  return 2 * cost;
}

// Rigid segments (DESIGN.md 7, e_s): for each object followed across the
// window's keyframes (track id) and judged static in two consecutive ones,
// up to rigid_pairs_per_object segments between points that both keyframes
// observe with a depth. Far depths count too, with their noise sigma(z):
// beyond close_depth the reprojection term treats an observation as
// monocular and leaves its depth out, the segment keeps it. An object whose
// newest state in the window is not static gives no factor: one that starts
// moving drops them at once.
void gatherSegments(const std::vector<map::KeyFrame*>& keyframes,
                    const std::unordered_map<map::KeyFrame*, size_t>& slot,
                    const std::vector<map::MapPointPtr>& points, const camera::PinholeCamera& cam,
                    const features::ScaleInfo& scales, const LocalBaParams& params, std::vector<BaSegment>& out,
                    std::vector<char>& centre_point) {
  centre_point.assign(points.size(), 0);
  struct Shared {  // a point of the object and its two measurements
    size_t point;
    Eigen::Vector3d pa, pb;
    double sa2, sb2;
  };
  struct Sighting {
    map::KeyFrame* kf;
    uint16_t label;
    map::MotionState state;
  };
  std::map<int, std::vector<Sighting>> tracks;  // by track id: ordered, deterministic
  for (map::KeyFrame* k : keyframes) {
    for (const map::TrackedObject& o : k->objects) {
      if (o.track_id < 0 || o.label == 0) continue;
      if (o.group == kPriorDynamicGroup && !params.rigid_prior_dynamic) continue;
      tracks[o.track_id].push_back({k, o.label, o.state});
    }
  }
  std::unordered_map<const map::MapPoint*, size_t> point_slot;
  for (size_t p = 0; p < points.size(); ++p) point_slot[points[p].get()] = p;
  // A feature's camera-frame point and its noise, when it has a depth that
  // agrees with its map point's within the depth noise (kChi2DepthAgreement
  // in sigma(z)). A corner on an object's outline takes the depth of what
  // lies behind it: the map point, matched from several keyframes, is on
  // the object, the depth 25-35 % farther, and such a segment only slows
  // the solve until the outlier rule drops it (walking_xyz: 8 iterations a
  // BA instead of 5). A segment's depths then refine points within their
  // noise, and the rotation; a point off by more is left to reprojection.
  auto measured = [&](const map::KeyFrame& k, size_t idx, const map::MapPoint& mp, Eigen::Vector3d& pc,
                      double& sigma2) {
    const auto& f = k.features();
    if (!f.hasDepth(idx) || (!f.excluded.empty() && f.excluded[idx])) return false;
    const double z = f.depth[idx];
    const double z_map = (k.pose() * mp.position()).z();
    const double sz = camera::depthSigma(z);
    if ((z - z_map) * (z - z_map) > kChi2DepthAgreement * sz * sz) return false;
    pc = cam.backProject(f.points[idx].x, f.points[idx].y, z);
    const double lateral = z * std::sqrt(scales.sigma2[static_cast<size_t>(f.keypoints[idx].octave)]) / cam.fx();
    sigma2 = camera::depthSigma(z) * camera::depthSigma(z) + 2 * lateral * lateral;
    return true;
  };
  const size_t per_object = static_cast<size_t>(std::max(0, params.rigid_pairs_per_object));
  for (auto& [track, sightings] : tracks) {
    std::sort(sightings.begin(), sightings.end(),
              [](const Sighting& a, const Sighting& b) { return a.kf->id() < b.kf->id(); });
    if (sightings.back().state != map::MotionState::kStatic) continue;
    struct KeyFramePair {
      map::KeyFrame *a, *b;
      std::vector<Shared> shared;
    };
    std::vector<KeyFramePair> pairs;
    std::unordered_map<size_t, int> shared_count;
    for (size_t s = 0; s + 1 < sightings.size(); ++s) {
      const Sighting& a = sightings[s];
      const Sighting& b = sightings[s + 1];
      if (a.state != map::MotionState::kStatic || b.state != map::MotionState::kStatic) continue;
      // The object's points seen with depth in both keyframes.
      std::vector<Shared> shared;
      const auto& fa = a.kf->features();
      for (size_t i = 0; i < a.kf->mapPoints().size(); ++i) {
        const map::MapPointPtr& mp = a.kf->mapPoint(i);
        if (!mp || fa.instance.empty() || fa.instance[i] != a.label) continue;
        const auto ps = point_slot.find(mp.get());
        if (ps == point_slot.end()) continue;
        const auto ob = mp->observations().find(b.kf);
        if (ob == mp->observations().end()) continue;
        const auto& fb = b.kf->features();
        if (fb.instance.empty() || fb.instance[ob->second] != b.label) continue;
        Shared sh{ps->second, {}, {}, 0, 0};
        if (!measured(*a.kf, i, *mp, sh.pa, sh.sa2) || !measured(*b.kf, ob->second, *mp, sh.pb, sh.sb2)) continue;
        shared.push_back(sh);
      }
      if (shared.size() < 2) continue;
      for (const Shared& sh : shared) ++shared_count[sh.point];
      pairs.push_back({a.kf, b.kf, std::move(shared)});
    }
    // A star per keyframe pair: the centre is the point most keyframe pairs
    // share (ties: the first feature), the leaves up to
    // rigid_pairs_per_object others spread over the feature order. Each
    // segment fixes the vector from the centre to a leaf, so a star holds its
    // points in one rigid shape; and with the centres kept out of the Schur
    // elimination every factor has at most one eliminated point.
    for (auto& pair : pairs) {
      // In the first keyframe's feature order (as built): the same in every
      // replica, where point ids are not (the shared map numbers tracking's
      // temporary points too).
      std::vector<Shared>& shared = pair.shared;
      size_t c = 0;
      for (size_t i = 1; i < shared.size(); ++i) {
        if (shared_count[shared[i].point] > shared_count[shared[c].point]) c = i;
      }
      const Shared centre = shared[c];
      shared.erase(shared.begin() + static_cast<std::ptrdiff_t>(c));
      const size_t picks = std::min(shared.size(), per_object);
      for (size_t k = 0; k < picks; ++k) {
        if (out.size() >= static_cast<size_t>(params.max_rigid_factors)) return;
        const Shared& leaf = shared[picks == 1 ? 0 : k * (shared.size() - 1) / (picks - 1)];
        if ((leaf.pa - centre.pa).norm() < params.rigid_min_separation_m) continue;
        // The two keyframes must measure one segment: in the world frame
        // (their current poses) the vectors agree within their noise, or a
        // point is matched to another one in one of them. Such a factor
        // only slows the solve until the outlier rule drops it.
        const double s2 = leaf.sa2 + centre.sa2 + leaf.sb2 + centre.sb2;
        const Eigen::Vector3d wa = pair.a->pose().linear().transpose() * (leaf.pa - centre.pa);
        const Eigen::Vector3d wb = pair.b->pose().linear().transpose() * (leaf.pb - centre.pb);
        if ((wa - wb).squaredNorm() / s2 > kChi2SegmentAgreement) continue;
        BaSegment sg;
        sg.kf_slot[0] = slot.at(pair.a);
        sg.kf_slot[1] = slot.at(pair.b);
        sg.point_slot[0] = leaf.point;
        sg.point_slot[1] = centre.point;
        sg.m[0] = {leaf.pa - centre.pa, std::sqrt(leaf.sa2 + centre.sa2)};
        sg.m[1] = {leaf.pb - centre.pb, std::sqrt(leaf.sb2 + centre.sb2)};
        out.push_back(sg);
        centre_point[centre.point] = 1;
      }
    }
  }
}

// Epipolar factors (DESIGN.md 7, e_d): the links local mapping left on the
// window's free keyframes, to keyframes in the window, where neither
// feature has a map point by now (one that has is in the problem already).
void gatherEpipolar(const std::vector<map::KeyFrame*>& keyframes, size_t n_local,
                    const std::unordered_map<map::KeyFrame*, size_t>& slot, const map::Map& map,
                    const camera::PinholeCamera& cam, const features::ScaleInfo& scales,
                    const LocalBaParams& params, std::vector<BaEpipolar>& out) {
  auto normalized = [&](const cv::Point2f& p) {
    return Eigen::Vector2d((p.x - cam.cx()) / cam.fx(), (p.y - cam.cy()) / cam.fy());
  };
  auto usable = [](const map::KeyFrame& k, size_t i) {
    const auto& f = k.features();
    const map::MapPointPtr& mp = k.mapPoint(i);
    return (!mp || mp->isBad()) && (f.excluded.empty() || !f.excluded[i]);
  };
  for (size_t s = 0; s < n_local; ++s) {
    map::KeyFrame* k = keyframes[s];
    for (const map::EpipolarLink& link : k->epipolar_links) {
      if (out.size() >= static_cast<size_t>(params.max_epipolar_factors)) return;
      const map::KeyFramePtr other = map.keyframeById(link.other_kf);
      if (!other || other->isBad()) continue;
      const auto it = slot.find(other.get());
      if (it == slot.end()) continue;
      if (link.index >= k->mapPoints().size() || link.other_index >= other->mapPoints().size()) continue;
      if (!usable(*k, link.index) || !usable(*other, link.other_index)) continue;
      const auto& f1 = other->features();
      const auto& f2 = k->features();
      const double sigma2 = 0.5 * (scales.sigma2[static_cast<size_t>(f1.keypoints[link.other_index].octave)] +
                                   scales.sigma2[static_cast<size_t>(f2.keypoints[link.index].octave)]);
      BaEpipolar ep;
      ep.kf_slot[0] = it->second;
      ep.kf_slot[1] = s;
      ep.x[0] = normalized(f1.points[link.other_index]);
      ep.x[1] = normalized(f2.points[link.index]);
      ep.sqrt_info = 1.0 / std::sqrt(sigma2);
      out.push_back(ep);
    }
  }
}

// What one solve works on: keyframes (free ones first, then fixed), the
// points they see, and the factors between them.
struct BaProblem {
  std::vector<map::KeyFrame*> keyframes;
  std::vector<char> fixed;
  std::vector<map::MapPointPtr> points;
  std::vector<PoseParams> pose_params;
  std::vector<std::array<double, 3>> point_params;
  std::vector<BaObservation> observations;
  std::vector<BaSegment> segments;
  std::vector<char> centre_point;  // segment centres: not eliminated
  std::vector<BaEpipolar> epipolar;
  // A global BA that may run beside local mapping: the map's newest
  // keyframe and its points when gathered, so that what is made while it
  // solves follows the correction (follow_new).
  bool follow_new = false;
  uint64_t newest_keyframe = 0;
  std::unordered_set<uint64_t> gathered_points;
  const std::atomic<bool>* abort = nullptr;
};

// Stops a solve once `abort` is set.
class AbortCallback final : public ceres::IterationCallback {
 public:
  explicit AbortCallback(const std::atomic<bool>* abort) : abort_(abort) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    return abort_ && abort_->load() ? ceres::SOLVER_ABORT : ceres::SOLVER_CONTINUE;
  }

 private:
  const std::atomic<bool>* abort_;
};

// Keyframes made after the gathering take their spanning-tree parent's
// correction (the nearest ancestor with one), points made after it their
// reference keyframe's. `moved`: keyframe -> (pose before, after).
void followCorrection(const BaProblem& b, map::Map& map, const features::ScaleInfo& scales,
                      std::unordered_map<const map::KeyFrame*, std::pair<Eigen::Isometry3d, Eigen::Isometry3d>>& moved,
                      LocalBaStats& stats) {
  for (const map::KeyFramePtr& k : map.keyframes()) {  // creation order: parents first
    if (k->id() <= b.newest_keyframe || moved.count(k.get())) continue;
    const map::KeyFrame* a = k->parent();
    while (a && !moved.count(a)) a = a->parent();
    if (!a) continue;
    const auto& [a_before, a_after] = moved.at(a);
    const Eigen::Isometry3d before = k->pose();
    const Eigen::Isometry3d after = before * a_before.inverse() * a_after;
    k->setPose(after);
    moved[k.get()] = {before, after};
    ++stats.keyframes_followed;
  }
  for (const map::MapPointPtr& mp : map.mapPoints()) {
    if (mp->isBad() || b.gathered_points.count(mp->id())) continue;
    const auto it = moved.find(mp->referenceKeyFrame());
    if (it == moved.end()) continue;
    const auto& [before, after] = it->second;
    mp->setPosition(after.inverse() * (before * mp->position()));
    mp->updateNormalAndDepth(scales);
    ++stats.points_followed;
  }
}

// The points' parameters and every observation of them by a keyframe of the
// problem (`slot`: keyframe -> index).
void gatherObservations(BaProblem& b, const std::unordered_map<map::KeyFrame*, size_t>& slot,
                        const camera::PinholeCamera& cam, const features::ScaleInfo& scales) {
  b.point_params.resize(b.points.size());
  for (size_t p = 0; p < b.points.size(); ++p) {
    const Eigen::Vector3d& x = b.points[p]->position();
    b.point_params[p] = {x.x(), x.y(), x.z()};
    for (const auto& [k, idx] : b.points[p]->observations()) {
      const auto it = slot.find(k);
      if (it == slot.end()) continue;
      const auto& f = k->features();
      const bool stereo = f.u_right[idx] > 0;
      const double info = scales.inv_sigma2[static_cast<size_t>(f.keypoints[idx].octave)];
      b.observations.push_back({it->second, p, idx,
                                Observation{f.points[idx].x, f.points[idx].y, stereo ? f.u_right[idx] : -1.0,
                                            std::sqrt(info), cam.fx(), cam.fy(), cam.cx(), cam.cy(), cam.bf()},
                                stereo});
    }
  }
}

// Solves b; writes the result back into the map unless `write_back` is
// false. `solve_ms`, when given, receives the time up to the write-back.
LocalBaStats solveAndWriteBack(BaProblem& b, map::Map& map, const camera::PinholeCamera& cam,
                               const features::ScaleInfo& scales, const LocalBaParams& params, LocalBaStats stats,
                               bool write_back = true, double* solve_ms = nullptr);

double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// kf's window into b (local keyframes first, then fixed), under the map's
// lock; `tag` marks the keyframes and points taken (unique per gathering).
void gatherLocalWindow(const map::KeyFramePtr& kf, map::Map& map, const camera::PinholeCamera& cam,
                       const features::ScaleInfo& scales, const LocalBaParams& params, uint64_t tag, BaProblem& b,
                       LocalBaStats& stats) {
  auto& keyframes = b.keyframes;
  auto& fixed = b.fixed;
  auto& points = b.points;
  auto& pose_params = b.pose_params;
  {
    std::unordered_map<map::KeyFrame*, size_t> slot;
    auto addKeyFrame = [&](map::KeyFrame* k, bool is_fixed) {
      slot[k] = keyframes.size();
      keyframes.push_back(k);
      fixed.push_back(is_fixed || k->isAnchor());
      pose_params.push_back(toPoseParams(k->pose()));
    };
    kf->ba_local_kf = tag;
    addKeyFrame(kf.get(), false);
    const size_t max_local = params.max_local_keyframes > 0 ? static_cast<size_t>(params.max_local_keyframes)
                                                             : std::numeric_limits<size_t>::max();
    for (map::KeyFrame* k : kf->covisibleOrdered()) {  // strongest covisibility first
      if (keyframes.size() >= max_local) break;
      if (k->isBad() || k->ba_local_kf == tag) continue;
      k->ba_local_kf = tag;
      addKeyFrame(k, false);
    }
    const size_t n_local = keyframes.size();
    for (size_t i = 0; i < n_local; ++i) {
      for (const map::MapPointPtr& mp : keyframes[i]->mapPoints()) {
        if (!mp || mp->isBad() || mp->isExcluded() || mp->ba_local_kf == tag) continue;
        mp->ba_local_kf = tag;
        points.push_back(mp);
      }
    }
    // Fixed keyframes: those seeing the window's points, most observations
    // first (ties by id: the same problem in every run).
    std::unordered_map<map::KeyFrame*, int> outside;
    for (const map::MapPointPtr& mp : points) {
      for (const auto& [k, idx] : mp->observations()) {
        if (!k->isBad() && k->ba_local_kf != tag) ++outside[k];
      }
    }
    std::vector<std::pair<int, map::KeyFrame*>> by_count;
    by_count.reserve(outside.size());
    for (const auto& [k, n] : outside) by_count.emplace_back(n, k);
    std::sort(by_count.begin(), by_count.end(), [](const auto& a, const auto& b) {
      return a.first != b.first ? a.first > b.first : a.second->id() < b.second->id();
    });
    if (params.max_fixed_keyframes > 0 && by_count.size() > static_cast<size_t>(params.max_fixed_keyframes)) {
      by_count.resize(static_cast<size_t>(params.max_fixed_keyframes));
    }
    for (const auto& [n, k] : by_count) {
      k->ba_fixed_kf = tag;
      addKeyFrame(k, true);
    }
    // Keyframes the window's epipolar links reach enter as fixed poses too
    // (a link needs both ends; the nearest first, as local mapping made them).
    if (params.epipolar) {
      size_t linked = 0;
      for (size_t i = 0; i < n_local && linked < kMaxLinkedFixedKeyFrames; ++i) {
        for (const map::EpipolarLink& link : keyframes[i]->epipolar_links) {
          const map::KeyFramePtr other = map.keyframeById(link.other_kf);
          if (!other || other->isBad() || slot.count(other.get())) continue;
          other->ba_fixed_kf = tag;
          addKeyFrame(other.get(), true);
          if (++linked >= kMaxLinkedFixedKeyFrames) break;
        }
      }
    }
    gatherObservations(b, slot, cam, scales);
    stats.keyframes = static_cast<int>(n_local);
    stats.fixed_keyframes = static_cast<int>(keyframes.size() - n_local);
    if (params.rigid_segments) gatherSegments(keyframes, slot, points, cam, scales, params, b.segments, b.centre_point);
    if (params.epipolar) gatherEpipolar(keyframes, n_local, slot, map, cam, scales, params, b.epipolar);
  }
}

}  // namespace

LocalBaStats localBundleAdjustment(const map::KeyFramePtr& kf, map::Map& map, const camera::PinholeCamera& cam,
                                   const features::ScaleInfo& scales, const LocalBaParams& params) {
  LocalBaStats stats;
  BaProblem b;
  const uint64_t tag = kf->id();
  if (!params.time_reprojection_only || (!params.rigid_segments && !params.epipolar)) {
    {
      std::lock_guard<std::mutex> lock(map.mutex());
      gatherLocalWindow(kf, map, cam, scales, params, tag, b, stats);
    }
    return solveAndWriteBack(b, map, cam, scales, params, stats);
  }
  // Paired timing: the same window without the factors, gathered from the
  // same map state (its own tag), solved and dropped.
  LocalBaParams plain = params;
  plain.rigid_segments = plain.epipolar = false;
  BaProblem shadow;
  LocalBaStats shadow_stats;
  double gather_ms[2];
  {
    std::lock_guard<std::mutex> lock(map.mutex());
    // The shadow first: the window's own tags are left as without it.
    auto t0 = std::chrono::steady_clock::now();
    gatherLocalWindow(kf, map, cam, scales, plain, tag | (uint64_t{1} << 63), shadow, shadow_stats);
    gather_ms[1] = msSince(t0);
    t0 = std::chrono::steady_clock::now();
    gatherLocalWindow(kf, map, cam, scales, params, tag, b, stats);
    gather_ms[0] = msSince(t0);
  }
  // The order alternates, so that neither solve gains from caches the other
  // warmed.
  double solve_ms[2] = {0, 0};
  if (kf->id() % 2) shadow_stats = solveAndWriteBack(shadow, map, cam, scales, plain, shadow_stats, false, &solve_ms[1]);
  stats = solveAndWriteBack(b, map, cam, scales, params, stats, true, &solve_ms[0]);
  if (kf->id() % 2 == 0) shadow_stats = solveAndWriteBack(shadow, map, cam, scales, plain, shadow_stats, false, &solve_ms[1]);
  stats.with_factors_ms = gather_ms[0] + solve_ms[0];
  stats.reprojection_only_ms = gather_ms[1] + solve_ms[1];
  return stats;
}

LocalBaStats globalBundleAdjustment(map::Map& map, const camera::PinholeCamera& cam,
                                    const features::ScaleInfo& scales, const LocalBaParams& params,
                                    const std::atomic<bool>* abort,
                                    const std::function<void()>& after_gathering) {
  LocalBaStats stats;
  BaProblem b;
  b.follow_new = true;
  b.abort = abort;
  {
    std::lock_guard<std::mutex> lock(map.mutex());
    for (const map::KeyFramePtr& k : map.allKeyFrames()) b.newest_keyframe = std::max(b.newest_keyframe, k->id());
    b.gathered_points.reserve(map.mapPoints().size());
    for (const map::MapPointPtr& mp : map.mapPoints()) b.gathered_points.insert(mp->id());
    std::unordered_map<map::KeyFrame*, size_t> slot;
    // Every active keyframe, in creation order; the first of the map and
    // the first of each new map (anchors) fix the gauge.
    bool first = true;
    for (const map::KeyFramePtr& k : map.keyframes()) {
      if (k->isBad()) continue;
      slot[k.get()] = b.keyframes.size();
      b.keyframes.push_back(k.get());
      b.fixed.push_back(first || k->isAnchor());
      b.pose_params.push_back(toPoseParams(k->pose()));
      first = false;
    }
    // Every static point they see, in the order of the keyframes' features
    // (the map's set is ordered by address: not the same in every run).
    std::unordered_set<const map::MapPoint*> taken;
    for (map::KeyFrame* k : b.keyframes) {
      for (const map::MapPointPtr& mp : k->mapPoints()) {
        if (!mp || mp->isBad() || mp->isExcluded() || !taken.insert(mp.get()).second) continue;
        b.points.push_back(mp);
      }
    }
    gatherObservations(b, slot, cam, scales);
    // The factors as in a local window, with caps for the whole map: one
    // window's per max_local_keyframes keyframes.
    LocalBaParams whole = params;
    const size_t windows = params.max_local_keyframes > 0
                               ? (b.keyframes.size() + static_cast<size_t>(params.max_local_keyframes) - 1) /
                                     static_cast<size_t>(params.max_local_keyframes)
                               : 1;
    whole.max_rigid_factors = params.max_rigid_factors * static_cast<int>(std::max<size_t>(1, windows));
    whole.max_epipolar_factors = params.max_epipolar_factors * static_cast<int>(std::max<size_t>(1, windows));
    if (params.rigid_segments) {
      gatherSegments(b.keyframes, slot, b.points, cam, scales, whole, b.segments, b.centre_point);
    }
    if (params.epipolar) gatherEpipolar(b.keyframes, b.keyframes.size(), slot, map, cam, scales, whole, b.epipolar);
    stats.fixed_keyframes = static_cast<int>(std::count(b.fixed.begin(), b.fixed.end(), 1));
    stats.keyframes = static_cast<int>(b.keyframes.size()) - stats.fixed_keyframes;
  }
  if (after_gathering) after_gathering();
  return solveAndWriteBack(b, map, cam, scales, params, stats);
}

namespace {

LocalBaStats solveAndWriteBack(BaProblem& b, map::Map& map, const camera::PinholeCamera& cam,
                               const features::ScaleInfo& scales, const LocalBaParams& params, LocalBaStats stats,
                               bool write_back, double* solve_ms) {
  const auto t_start = std::chrono::steady_clock::now();
  auto& keyframes = b.keyframes;
  auto& fixed = b.fixed;
  auto& points = b.points;
  auto& pose_params = b.pose_params;
  auto& point_params = b.point_params;
  auto& observations = b.observations;
  auto& segments = b.segments;
  auto& centre_point = b.centre_point;
  auto& epipolar = b.epipolar;
  stats.points = static_cast<int>(points.size());
  stats.observations = static_cast<int>(observations.size());
  stats.rigid_factors = static_cast<int>(segments.size());
  stats.epipolar_factors = static_cast<int>(epipolar.size());
  if (observations.empty() && epipolar.empty()) return stats;

  // --- solve without the map lock ---
  // One manifold and two loss functions serve every block (not owned by the
  // problem); points are eliminated first (Schur complement on the poses).
  // Ceres only calls their const members: sharing them between solves is safe.
  static LeftPerturbedPose manifold;
  static ceres::HuberLoss huber_stereo(std::sqrt(kChi2Stereo)), huber_mono(std::sqrt(kChi2Mono));
  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  for (BaObservation& o : observations) {
    o.block = problem.AddResidualBlock(new ReprojectionCost(o.obs), o.stereo ? &huber_stereo : &huber_mono,
                                       pose_params[o.kf_slot].data(),
                                       point_params[o.point_slot].data());
  }
  static ceres::HuberLoss huber_segment(std::sqrt(kChi2Segment)), huber_epipolar(std::sqrt(kChi2Epipolar));
  for (BaSegment& sg : segments) {
    sg.block = problem.AddResidualBlock(new RigidSegmentCost(sg.m[0], sg.m[1]), &huber_segment,
                                        pose_params[sg.kf_slot[0]].data(), pose_params[sg.kf_slot[1]].data(),
                                        point_params[sg.point_slot[0]].data(), point_params[sg.point_slot[1]].data());
  }
  for (BaEpipolar& ep : epipolar) {
    ep.block = problem.AddResidualBlock(new EpipolarCost(ep.x[0], ep.x[1], cam.fx(), ep.sqrt_info), &huber_epipolar,
                                        pose_params[ep.kf_slot[0]].data(), pose_params[ep.kf_slot[1]].data());
  }
  size_t n_free_poses = 0;
  for (size_t i = 0; i < keyframes.size(); ++i) {
    if (!problem.HasParameterBlock(pose_params[i].data())) continue;
    problem.SetManifold(pose_params[i].data(), &manifold);
    if (fixed[i]) {
      problem.SetParameterBlockConstant(pose_params[i].data());
    } else {
      ++n_free_poses;
    }
  }
  ceres::Solver::Options options;
  // The reduced camera system has 6 rows per free pose: up to a few dozen
  // poses a dense Cholesky of it is faster than a sparse one (crowd 0-299:
  // local BA 196 -> 180 ms median); a window without a bound goes sparse.
  options.linear_solver_type = n_free_poses <= kMaxDenseSchurPoses ? ceres::DENSE_SCHUR : ceres::SPARSE_SCHUR;
  // Poses alone (epipolar factors, no point): nothing to eliminate.
  const bool schur = !point_params.empty();
  if (!schur) options.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  // Built for each solve: the solver may prune the ordering it is given.
  // Segment centres (not eliminated) and poses in groups of their own: a
  // group is ordered by address, and the two arrays' relative addresses
  // change between runs.
  auto eliminatePointsFirst = [&] {
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    for (size_t p = 0; p < point_params.size(); ++p) {
      const bool centre = !centre_point.empty() && centre_point[p];
      ordering->AddElementToGroup(point_params[p].data(), centre ? 1 : 0);
    }
    for (size_t i = 0; i < keyframes.size(); ++i) {
      if (problem.HasParameterBlock(pose_params[i].data())) ordering->AddElementToGroup(pose_params[i].data(), 2);
    }
    return ordering;
  };
  if (schur) options.linear_solver_ordering = eliminatePointsFirst();
  options.num_threads = params.threads;
  options.max_num_iterations = params.first_iterations;
  options.function_tolerance = params.function_tolerance;
  options.logging_type = ceres::SILENT;
  AbortCallback abort_callback(b.abort);
  if (b.abort) options.callbacks.push_back(&abort_callback);
  auto aborted = [&] { return b.abort && b.abort->load(); };
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  stats.initial_cost = summary.initial_cost;
  stats.iterations = summary.num_successful_steps + summary.num_unsuccessful_steps;
  if (aborted()) {
    stats.aborted = true;
    return stats;
  }

  std::vector<char> outlier(observations.size(), 0);
  for (size_t k = 0; k < observations.size(); ++k) {
    const BaObservation& o = observations[k];
    const double c = observationChi2(o, pose_params[o.kf_slot].data(), point_params[o.point_slot].data());
    if (c > (o.stereo ? kChi2Stereo : kChi2Mono)) {
      outlier[k] = 1;
      problem.RemoveResidualBlock(o.block);
    }
  }
  for (BaSegment& sg : segments) {
    if (blockChi2(problem, sg.block) > kChi2Segment) {
      problem.RemoveResidualBlock(sg.block);
      ++stats.rigid_outliers;
    }
  }
  for (BaEpipolar& ep : epipolar) {
    if (blockChi2(problem, ep.block) > kChi2Epipolar) {
      problem.RemoveResidualBlock(ep.block);
      ++stats.epipolar_outliers;
    }
  }
  options.max_num_iterations = params.second_iterations;
  if (schur) options.linear_solver_ordering = eliminatePointsFirst();
  ceres::Solve(options, &problem, &summary);
  stats.final_cost = summary.final_cost;
  stats.iterations += summary.num_successful_steps + summary.num_unsuccessful_steps;
  if (aborted()) {
    stats.aborted = true;
    return stats;
  }

  // A diverged solve (non-finite parameters) is dropped whole: the map keeps
  // its poses and points rather than take NaNs.
  bool finite = true;
  for (const auto& p : pose_params) finite = finite && Eigen::Map<const Eigen::Matrix<double, kPoseSize, 1>>(p.data()).allFinite();
  for (const auto& p : point_params) finite = finite && std::isfinite(p[0] + p[1] + p[2]);
  if (solve_ms) *solve_ms = msSince(t_start);
  if (!finite) {
    stats.rejected = true;
    return stats;
  }
  if (!write_back) return stats;
  // --- write back under the lock ---
  std::lock_guard<std::mutex> lock(map.mutex());
  // Checked again under the lock: a loop corrected meanwhile sets it there,
  // and a result from before that correction must not overwrite it.
  if (aborted()) {
    stats.aborted = true;
    return stats;
  }
  for (size_t k = 0; k < observations.size(); ++k) {
    const BaObservation& o = observations[k];
    const double c = observationChi2(o, pose_params[o.kf_slot].data(), point_params[o.point_slot].data());
    if (!outlier[k] && c <= (o.stereo ? kChi2Stereo : kChi2Mono)) continue;
    map::KeyFrame* k_frame = keyframes[o.kf_slot];
    const map::MapPointPtr& mp = points[o.point_slot];
    if (k_frame->mapPoint(o.feature_index) == mp) k_frame->eraseMapPoint(o.feature_index);
    mp->eraseObservation(k_frame);
    ++stats.outliers_removed;
  }
  std::unordered_map<const map::KeyFrame*, std::pair<Eigen::Isometry3d, Eigen::Isometry3d>> moved;
  for (size_t i = 0; i < keyframes.size(); ++i) {
    if (keyframes[i]->isBad()) continue;
    const Eigen::Isometry3d before = keyframes[i]->pose();
    if (!fixed[i]) keyframes[i]->setPose(fromPoseParams(pose_params[i]));
    if (b.follow_new) moved[keyframes[i]] = {before, keyframes[i]->pose()};
  }
  for (size_t p = 0; p < points.size(); ++p) {
    if (points[p]->isBad()) continue;
    points[p]->setPosition(Eigen::Vector3d(point_params[p][0], point_params[p][1], point_params[p][2]));
    points[p]->updateNormalAndDepth(scales);
  }
  if (b.follow_new) followCorrection(b, map, scales, moved, stats);
  return stats;
}

}  // namespace

}  // namespace geoyolo::optimization
