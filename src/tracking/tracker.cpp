// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/tracking/tracker.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <unordered_map>
#include <unordered_set>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/common/rotation.h"
#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/matching/orb_matcher.h"
#include "geoyolo_slam/optimization/pose_optimizer.h"

namespace geoyolo::tracking {

namespace {
// A frame further than this (in camera frames) from the last tracked one
// gets no motion prior: the velocity says little over such a gap.
constexpr double kMaxPriorGapFrames = 10.0;

// A pose prior's weights from its sigmas; false (no prior) unless both are set.
bool priorWeights(double sigma_m, double sigma_deg, optimization::PosePrior& prior) {
  if (!(sigma_m > 0 && sigma_deg > 0)) return false;
  const double sr = sigma_deg * M_PI / 180.0;
  prior.inv_sigma2_rotation = 1.0 / (sr * sr);
  prior.inv_sigma2_translation = 1.0 / (sigma_m * sigma_m);
  return true;
}
}  // namespace

std::string toString(TrackingState s) {
  switch (s) {
    case TrackingState::kNotInitialized: return "not_initialized";
    case TrackingState::kOk: return "ok";
    case TrackingState::kLost: return "lost";
    case TrackingState::kRelocalized: return "relocalized";
  }
  return "unknown";
}

namespace {

// Keypoints with depth, nearest first (ORB-SLAM's order for new RGB-D points).
std::vector<std::pair<float, size_t>> featuresByDepth(const features::FeatureSet& fs) {
  std::vector<std::pair<float, size_t>> by_depth;
  for (size_t i = 0; i < fs.size(); ++i) {
    if (fs.hasDepth(i)) by_depth.emplace_back(fs.depth[i], i);
  }
  std::sort(by_depth.begin(), by_depth.end());
  return by_depth;
}

}  // namespace

map::MapPointPtr Tracker::newMapPoint(const map::KeyFramePtr& kf, size_t i, const Eigen::Isometry3d& T_wc) {
  const features::FeatureSet& fs = kf->features();
  const Eigen::Vector3d p = T_wc * cam_.backProject(fs.points[i].x, fs.points[i].y, fs.depth[i]);
  auto mp = std::make_shared<map::MapPoint>(map_.newMapPointId(), p, kf.get());
  mp->addObservation(kf.get(), i);
  kf->setMapPoint(i, mp);
  mp->computeDistinctiveDescriptor();
  mp->updateNormalAndDepth(scales_);
  map_.addMapPoint(mp);
  return mp;
}

Tracker::Tracker(map::Map& map, const camera::PinholeCamera& cam, const features::OrbParams& orb,
                 const TrackingParams& params, TimingLog* timing)
    : map_(map), cam_(cam), params_(params), timing_(timing), extractor_(orb) {
  scales_ = extractor_.scaleInfo();
}

void Tracker::setKeyFrameSink(KeyFrameSink sink, BacklogQuery mapping_backlog) {
  sink_ = std::move(sink);
  mapping_backlog_ = std::move(mapping_backlog);
}

DynamicsMode parseDynamicsMode(const std::string& s) {
  if (s == "off") return DynamicsMode::kOff;
  if (s == "semantic") return DynamicsMode::kSemanticOnly;
  if (s == "geometry") return DynamicsMode::kGeometryOnly;
  if (s == "full") return DynamicsMode::kFull;
  throw Error("unknown dynamics mode '" + s + "' (off, semantic, geometry, full)");
}

std::string toString(DynamicsMode m) {
  switch (m) {
    case DynamicsMode::kOff: return "off";
    case DynamicsMode::kSemanticOnly: return "semantic";
    case DynamicsMode::kGeometryOnly: return "geometry";
    case DynamicsMode::kFull: return "full";
  }
  return "full";
}

TrackingResult Tracker::track(const cv::Mat& image, const cv::Mat& depth_m, double stamp,
                              const detection::Segmentation* masks) {
  ScopedTimer total(timing_, "tracking.total");
  map::Frame f;
  f.id = next_frame_id_++;
  f.stamp = stamp;
  {
    ScopedTimer t(timing_, "tracking.orb_extraction");
    cv::Mat grey;
    if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
    else grey = image;
    extractor_.extract(grey, f.features.keypoints, f.features.descriptors);
    cam_.undistort(f.features.keypoints, f.features.points);
    f.features.assignDepthAndGrid(depth_m, cam_);
  }
  f.map_points.assign(f.size(), nullptr);
  f.outlier.assign(f.size(), 0);
  const bool use_masks = masks && masksUsed();
  if (use_masks) {
    ScopedTimer t(timing_, "dynamics.follow_objects");
    f.features.assignInstances(masks->labels, params_.dynamics.mask_margin_px);
    followObjects(f, *masks);
  } else {
    f.features.assignInstances(cv::Mat());
  }
  applyExclusion(f);

  TrackingResult result;
  result.features = static_cast<int>(f.size());
  for (size_t i = 0; i < f.size(); ++i) result.excluded += f.features.excluded[i] != 0;
  std::unique_lock<std::mutex> lock(map_.mutex());
  while (!awaiting_masks_.empty() &&
         f.id > awaiting_masks_.front()->frameId() + static_cast<uint64_t>(params_.provisional_points_frames)) {
    // Its masks have not come in time: its points are judged from the newest
    // keyframe whose masks did, before they are used.
    const map::KeyFramePtr& orphan = awaiting_masks_.front();
    if (params_.check_unsegmented_keyframes && last_masked_ && !last_masked_->isBad() &&
        last_masked_->frameId() < orphan->frameId()) {
      ScopedTimer t(timing_, "dynamics.unsegmented_check");
      if (checkUnsegmented(*orphan, *last_masked_, last_masked_labels_, last_masked_dynamic_) > 0) {
        if (record_checked_) checked_.push_back(orphan->id());
        indexKeyFrame(*orphan);
      }
    }
    releaseProvisional(*orphan);
    awaiting_masks_.pop_front();
  }
  // With real-time masks, a new map waits for a frame that has its own
  // masks (FramePipeline), as the first one does: people close to the camera
  // must not anchor it.
  bool ok = false;
  if (state_ == TrackingState::kLost) {  // the old map is always preferred to a new one
    ScopedTimer t(timing_, "tracking.pose");
    ok = relocalize(f);
    if (ok) {
      ++relocalizations_;
      last_reloc_frame_ = f.id;
      awaiting_loaded_map_ = false;
    }
  }
  const bool restart = !ok && restartDue() && (masks != nullptr || !params_.late_keyframe_masks);
  const bool started = (state_ == TrackingState::kNotInitialized || restart) &&
                       startMap(f, state_ != TrackingState::kNotInitialized);
  if (state_ == TrackingState::kNotInitialized || started) {
    if (started) {
      state_ = TrackingState::kOk;
      result.tracked = result.keyframe = true;
      result.inliers = f.countTracked();
    }
    result.state = state_;
    result.T_wc = f.T_cw.inverse();
    result.objects = f.objects;
    if (result.keyframe) result.keyframe_id = last_keyframe_->id();
    if (result.tracked) {
      history_.push_back({stamp, reference_, Eigen::Isometry3d::Identity(), {}});
      last_ = f;
    }
    lock.unlock();
    total.stop();  // the sink may run local mapping inline: not tracking time
    if (result.keyframe && sink_) sink_(last_keyframe_);
    return result;
  }

  int inliers = 0;
  has_prior_ = false;
  if (state_ == TrackingState::kOk || state_ == TrackingState::kRelocalized) {
    ScopedTimer t(timing_, "tracking.pose");
    updateLastFrame();
    if (velocity_valid_ && f.id > last_reloc_frame_ + 1) ok = trackWithMotionModel(f);
    if (!ok) {
      has_prior_ = false;  // the motion model failed: its prediction is no guide
      ok = trackReferenceKeyFrame(f);
    }
    temporary_points_.clear();
  }
  if (ok) {
    ScopedTimer t(timing_, "tracking.local_map");
    ok = trackLocalMap(f, inliers);
  }
  if (ok && !f.T_cw.matrix().allFinite()) ok = false;  // never publish a NaN pose: the frame is lost
  map::KeyFramePtr new_kf;
  const bool full_masks = use_masks && params_.dynamics_mode == DynamicsMode::kFull;
  const int interval = params_.dynamics.check_interval_frames;
  bool checked = false;  // motion states decided for this frame already
  if (ok && full_masks && interval > 0 && f.id % static_cast<uint64_t>(interval) == 0) {
    ScopedTimer t(timing_, "dynamics.frame_check");
    decideMotionStates(f);
    applyExclusion(f);
    checked = true;
  }
  if (ok) {
    lost_in_row_ = 0;
    state_ = (f.id == last_reloc_frame_) ? TrackingState::kRelocalized : TrackingState::kOk;
    velocity_ = f.T_cw * last_.T_cw.inverse();
    velocity_valid_ = state_ == TrackingState::kOk || last_.id + 1 == f.id;
    const double gap_frames = (f.stamp - last_.stamp) / params_.frame_interval_s;
    if (velocity_valid_ && gap_frames > 0.2 && gap_frames <= kMaxPriorGapFrames) {
      // The motion per camera frame, smoothed: the prior's prediction.
      const Vector6d v = stepOfPose(velocity_) / gap_frames;
      const double a = smoothed_valid_ ? params_.motion_prior_smoothing : 1.0;
      smoothed_velocity_ = (1.0 - a) * smoothed_velocity_ + a * v;
      smoothed_valid_ = true;
    } else {
      smoothed_valid_ = false;
    }
    if (f.reference == nullptr) f.reference = reference_;
    if (needNewKeyFrame(f, inliers)) {
      {
        ScopedTimer t(timing_, "dynamics.keyframe_check");
        if (full_masks && !checked) {  // keyframes are always checked, once
          decideMotionStates(f);
          applyExclusion(f);
        }
        // In real-time mode the observation waits for the keyframe's masks.
        if (use_masks || !params_.late_keyframe_masks) {
          updateMovingBeliefs(f, use_masks ? masks->labels : cv::Mat(), depth_m);
        }
      }
      ScopedTimer t(timing_, "tracking.keyframe_creation");
      new_kf = createKeyFrame(f);
      if (params_.check_unsegmented_keyframes && !awaiting_masks_.empty() && awaiting_masks_.back() == new_kf) {
        // What checkUnsegmented compares with: the depth this keyframe saw,
        // at half resolution, kept while it may be needed.
        cv::Mat half;
        cv::resize(depth_m, half, cv::Size(depth_m.cols / 2, depth_m.rows / 2), 0, 0, cv::INTER_NEAREST);
        keyframe_depths_.push_back({new_kf, half});
        while (keyframe_depths_.size() > kKeptKeyframeDepths) keyframe_depths_.pop_front();
      }
    }
    history_.push_back({stamp, reference_, f.T_cw * reference_->pose().inverse(), {}});
    const bool keep_final = params_.refine_final_frames && !new_kf && params_.refine_final_kept_frames > 0;
    if (keep_final) {
      std::vector<optimization::PoseObservation> storage;
      if (final_pending_.size() >= static_cast<size_t>(params_.refine_final_kept_frames)) {
        // The oldest kept frame's points have long left local BA's window:
        // it is posed now, and its matches' storage goes to this frame (no
        // allocation once the window is full).
        ScopedTimer t(timing_, "tracking.refine_settled_frame");
        FrameRecord& h = history_[final_pending_.front()];
        final_pending_.pop_front();
        reposeFrame(h, h.observations, true);
        storage.swap(h.observations);
      }
      collectObservations(f, storage);
      history_.back().observations.swap(storage);
      final_pending_.push_back(history_.size() - 1);
    }
    // Only a frame tracked while an answer is due can be posed again (in
    // lockstep never): an answer that comes later is for a later keyframe.
    if (params_.refine_recent_frames && !new_kf && mappingBacklog() > 0) {
      keepRecentFrame(f, keep_final ? &history_.back().observations : nullptr);
    }
    discardOutliers(f);
    if (params_.dynamics_mode == DynamicsMode::kFull && use_masks) {
      map::Frame snapshot;  // what the window search needs: features, pose, objects
      snapshot.id = f.id;
      snapshot.T_cw = f.T_cw;
      snapshot.features = f.features;
      snapshot.objects = f.objects;
      window_.push_back(std::move(snapshot));
      while (static_cast<int>(window_.size()) > params_.dynamics.window_frames) window_.pop_front();
    }
    result.objects = f.objects;
    last_ = std::move(f);
  } else {
    if (state_ != TrackingState::kLost) {
      velocity_valid_ = false;
      smoothed_valid_ = false;
    }
    state_ = TrackingState::kLost;
    ++frames_lost_;
    ++lost_in_row_;
    result.objects = f.objects;
    last_.objects = f.objects;  // keep following objects through the loss
  }
  result.state = state_;
  result.tracked = ok;
  result.keyframe = new_kf != nullptr;
  if (new_kf) result.keyframe_id = new_kf->id();
  result.inliers = inliers;
  result.T_wc = ok ? last_.T_cw.inverse() : Eigen::Isometry3d::Identity();
  lock.unlock();
  total.stop();
  if (new_kf && sink_) sink_(new_kf);
  return result;
}

bool Tracker::motionPriorSigmas(double frames, optimization::PosePrior& prior) const {
  const double k = std::max(frames, 1.0);
  return priorWeights(params_.motion_prior_sigma_m * k, params_.motion_prior_sigma_deg * k, prior);
}

void Tracker::collectObservations(const map::Frame& f, std::vector<optimization::PoseObservation>& out) const {
  out.clear();  // keeps its capacity: no allocation once warm
  for (size_t i = 0; i < f.size(); ++i) {
    const map::MapPointPtr& mp = f.map_points[i];
    if (!mp || f.outlier[i] || mp->numObservations() == 0) continue;  // temporary depth points are not the map's
    const cv::Point2f& pt = f.features.points[i];
    out.push_back({mp, Eigen::Vector3d(pt.x, pt.y, f.features.u_right[i]),
                   scales_.inv_sigma2[static_cast<size_t>(f.features.keypoints[i].octave)]});
  }
}

void Tracker::keepRecentFrame(const map::Frame& f, const std::vector<optimization::PoseObservation>* collected) {
  if (recent_frames_.size() < kRefinedFrames) recent_frames_.resize(kRefinedFrames);
  RecentFrame& r = recent_frames_[recent_next_];
  recent_next_ = (recent_next_ + 1) % kRefinedFrames;
  r.frame_id = f.id;
  r.history_index = history_.size() - 1;
  if (collected) {
    r.observations.assign(collected->begin(), collected->end());  // reuses its capacity
  } else {
    collectObservations(f, r.observations);
  }
}

bool Tracker::reposeFrame(FrameRecord& h, std::vector<optimization::PoseObservation>& observations,
                          bool final_pass) const {
  const Eigen::Isometry3d T_rw = h.reference->poseThroughTree();
  Eigen::Isometry3d T_cw = h.T_cr * T_rw;
  // The pose it had, moved with its reference keyframe, holds it: with the
  // motion prior's strength while tracking goes on (the sideways-shift-and-
  // turn ambiguity of far points stays damped as it was when it was
  // tracked), with refine_final_sigma_* in the pass at the end, prior or
  // not (a frame whose points no longer agree, after a loop's fusion, would
  // otherwise slide off with the few that do).
  optimization::PosePrior prior;
  prior.T_cw = T_cw;
  const bool with_prior = final_pass ? priorWeights(params_.refine_final_sigma_m, params_.refine_final_sigma_deg, prior)
                                     : motionPriorSigmas(1.0, prior);
  // Points fused since are followed to the survivor.
  for (optimization::PoseObservation& o : observations) {
    for (int hops = 0; o.point && o.point->isBad() && hops < 4; ++hops) o.point = o.point->replacement();
  }
  const int inliers = optimization::optimizePose(observations, cam_, T_cw, with_prior ? &prior : nullptr);
  if (inliers < params_.min_inliers) return false;  // too few of its points left: its pose stays
  h.T_cr = T_cw * T_rw.inverse();
  return true;
}

size_t Tracker::refineRecentFrames(uint64_t after_frame_id) {
  if (!params_.refine_recent_frames || recent_frames_.empty()) return 0;
  ScopedTimer t(timing_, "tracking.refine_recent_frames");
  size_t n = 0;
  for (RecentFrame& r : recent_frames_) {
    if (r.frame_id <= after_frame_id || r.observations.empty() || r.history_index >= history_.size()) continue;
    n += reposeFrame(history_[r.history_index], r.observations);
  }
  // Per answer that posed any again: a row of timing.csv (count = answers, values = frames).
  if (n > 0 && timing_) timing_->add("tracking.frames_refined", static_cast<double>(n));
  return n;
}

size_t Tracker::refineAllFrames() {
  if (!params_.refine_final_frames) return 0;
  ScopedTimer t(timing_, "tracking.refine_final_frames");
  size_t n = 0;
  for (size_t index : final_pending_) {
    FrameRecord& h = history_[index];
    n += reposeFrame(h, h.observations, true);
    std::vector<optimization::PoseObservation>().swap(h.observations);
  }
  final_pending_.clear();
  return n;
}

size_t Tracker::adoptLoadedMap() {
  std::lock_guard<std::mutex> lock(map_.mutex());
  if (state_ != TrackingState::kNotInitialized) throw Error("a saved map can only be loaded before the first frame");
  std::vector<map::KeyFramePtr> keyframes = map_.keyframes();
  if (keyframes.empty()) throw Error("the loaded map has no keyframe");
  uint64_t last_frame = 0;
  for (const map::KeyFramePtr& kf : map_.allKeyFrames()) last_frame = std::max(last_frame, kf->frameId());
  next_frame_id_ = std::max(next_frame_id_, last_frame + 1);  // frame ids stay increasing across the runs
  for (const map::KeyFramePtr& kf : keyframes) indexKeyFrame(*kf);
  recent_keyframes_ = keyframes;
  last_keyframe_ = keyframes.back();
  map_keyframes_ = keyframes.size();
  state_ = TrackingState::kLost;
  awaiting_loaded_map_ = true;
  return keyframes.size();
}

bool Tracker::startMap(map::Frame& f, bool after_loss) {
  // A map is built from the static part of the view only: a person close to
  // the camera would otherwise anchor it.
  int usable = 0;
  for (size_t i = 0; i < f.size(); ++i) usable += f.features.hasDepth(i) && !f.features.excluded[i];
  if (usable < params_.min_init_features) return false;
  // After a loss the new map starts where the camera was last seen, so that
  // it continues the old one's frame (off by the motion during the loss).
  f.T_cw = Eigen::Isometry3d::Identity();
  if (after_loss && !history_.empty()) f.T_cw = history_.back().T_cr * history_.back().reference->poseThroughTree();
  auto kf = std::make_shared<map::KeyFrame>(map_.newKeyFrameId(), f.id, f.stamp, f.features, f.map_points, f.T_cw);
  kf->objects = f.objects;
  if (after_loss) kf->setAnchor();
  const Eigen::Isometry3d T_wc = f.T_cw.inverse();
  for (size_t i = 0; i < f.size(); ++i) {
    if (f.features.hasDepth(i) && !f.features.excluded[i]) f.map_points[i] = newMapPoint(kf, i, T_wc);
  }
  map_.addKeyFrame(kf);
  indexKeyFrame(*kf);
  last_keyframe_ = reference_ = kf;
  f.reference = kf;
  recent_keyframes_.push_back(kf);
  map_keyframes_ = 1;
  lost_in_row_ = 0;
  if (after_loss) {
    // The old map's views are off by the guess: objects are judged against
    // the new map's keyframes only.
    ++restarts_;
    velocity_valid_ = false;
    smoothed_valid_ = false;
    window_.clear();
    masked_keyframes_.clear();
    unsegmented_.clear();  // not judged from the new map's poses either
    last_masked_.reset();
    keyframe_depths_.clear();
  }
  return true;
}

void Tracker::updateLastFrame() {
  // The last frame's pose may have moved with its reference keyframe (BA).
  if (last_.reference && !history_.empty()) {
    last_.T_cw = history_.back().T_cr * history_.back().reference->poseThroughTree();
  }
  // Temporary "visual odometry" points from the last frame's depth, so the
  // motion model has enough matches where the map is thin (ORB-SLAM RGB-D).
  const Eigen::Isometry3d T_wc = last_.T_cw.inverse();
  int created = 0;
  for (const auto& [z, i] : featuresByDepth(last_.features)) {
    const map::MapPointPtr& mp = last_.map_points[i];
    if (!mp || mp->numObservations() < 1) {
      const Eigen::Vector3d p = T_wc * cam_.backProject(last_.features.points[i].x, last_.features.points[i].y, z);
      auto tmp = std::make_shared<map::MapPoint>(0, p, nullptr);
      tmp->setDescriptor(last_.features.descriptor(i));
      tmp->setDistanceRange(z, last_.features.keypoints[i].octave, scales_);
      last_.map_points[i] = tmp;
      last_.outlier[i] = 0;
      temporary_points_.push_back(tmp);
      ++created;
    }
    if (z > params_.close_depth_m && created > params_.min_new_points) break;
  }
}

bool Tracker::trackWithMotionModel(map::Frame& f) {
  f.T_cw = velocity_ * last_.T_cw;
  // In frames of the camera's rate: a live graph drops frames while busy,
  // so the prediction spans the real gap and the prior loosens with it.
  const double frames = (f.stamp - last_.stamp) / params_.frame_interval_s;
  if (smoothed_valid_ && frames > 0.2 && frames <= kMaxPriorGapFrames && motionPriorSigmas(frames, prior_)) {
    has_prior_ = true;
    prior_.T_cw = poseFromStep(smoothed_velocity_ * frames) * last_.T_cw;
  }
  int matches = matching::searchByProjection(f, last_, params_.motion_search_radius_px, cam_, scales_);
  if (matches < 20) {
    std::fill(f.map_points.begin(), f.map_points.end(), nullptr);
    matches = matching::searchByProjection(f, last_, 2 * params_.motion_search_radius_px, cam_, scales_);
  }
  if (matches < 20) return false;
  optimization::optimizePose(f, cam_, scales_, motionPrior());
  return dropOutlierMatches(f) >= 10;
}

int Tracker::dropOutlierMatches(map::Frame& f) const {
  int in_map = 0;  // inliers that are map points (not temporary depth points)
  for (size_t i = 0; i < f.size(); ++i) {
    if (!f.map_points[i]) continue;
    if (f.outlier[i]) {
      f.map_points[i].reset();
      f.outlier[i] = 0;
    } else if (f.map_points[i]->numObservations() > 0) {
      ++in_map;
    }
  }
  return in_map;
}

bool Tracker::trackReferenceKeyFrame(map::Frame& f) {
  std::fill(f.map_points.begin(), f.map_points.end(), nullptr);
  const int matches = matching::searchByDescriptors(*reference_, f, 0.7f);
  if (matches < 15) return false;
  f.T_cw = last_.T_cw;
  optimization::optimizePose(f, cam_, scales_);
  return dropOutlierMatches(f) >= 10;
}

void Tracker::collectLocalMap(const map::Frame& f) {
  // Keyframes that see the frame's points vote; their best covisible
  // neighbours, children and parent join (ORB-SLAM's UpdateLocalKeyFrames).
  std::map<map::KeyFrame*, int, map::KeyFrameIdLess> votes;  // by id: same order in every run
  for (size_t i = 0; i < f.size(); ++i) {
    const map::MapPointPtr& mp = f.map_points[i];
    if (!mp || f.outlier[i] || mp->isBad()) continue;
    for (const auto& [kf, idx] : mp->observations()) ++votes[kf];
  }
  local_keyframes_.clear();
  map::KeyFrame* best = nullptr;
  int best_votes = 0;
  for (const auto& [kf, n] : votes) {
    if (kf->isBad()) continue;
    if (n > best_votes) best_votes = n, best = kf;
    kf->track_reference_frame = f.id;
    local_keyframes_.push_back(kf);
  }
  const size_t direct = local_keyframes_.size();
  for (size_t k = 0; k < direct && local_keyframes_.size() < params_.max_local_keyframes; ++k) {
    map::KeyFrame* kf = local_keyframes_[k];
    auto consider = [&](map::KeyFrame* n) {
      if (!n || n->isBad() || n->track_reference_frame == f.id) return;
      n->track_reference_frame = f.id;
      local_keyframes_.push_back(n);
    };
    for (map::KeyFrame* n : kf->bestCovisible(10)) consider(n);
    for (map::KeyFrame* n : kf->children()) consider(n);
    consider(kf->parent());
  }
  if (best) {
    if (auto ptr = map_.keyframeById(best->id())) reference_ = ptr;
  }
  local_points_.clear();
  for (map::KeyFrame* kf : local_keyframes_) {
    for (const map::MapPointPtr& mp : kf->mapPoints()) {
      if (!mp || mp->isBad() || mp->track_reference_frame == f.id) continue;
      mp->track_reference_frame = f.id;
      if (!mp->isExcluded() && !awaitsMasks(*mp)) local_points_.push_back(mp);
    }
  }
}

bool Tracker::awaitsMasks(const map::MapPoint& mp) const {
  if (!params_.provisional_triangulated) return false;
  // Called per point per frame: the keyframes awaiting masks (a few) first.
  const uint64_t first = mp.firstKeyFrameId();
  for (const map::KeyFramePtr& kf : awaiting_masks_) {
    if (kf->id() == first) return std::find(points_wait_.begin(), points_wait_.end(), first) != points_wait_.end();
  }
  return false;
}

bool Tracker::peopleMayBeInView(uint64_t frame_id) const {
  if (!params_.provisional_only_with_people || !last_masked_ ||
      frame_id > last_masked_->frameId() + static_cast<uint64_t>(params_.provisional_points_frames)) {
    return true;  // nothing recent says the view is clear
  }
  for (const auto& [label, dynamic] : last_masked_dynamic_) {
    if (dynamic) return true;
  }
  return false;
}

void Tracker::observeFromMasks(map::MapPoint& mp, bool dynamic) const {
  const dynamics::MotionCheckParams& P = params_.dynamics;
  if (params_.dynamics_mode == DynamicsMode::kSemanticOnly && !dynamic) return;
  dynamics::observeMotion(mp, dynamic, P.alpha, P.beta, P.moving_threshold);
}

size_t Tracker::observeLatePoints(uint64_t frame_id) {
  if (!params_.observe_late_points || !masksUsed() || map_.pointsAdded() == late_scan_points_added_) return 0;
  late_scan_points_added_ = map_.pointsAdded();  // no point made since the last scan: nothing can be late
  size_t n = 0;
  for (const map::KeyFramePtr& kf : masked_keyframes_) {
    if (kf->isBad() || kf->objects.empty()) continue;
    const std::vector<uint8_t>& dynamic = kf->excludedFeatures();  // set from its masks
    for (size_t i = 0; i < kf->mapPoints().size() && i < dynamic.size(); ++i) {
      const map::MapPointPtr& mp = kf->mapPoint(i);
      if (!mp || mp->isBad() || mp->firstKeyFrameId() != kf->id() || mp->masks_observed_kf == kf->id()) continue;
      mp->masks_observed_kf = kf->id();
      observeFromMasks(*mp, dynamic[i] != 0);
      mp->track_reference_frame = frame_id;  // its belief travels in the next keyframe packet
      ++n;
    }
  }
  // How many, per frame that had any: a row of timing.csv (count = frames).
  if (n > 0 && timing_) timing_->add("dynamics.late_points_observed", static_cast<double>(n));
  return n;
}

bool Tracker::trackLocalMap(map::Frame& f, int& inliers) {
  observeLatePoints(f.id);
  collectLocalMap(f);
  for (size_t i = 0; i < f.size(); ++i) {
    const map::MapPointPtr& mp = f.map_points[i];
    if (!mp) continue;
    if (mp->numObservations() == 0 || awaitsMasks(*mp)) {
      f.map_points[i].reset();  // temporary point: not part of the map; or not judged yet
      continue;
    }
    mp->increaseVisible();
    mp->last_frame_seen = f.id;
  }
  std::vector<matching::ProjectedPoint> candidates;
  candidates.reserve(local_points_.size());
  for (const map::MapPointPtr& mp : local_points_) {
    if (mp->last_frame_seen == f.id) continue;
    matching::ProjectedPoint p;
    if (!matching::predictProjection(*mp, f.T_cw, cam_, scales_, 0.5f, p)) continue;
    mp->increaseVisible();
    p.point = mp;
    candidates.push_back(std::move(p));
  }
  const float radius = (f.id < last_reloc_frame_ + 2) ? 5.0f : params_.local_map_radius_px;
  matching::searchLocalPoints(f, candidates, radius, scales_);
  optimization::optimizePose(f, cam_, scales_, motionPrior());
  inliers = 0;
  for (size_t i = 0; i < f.size(); ++i) {
    const map::MapPointPtr& mp = f.map_points[i];
    if (!mp || f.outlier[i]) continue;
    mp->increaseFound();
    if (mp->numObservations() > 0) ++inliers;
  }
  // The stricter bound holds just after a relocalization, not at the start
  // of the run (last_reloc_frame_ is 0 then): a crowd in the first second
  // would otherwise lose a frame with 40 good inliers.
  const bool after_reloc = relocalizations_ > 0 && f.id < last_reloc_frame_ + 30;
  const int needed = after_reloc ? params_.min_inliers_after_reloc : params_.min_inliers;
  return inliers >= needed;
}

namespace {
constexpr int kRelocalizationPoseInliers = 15;
}  // namespace

void Tracker::setVocabulary(std::shared_ptr<const place::Vocabulary> vocabulary) {
  std::lock_guard<std::mutex> lock(map_.mutex());
  vocabulary_ = std::move(vocabulary);
  database_.reset();
  if (vocabulary_ && !vocabulary_->empty()) database_ = std::make_unique<place::KeyFrameDatabase>(vocabulary_->size());
}

void Tracker::indexKeyFrame(const map::KeyFrame& kf) {
  if (!database_) return;
  ScopedTimer t(timing_, "place.index_keyframe");
  const std::vector<uint8_t> use = place::staticFeatures(kf);
  place::BowVector bow;
  vocabulary_->transform(kf.features().descriptors, bow, nullptr, 2, &use);
  database_->add(kf.id(), bow);
}

bool Tracker::relocalize(map::Frame& f) {
  std::vector<map::KeyFramePtr> recent;
  for (auto it = recent_keyframes_.rbegin();
       it != recent_keyframes_.rend() && static_cast<int>(recent.size()) < params_.relocalization_candidates; ++it) {
    if (!(*it)->isBad()) recent.push_back(*it);
  }
  // The keyframes most like the frame's static features, wherever they are
  // in the map, first; then the recent ones.
  std::vector<map::KeyFramePtr> candidates;
  if (database_ && params_.relocalization_database_candidates > 0) {
    ScopedTimer t(timing_, "place.relocalization_query");
    std::vector<uint8_t> use(f.size());
    for (size_t i = 0; i < f.size(); ++i) use[i] = !f.features.excluded[i];
    place::BowVector bow;
    vocabulary_->transform(f.features.descriptors, bow, nullptr, 2, &use);
    for (const auto& c : database_->query(bow, {})) {
      map::KeyFramePtr kf = map_.keyframeById(c.id);
      if (!kf || kf->isBad()) {
        database_->erase(c.id);  // culled by local mapping since it was indexed
        continue;
      }
      candidates.push_back(std::move(kf));
      if (static_cast<int>(candidates.size()) >= params_.relocalization_database_candidates) break;
    }
  }
  const size_t from_database = candidates.size();
  auto isRecent = [&](const map::KeyFramePtr& kf) { return std::find(recent.begin(), recent.end(), kf) != recent.end(); };
  for (const map::KeyFramePtr& kf : recent) {
    if (std::find(candidates.begin(), candidates.begin() + static_cast<long>(from_database), kf) ==
        candidates.begin() + static_cast<long>(from_database))
      candidates.push_back(kf);
  }
  const cv::Mat K = (cv::Mat_<double>(3, 3) << cam_.fx(), 0, cam_.cx(), 0, cam_.fy(), cam_.cy(), 0, 0, 1);
  for (const map::KeyFramePtr& kf : candidates) {
    std::fill(f.map_points.begin(), f.map_points.end(), nullptr);
    if (matching::searchByDescriptors(*kf, f, 0.75f) < 15) continue;
    std::vector<cv::Point3f> object;
    std::vector<cv::Point2f> image;
    std::vector<size_t> index;
    for (size_t i = 0; i < f.size(); ++i) {
      if (!f.map_points[i]) continue;
      const Eigen::Vector3d& p = f.map_points[i]->position();
      object.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
      image.push_back(f.features.points[i]);
      index.push_back(i);
    }
    cv::Mat rvec, tvec;
    std::vector<int> pnp_inliers;
    if (!cv::solvePnPRansac(object, image, K, cv::noArray(), rvec, tvec, false, 200, 4.0f, 0.99, pnp_inliers,
                            cv::SOLVEPNP_EPNP) ||
        pnp_inliers.size() < 10) {
      continue;
    }
    cv::Mat R;
    cv::Rodrigues(rvec, R);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) T.linear()(r, c) = R.at<double>(r, c);
      T.translation()(r) = tvec.at<double>(r);
    }
    f.T_cw = T;
    std::vector<char> keep(f.size(), 0);
    for (int k : pnp_inliers) keep[index[static_cast<size_t>(k)]] = 1;
    for (size_t i = 0; i < f.size(); ++i) {
      if (!keep[i]) f.map_points[i].reset();
    }
    // A pose from the descriptor matches alone: they are few in a crowd
    // (15-26 PnP inliers on Bonn 300-499 while people fill the view). The
    // local map's projection search that follows finds the rest, and its
    // bound after a relocalization (min_inliers_after_reloc) decides, as in
    // ORB-SLAM. Requiring 30 here had kept relocalization failing for 30
    // frames there, and a new map was built instead.
    if (optimization::optimizePose(f, cam_, scales_) >= kRelocalizationPoseInliers) {
      reference_ = kf;
      f.reference = kf;
      database_relocalizations_ += !isRecent(kf);
      return true;
    }
  }
  std::fill(f.map_points.begin(), f.map_points.end(), nullptr);
  return false;
}

