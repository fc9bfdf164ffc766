// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/system/frame_pipeline.h"

#include <algorithm>
#include <cmath>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/detection/mask_source.h"

namespace geoyolo::system {

MaskTiming parseMaskTiming(const std::string& s) {
  if (s == "none") return MaskTiming::kNone;
  if (s == "every-frame") return MaskTiming::kEveryFrame;
  if (s == "keyframes") return MaskTiming::kKeyframesLate;
  throw Error("unknown mask timing '" + s + "' (none, every-frame, keyframes)");
}

std::string toString(MaskTiming t) {
  switch (t) {
    case MaskTiming::kNone: return "none";
    case MaskTiming::kEveryFrame: return "every-frame";
    case MaskTiming::kKeyframesLate: return "keyframes";
  }
  return "none";
}

FramePipeline::FramePipeline(SlamSystem& slam, const Params& params) : slam_(slam), params_(params) {
  if (params_.masks_timeout_frames < 1) throw Error("masks timeout must be at least 1 frame");
}

void FramePipeline::configure(SlamConfig& config, MaskTiming timing) {
  config.tracking.late_keyframe_masks = timing == MaskTiming::kKeyframesLate;
}

tracking::TrackingResult FramePipeline::processFrame(const cv::Mat& bgr, cv::Mat& depth_m, double stamp,
                                                     const detection::Segmentation* masks) {
  const bool own_masks = params_.timing == MaskTiming::kEveryFrame && masks && !masks->labels.empty();
  if (own_masks) {
    ScopedTimer t(&slam_.timing(), "detection.depth_completion");
    detection::completeDepthInMasks(depth_m, masks->labels);
  }
  // Real-time masks: the first map, and a new one after a loss, are built
  // from a frame with its own masks. Before the first map the frames wait;
  // after a loss they go on to relocalization while the candidate waits.
  const bool late = params_.timing == MaskTiming::kKeyframesLate;
  const bool first_map = late && slam_.tracker().state() == tracking::TrackingState::kNotInitialized;
  const bool new_map = late && slam_.tracker().restartDue();
  bool request = false, wait = false, blind = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.frames;
    const bool expired =
        init_.pending && stats_.frames > init_.frame + static_cast<size_t>(params_.masks_timeout_frames);
    if (((first_map && stats_.init_blind == 0) || new_map) && !init_.pending) {
      init_ = {true, stamp, bgr.clone(), depth_m.clone(), stats_.frames};
      request = true;
      wait = first_map;
    } else if ((first_map || new_map) && init_.pending) {
      wait = first_map && !expired;
      if (expired) {
        init_ = InitCandidate{};  // its masks never came: the map is built from this frame as it is
        if (first_map) ++stats_.init_blind;
        else ++stats_.restarts_blind;
        blind = new_map;
      }
    } else if (init_.pending && !first_map) {
      // Relocalized while a new map's candidate waited: its masks are not needed.
      dropped_candidate_ = init_.stamp;
      init_ = InitCandidate{};
      ++stats_.restart_candidates_dropped;
    }
  }
  if (wait) {  // not tracked: the map waits for the candidate's masks
    if (request && request_) request_(stamp, bgr);
    tracking::TrackingResult waiting;
    waiting.state = slam_.tracker().state();  // not initialized, or lost
    return waiting;
  }
  static const detection::Segmentation kNoMasks;  // a new map built blind: masks that found nothing
  const tracking::TrackingResult r =
      slam_.processFrame(bgr, depth_m, stamp, own_masks ? masks : (blind ? &kNoMasks : nullptr));
  std::vector<KeyframeOutput> ready;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (r.keyframe) {
      ++stats_.keyframes;
      KeyframeOutput out{r, stamp, bgr, depth_m, own_masks ? masks->labels : cv::Mat(), false};
      if (params_.timing == MaskTiming::kKeyframesLate) {
        out.bgr = bgr.clone();  // the caller's buffers are reused before the masks come
        out.depth_m = depth_m.clone();
        awaiting_.push_back({std::move(out), stats_.frames});
        request = true;
      } else {
        ready.push_back(std::move(out));
      }
    }
    if (stats_.frames > static_cast<size_t>(params_.masks_timeout_frames)) {
      release(ready, stats_.frames - static_cast<size_t>(params_.masks_timeout_frames));
    }
  }
  if (request && request_) request_(stamp, bgr);
  if (sink_) {
    for (const KeyframeOutput& k : ready) sink_(k);
  }
  return r;
}