bool Tracker::needNewKeyFrame(const map::Frame& f, int inliers) const {
  if (localization_only_) return false;
  const size_t n_kfs = std::min(map_.numActiveKeyFrames(), map_keyframes_);  // of the current map
  // Real-time mode: while a keyframe's masks are due, its new points are
  // provisional and cannot be tracked. They are not counted as the
  // reference's points (ref_matches below), and the features on
  // them, unmatched for now, do not call for close points: else each frame
  // would ask for a keyframe again, stacking duplicates on them.
  const bool masks_due = !awaiting_masks_.empty();
  if (f.id < last_reloc_frame_ + static_cast<uint64_t>(params_.max_frames_between_keyframes) &&
      n_kfs > static_cast<size_t>(params_.max_frames_between_keyframes)) {
    return false;
  }
  // ORB-SLAM counts an RGB-D observation twice and asks for 2 / 3 observations:
  // in keyframes that is 1 / 2.
  // Points waiting for a keyframe's masks are not the reference's either:
  // tracking cannot match them, and counting them asks for a keyframe again.
  const size_t min_obs = n_kfs <= 2 ? 1 : 2;
  int ref_matches = 0;
  for (const map::MapPointPtr& mp : reference_->mapPoints()) {
    if (mp && !mp->isBad() && !mp->isExcluded() && mp->numObservations() >= min_obs && !awaitsMasks(*mp)) {
      ++ref_matches;
    }
  }
  const size_t unfinished = mappingBacklog();
  const bool idle = unfinished == 0;
  // Features on moving (or not yet judged prior-dynamic) objects count
  // neither way: a person close to the camera is no reason for a keyframe,
  // and a keyframe would give them no map points anyway.
  int tracked_close = 0, untracked_close = 0;
  for (size_t i = 0; i < f.size(); ++i) {
    if (f.features.excluded[i]) continue;
    if (!f.features.hasDepth(i) || f.features.depth[i] > params_.close_depth_m) continue;
    if (f.map_points[i] && !f.outlier[i]) ++tracked_close;
    else ++untracked_close;
  }
  const bool need_close = !masks_due && tracked_close < 100 && untracked_close > 70;
  const float ratio = n_kfs < 2 ? 0.4f : params_.keyframe_ref_ratio;
  const uint64_t since = f.id - last_keyframe_->frameId();
  const bool c1a = since >= static_cast<uint64_t>(params_.max_frames_between_keyframes);
  const bool c1b = since >= static_cast<uint64_t>(params_.min_frames_between_keyframes) && idle;
  const bool c1c = inliers < ref_matches * 0.25f || need_close;
  const bool c2 = (inliers < ref_matches * ratio || need_close) && inliers > 15;
  if (!((c1a || c1b || c1c) && c2)) return false;
  // Local mapping busy: a keyframe only while its queue is short.
  return idle || params_.busy_mapping_max_queued < 0 ||
         unfinished - 1 < static_cast<size_t>(params_.busy_mapping_max_queued);
}

map::KeyFramePtr Tracker::createKeyFrame(map::Frame& f) {
  // Outliers, temporary points and features on moving objects never enter a keyframe.
  for (size_t i = 0; i < f.size(); ++i) {
    if (f.map_points[i] && (f.outlier[i] || f.map_points[i]->numObservations() == 0 || f.features.excluded[i])) {
      f.map_points[i].reset();
    }
  }
  auto kf = std::make_shared<map::KeyFrame>(map_.newKeyFrameId(), f.id, f.stamp, f.features, f.map_points, f.T_cw);
  kf->objects = f.objects;
  const Eigen::Isometry3d T_wc = f.T_cw.inverse();
  int created = 0;
  // Without masks in use (dynamics off, geometry only) nothing waits for them.
  const bool awaits = params_.late_keyframe_masks && masksUsed() && f.objects.empty();
  const bool provisional = awaits && params_.provisional_points_frames > 0 && peopleMayBeInView(f.id);
  for (const auto& [z, i] : featuresByDepth(f.features)) {
    if (!f.map_points[i] && !f.features.excluded[i]) {
      f.map_points[i] = newMapPoint(kf, i, T_wc);
      if (provisional) f.map_points[i]->setProvisional(true);
    }
    ++created;
    if (z > params_.close_depth_m && created > params_.min_new_points) break;
  }
  map_.addKeyFrame(kf);
  indexKeyFrame(*kf);
  ++map_keyframes_;
  last_keyframe_ = kf;
  reference_ = kf;
  f.reference = kf;
  recent_keyframes_.push_back(kf);
  if (awaits && params_.provisional_points_frames > 0) {
    if (provisional) points_wait_.push_back(kf->id());
    // Bounded; an id whose masks came is harmless (awaitsMasks also asks awaiting_masks_).
    while (points_wait_.size() > 30) points_wait_.pop_front();
    awaiting_masks_.push_back(kf);
    if (params_.check_unsegmented_keyframes) unsegmented_.push_back(kf);
    // Bounded: a keyframe whose masks have not come within the recent
    // keyframes' span is not looked up by stamp any more either.
    while (unsegmented_.size() > 30) unsegmented_.pop_front();
  }
  return kf;
}