void FramePipeline::release(std::vector<KeyframeOutput>& out, size_t older_than_frame) {
  while (!awaiting_.empty() && awaiting_.front().frame <= older_than_frame) {
    awaiting_.front().out.masks_missing = true;
    out.push_back(std::move(awaiting_.front().out));
    awaiting_.pop_front();
    ++stats_.keyframes_without_masks;
  }
}

bool FramePipeline::initializeFromMasks(double stamp, const detection::Segmentation& masks, uint64_t& id) {
  InitCandidate c;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!init_.pending || std::abs(init_.stamp - stamp) > 1e-6) return false;
    c = std::move(init_);
    init_ = InitCandidate{};
    const tracking::TrackingState state = slam_.tracker().state();
    if (state != tracking::TrackingState::kNotInitialized && !slam_.tracker().restartDue()) {
      // A new map's candidate, but tracking relocalized since: the frame,
      // older than the ones tracked, must not be tracked now.
      ++stats_.restart_candidates_dropped;
      id = 0;
      return true;
    }
  }
  id = 0;
  if (masks.labels.size() != c.bgr.size()) return true;  // unusable: the next frame is the next candidate
  detection::completeDepthInMasks(c.depth_m, masks.labels);
  const tracking::TrackingResult r = slam_.processFrame(c.bgr, c.depth_m, stamp, &masks);
  if (!r.keyframe) return true;  // too few static features: the next frame is the next candidate
  // The tracker registers it as a masked keyframe (the reference of later checks).
  std::vector<map::TrackedObject> applied;
  id = slam_.addKeyFrameMasks(stamp, masks, &applied);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.keyframes;
    ++stats_.masks_applied;
  }
  if (sink_) sink_(KeyframeOutput{r, stamp, c.bgr, c.depth_m, masks.labels, false});
  return true;
}

uint64_t FramePipeline::addKeyframeMasks(double stamp, const detection::Segmentation& masks,
                                         std::vector<map::TrackedObject>* objects) {
  uint64_t init_id = 0;
  if (initializeFromMasks(stamp, masks, init_id)) return init_id;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (std::abs(stamp - dropped_candidate_) < 1e-6) return 0;  // counted in restart_candidates_dropped
  }
  KeyframeOutput out;
  bool released = false;  // the dense feed had the keyframe without masks
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = std::find_if(awaiting_.begin(), awaiting_.end(),
                                 [stamp](const Awaiting& a) { return std::abs(a.out.stamp - stamp) < 1e-6; });
    if (it == awaiting_.end()) {
      released = true;
    } else if (masks.labels.size() != it->out.bgr.size()) {
      ++stats_.masks_unmatched;
      return 0;
    } else {
      // How late the masks came, in frames tracked since their keyframe (a
      // count, kept in the timing table beside the stages).
      slam_.timing().add("detection.mask_delay_frames", static_cast<double>(stats_.frames - it->frame));
      out = std::move(it->out);
      awaiting_.erase(it);
    }
  }
  // Masks later than the dense feed's timeout (a starved detector) still
  // decide the keyframe's objects and its points' moving probability.
  std::vector<map::TrackedObject> applied;
  const uint64_t id = slam_.addKeyFrameMasks(stamp, masks, &applied);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (id == 0) ++stats_.masks_unmatched;
    else if (released) ++stats_.masks_after_release;
    else ++stats_.masks_applied;
  }
  if (objects) *objects = applied;
  if (released) return id;
  if (id != 0) {
    out.result.objects = applied;
    out.labels = masks.labels;
    ScopedTimer t(&slam_.timing(), "detection.depth_completion");
    detection::completeDepthInMasks(out.depth_m, out.labels);
  } else {
    out.masks_missing = true;  // the tracker no longer knows the keyframe: no labels without states
  }
  if (sink_) sink_(out);
  return id;
}

void FramePipeline::flush() {
  std::vector<KeyframeOutput> ready;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    release(ready, static_cast<size_t>(-1));
  }
  if (sink_) {
    for (const KeyframeOutput& k : ready) sink_(k);
  }
}

FramePipeline::Stats FramePipeline::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

}  // namespace geoyolo::system