size_t Tracker::checkUnsegmented(const map::KeyFrame& orphan, const map::KeyFrame& other, const cv::Mat& labels,
                                 const std::unordered_map<uint16_t, bool>& dynamic) {
  const dynamics::MotionCheckParams& P = params_.dynamics;
  const Eigen::Isometry3d T = other.pose();
  cv::Mat depth;
  for (const auto& [kf, d] : keyframe_depths_) {
    if (kf.get() == &other) depth = d;
  }
  // The points the other keyframe observes were judged with its own masks.
  std::unordered_set<const map::MapPoint*> seen;
  for (const map::MapPointPtr& mp : other.mapPoints()) {
    if (mp) seen.insert(mp.get());
  }
  size_t observed = 0;
  for (const map::MapPointPtr& mp : orphan.mapPoints()) {
    if (!mp || mp->isBad() || mp->firstKeyFrameId() != orphan.id() || seen.count(mp.get())) continue;
    const Eigen::Vector3d p_c = T * mp->position();
    if (p_c.z() < 0.1) continue;
    const Eigen::Vector2d uv = cam_.project(p_c);
    if (!cam_.inImage(uv.x(), uv.y())) continue;
    const Eigen::Vector2d raw = cam_.distort(uv);  // masks are on the raw image
    const int u = static_cast<int>(std::lround(raw.x())), v = static_cast<int>(std::lround(raw.y()));
    // The surface the other view saw around the point's pixel: the nearest
    // and farthest depth over 3 x 3 pixels of its half-resolution depth (6 px:
    // a corner on a depth edge, off by a pixel, is not judged by one side).
    float z_near = 0, z_far = 0;
    if (!depth.empty() && u >= 0 && v >= 0) {
      const int hu = u / 2, hv = v / 2;
      for (int y = std::max(hv - 1, 0); y <= std::min(hv + 1, depth.rows - 1); ++y) {
        for (int x = std::max(hu - 1, 0); x <= std::min(hu + 1, depth.cols - 1); ++x) {
          const float zz = depth.at<float>(y, x);
          if (!(zz > 0)) continue;
          z_near = z_near > 0 ? std::min(z_near, zz) : zz;
          z_far = std::max(z_far, zz);
        }
      }
    }
    const double z = p_c.z();
    auto margin = [&](double z2) { return 4.0 * (dynamics::depthSigma(z) + dynamics::depthSigma(z2)) + 0.05; };
    if (z_far > 0 && z - z_far > margin(z_far)) continue;  // hidden there (by a person, say): not judged
    bool d = z_near > 0 && z_near - z > margin(z_near);    // free space: what was there has gone
    if (!d && !labels.empty() && u >= 0 && v >= 0 && u < labels.cols && v < labels.rows) {
      const uint16_t l = labels.at<uint16_t>(v, u);  // on a moving (or undecided prior-dynamic) object
      const auto it = l ? dynamic.find(l) : dynamic.end();
      d = it != dynamic.end() && it->second;
    }
    if (d) {
      dynamics::observeMotion(*mp, true, P.alpha, P.beta, P.moving_threshold);
      ++observed;
    }
  }
  return observed;
}

void Tracker::releaseProvisional(const map::KeyFrame& kf) {
  for (const map::MapPointPtr& mp : kf.mapPoints()) {
    if (mp && mp->firstKeyFrameId() == kf.id()) mp->setProvisional(false);
  }
}

void Tracker::discardOutliers(map::Frame& f) const {
  for (size_t i = 0; i < f.size(); ++i) {
    if (f.outlier[i]) {
      f.map_points[i].reset();
      f.outlier[i] = 0;
    }
  }
}

void Tracker::followObjects(map::Frame& f, const detection::Segmentation& masks) {
  f.objects = associateObjects(masks, last_.objects, f.id);
}

std::vector<map::TrackedObject> Tracker::associateObjects(const detection::Segmentation& masks,
                                                          const std::vector<map::TrackedObject>& previous,
                                                          uint64_t frame_id) {
  std::vector<map::TrackedObject> objects;
  objects.reserve(masks.instances.size());
  for (const detection::Instance& in : masks.instances) {
    map::TrackedObject o;
    o.label = in.id;
    o.class_name = in.class_name;
    o.group = static_cast<uint8_t>(in.group);
    o.box = in.box;
    o.frame_id = frame_id;
    objects.push_back(o);
  }
  // The same object as before: same class and an overlap (IoU > 0.3) of the
  // box with the earlier box moved on by the object's velocity; pairs are
  // taken best overlap first over all objects. With unmoved boxes taken in
  // the masks' order, a seated person that a walker had hidden took the
  // walker's track (and its moving state) as the walker went on (synthetic
  // crowd_xyz: 34 of 177 decided frames of the seated person "moving").
  struct Pair {
    double iou;
    size_t cur, prev;
  };
  std::vector<Pair> pairs;
  for (size_t c = 0; c < objects.size(); ++c) {
    for (size_t k = 0; k < previous.size(); ++k) {
      const map::TrackedObject& p = previous[k];
      if (p.class_name != objects[c].class_name) continue;
      const double dt = frame_id > p.frame_id ? static_cast<double>(frame_id - p.frame_id) : 0.0;
      const cv::Rect predicted(cvRound(p.box.x + p.velocity.x * dt), cvRound(p.box.y + p.velocity.y * dt),
                               p.box.width, p.box.height);
      const double inter = (predicted & objects[c].box).area();
      const double iou = inter / (predicted.area() + objects[c].box.area() - inter);
      if (iou > 0.3) pairs.push_back({iou, c, k});
    }
  }
  std::stable_sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.iou > b.iou; });
  std::vector<char> cur_used(objects.size(), 0), prev_used(previous.size(), 0);
  for (const Pair& pr : pairs) {
    if (cur_used[pr.cur] || prev_used[pr.prev]) continue;
    cur_used[pr.cur] = prev_used[pr.prev] = 1;
    map::TrackedObject& o = objects[pr.cur];
    const map::TrackedObject& p = previous[pr.prev];
    o.track_id = p.track_id;
    o.state = p.state;
    o.outlier_ratio = p.outlier_ratio;
    if (frame_id > p.frame_id) {
      // Box centre motion per frame, smoothed: boxes of partly hidden
      // objects jump.
      const double dt = static_cast<double>(frame_id - p.frame_id);
      const cv::Point2f step((o.box.x + 0.5f * o.box.width - p.box.x - 0.5f * p.box.width) / dt,
                             (o.box.y + 0.5f * o.box.height - p.box.y - 0.5f * p.box.height) / dt);
      o.velocity = 0.5f * p.velocity + 0.5f * step;
    } else {
      o.velocity = p.velocity;
    }
  }
  for (size_t c = 0; c < objects.size(); ++c) {
    if (!cur_used[c]) objects[c].track_id = next_track_id_++;
  }
  return objects;
}

uint64_t Tracker::applyKeyFrameMasks(double stamp, const detection::Segmentation& masks,
                                     std::vector<map::TrackedObject>* objects_out) {
  ScopedTimer timer(timing_, "dynamics.late_keyframe_masks");
  std::lock_guard<std::mutex> lock(map_.mutex());
  map::KeyFramePtr kf;
  for (auto it = recent_keyframes_.rbegin(); it != recent_keyframes_.rend() && it - recent_keyframes_.rbegin() < 30; ++it) {
    if (std::abs((*it)->stamp() - stamp) < 1e-6) {
      kf = *it;
      break;
    }
  }
  if (!kf || masks.labels.empty()) return 0;
  const dynamics::MotionCheckParams& P = params_.dynamics;
  kf->assignInstances(masks.labels, P.mask_margin_px);
  const std::vector<map::TrackedObject> previous =
      masked_keyframes_.empty() ? std::vector<map::TrackedObject>() : masked_keyframes_.back()->objects;
  std::vector<map::TrackedObject> objects = associateObjects(masks, previous, kf->frameId());
  if (params_.dynamics_mode == DynamicsMode::kFull) {
    // Reference views: the earlier masked keyframes, newest first, at least
    // min_gap_frames older (their poses are the optimized ones by now).
    std::vector<ObjectView> views;
    for (auto it = masked_keyframes_.rbegin(); it != masked_keyframes_.rend(); ++it) {
      const map::KeyFrame* r = it->get();
      if (r->isBad() || kf->frameId() < r->frameId() + static_cast<uint64_t>(P.min_gap_frames)) continue;
      views.push_back({&r->features(), r->pose(), &r->objects});
    }
    decideObjects(kf->features(), kf->pose(), views, objects, 0);  // late: not for the motion log
  }
  kf->objects = objects;
  // The keyframe's observation of its points, now with the masks: a point
  // on a moving object (or an undecided prior-dynamic one) is observed d.
  // Without the masks in use (dynamics off or geometry only) nothing is
  // dropped: the keyframe timing must then be the same computation as
  // every frame without masks (it had dropped every undecided person).
  std::unordered_map<uint16_t, bool> dynamic;
  const bool semantic = params_.dynamics_mode == DynamicsMode::kSemanticOnly;
  const bool masks_used = masksUsed();
  for (size_t k = 0; masks_used && k < objects.size(); ++k) {
    const map::TrackedObject& o = objects[k];
    const bool prior = o.group == static_cast<uint8_t>(detection::ClassGroup::kPriorDynamic);
    dynamic[o.label] = semantic ? prior : (o.state == map::MotionState::kMoving ||
                                           (o.state == map::MotionState::kUnknown && prior));
  }
  std::vector<uint8_t>& excluded = kf->excludedFeatures();
  const features::FeatureSet& fs = kf->features();
  for (size_t i = 0; i < fs.size(); ++i) {
    const uint16_t l = fs.instance[i], b = fs.boundaryLabel(i);
    const bool d = (l && dynamic[l]) || (b && dynamic[b]);
    excluded[i] = d;
    const map::MapPointPtr& mp = kf->mapPoint(i);
    if (!mp || mp->isBad()) continue;
    if (!masks_used) continue;
    if (mp->firstKeyFrameId() == kf->id()) mp->masks_observed_kf = kf->id();
    observeFromMasks(*mp, d);
  }
  // Older keyframes still without masks will not get them: their points are
  // judged from this keyframe's view.
  while (params_.check_unsegmented_keyframes && !unsegmented_.empty() &&
         unsegmented_.front()->frameId() <= kf->frameId()) {
    const map::KeyFramePtr orphan = unsegmented_.front();
    unsegmented_.pop_front();
    if (orphan == kf || orphan->isBad()) continue;
    if (masks_used) {
      ScopedTimer t(timing_, "dynamics.unsegmented_check");
      if (checkUnsegmented(*orphan, *kf, masks.labels, dynamic) > 0) {
        if (record_checked_) checked_.push_back(orphan->id());
        indexKeyFrame(*orphan);
      }
    }
    releaseProvisional(*orphan);
    awaiting_masks_.erase(std::remove(awaiting_masks_.begin(), awaiting_masks_.end(), orphan), awaiting_masks_.end());
  }
  releaseProvisional(*kf);
  awaiting_masks_.erase(std::remove(awaiting_masks_.begin(), awaiting_masks_.end(), kf), awaiting_masks_.end());
  if (masks_used) indexKeyFrame(*kf);  // its people left out of its place now
  if (masks_used && (!last_masked_ || last_masked_->frameId() < kf->frameId())) {
    last_masked_ = kf;
    last_masked_labels_ = masks.labels;
    last_masked_dynamic_ = dynamic;
  }
  masked_keyframes_.push_back(kf);
  while (static_cast<int>(masked_keyframes_.size()) > std::max(2, P.window_frames)) masked_keyframes_.pop_front();
  if (objects_out) *objects_out = objects;
  return kf->id();
}

void Tracker::applyExclusion(map::Frame& f) const {
  auto& ex = f.features.excluded;
  std::fill(ex.begin(), ex.end(), 0);
  if (f.objects.empty()) return;
  std::unordered_map<uint16_t, const map::TrackedObject*> by_label;
  for (const auto& o : f.objects) by_label[o.label] = &o;
  const bool semantic = params_.dynamics_mode == DynamicsMode::kSemanticOnly;
  // Semantic-only drops every prior-dynamic object; the full system drops
  // moving objects and prior-dynamic ones it has not judged yet.
  auto dropped = [&](uint16_t l) {
    if (!l) return false;
    const auto it = by_label.find(l);
    if (it == by_label.end()) return false;
    const map::TrackedObject& o = *it->second;
    const bool prior_dynamic = o.group == static_cast<uint8_t>(detection::ClassGroup::kPriorDynamic);
    return semantic ? prior_dynamic
                    : (o.state == map::MotionState::kMoving || (o.state == map::MotionState::kUnknown && prior_dynamic));
  };
  // A corner on the edge between two objects goes with either one dropped.
  for (size_t i = 0; i < f.size(); ++i) {
    ex[i] = dropped(f.features.instance[i]) || dropped(f.features.boundaryLabel(i));
  }
  for (size_t i = 0; i < f.size(); ++i) {
    if (ex[i] && f.map_points[i]) f.map_points[i].reset();
  }
}

void Tracker::decideMotionStates(map::Frame& f) {
  // Reference views, best first (docs/architecture.md 5.2): the last keyframe, then the
  // window's frames, oldest first: a longer baseline shows slow motion
  // better; views closer than min_gap_frames in time are not used.
  std::vector<ObjectView> views;
  const uint64_t gap = static_cast<uint64_t>(params_.dynamics.min_gap_frames);
  if (last_keyframe_ && f.id >= last_keyframe_->frameId() + gap) {
    views.push_back({&last_keyframe_->features(), last_keyframe_->pose(), &last_keyframe_->objects});
  }
  for (const map::Frame& w : window_) {
    if (f.id >= w.id + gap && (!last_keyframe_ || w.id != last_keyframe_->frameId())) {
      views.push_back({&w.features, w.T_cw, &w.objects});
    }
  }
  decideObjects(f.features, f.T_cw, views, f.objects, f.id);
}

void Tracker::decideObjects(const features::FeatureSet& features, const Eigen::Isometry3d& T_cw,
                            const std::vector<ObjectView>& views, std::vector<map::TrackedObject>& objects,
                            uint64_t observed_frame) {
  const dynamics::MotionCheckParams& P = params_.dynamics;
  const bool observe = observer_ && observed_frame != 0;
  std::vector<dynamics::ReferenceView> refs(views.size());
  for (map::TrackedObject& o : objects) {
    for (size_t v = 0; v < views.size(); ++v) {
      refs[v] = {views[v].features, views[v].T_cw, 0};
      for (const auto& r : *views[v].objects) {
        if (r.track_id == o.track_id) refs[v].label = r.label;
      }
    }
    const dynamics::ObjectDecision d =
        dynamics::checkObject(features, T_cw, o.label, refs, cam_, scales_.scale, P, observe);
    if (d.view >= 0 && observe) observer_(observed_frame, o, d);
    if (d.view < 0 && d.suspicious) o.state = map::MotionState::kUnknown;
    if (d.view < 0) continue;  // no view had enough matches: the state stays
    o.outlier_ratio = d.outlier_ratio;
    o.state = d.moving ? map::MotionState::kMoving : map::MotionState::kStatic;
  }
}

void Tracker::updateMovingBeliefs(map::Frame& f, const cv::Mat& labels, const cv::Mat& depth_m) {
  const dynamics::MotionCheckParams& P = params_.dynamics;
  const DynamicsMode mode = params_.dynamics_mode;
  if (mode == DynamicsMode::kOff || mode == DynamicsMode::kSemanticOnly) return;
  // Points the keyframe tracks as static inliers: z = s. In geometry-only
  // mode the pose optimization's outliers are the dynamic observations.
  for (size_t i = 0; i < f.size(); ++i) {
    const map::MapPointPtr& mp = f.map_points[i];
    if (!mp || mp->numObservations() == 0) continue;
    dynamics::observeMotion(*mp, mode == DynamicsMode::kGeometryOnly && f.outlier[i], P.alpha, P.beta,
                            P.moving_threshold);
  }
  if (mode != DynamicsMode::kFull || labels.empty()) return;
  // Local-map points that now lie on a moving object (same depth as the
  // object at their projection, not merely hidden behind it): z = d.
  std::unordered_map<uint16_t, bool> moving;
  for (const auto& o : f.objects) moving[o.label] = o.state == map::MotionState::kMoving;
  for (const map::MapPointPtr& mp : local_points_) {
    if (mp->last_frame_seen == f.id) continue;
    const Eigen::Vector3d pc = f.T_cw * mp->position();
    if (pc.z() <= 0) continue;
    const Eigen::Vector2d uv = cam_.project(pc);
    const Eigen::Vector2d raw = cam_.distort(uv);  // masks are on the raw image
    const int u = static_cast<int>(std::lround(raw.x())), v = static_cast<int>(std::lround(raw.y()));
    if (u < 0 || v < 0 || u >= labels.cols || v >= labels.rows) continue;
    const uint16_t l = labels.at<uint16_t>(v, u);
    if (!l || !moving[l]) continue;
    const float z = depth_m.at<float>(v, u);
    if (z <= 0 || std::abs(z - pc.z()) > 3 * dynamics::depthSigma(z) + 0.05) continue;
    dynamics::observeMotion(*mp, true, P.alpha, P.beta, P.moving_threshold);
  }
}

io::Trajectory Tracker::frameTrajectory() const {
  io::Trajectory out;
  out.reserve(history_.size());
  for (const FrameRecord& r : history_) {
    const Eigen::Isometry3d T_cw = r.T_cr * r.reference->poseThroughTree();
    out.push_back({r.stamp, T_cw.inverse()});
  }
  return out;
}

io::Trajectory Tracker::keyframeTrajectory() const {
  io::Trajectory out;
  for (const map::KeyFramePtr& kf : map_.allKeyFrames()) {
    if (!kf->isBad()) out.push_back({kf->stamp(), kf->pose().inverse()});
  }
  return out;
}

}  // namespace geoyolo::tracking
