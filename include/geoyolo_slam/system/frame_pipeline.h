// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <deque>
#include <functional>
#include <mutex>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "geoyolo_slam/detection/segmentation.h"
#include "geoyolo_slam/system/slam_system.h"

namespace geoyolo::system {

/// When instance masks reach tracking (docs/architecture.md 2, 5).
enum class MaskTiming {
  kNone,          ///< no masks: static-world tracking, keyframes handed on at once
  kEveryFrame,    ///< each frame is tracked with its own masks (the caller waits for detection)
  kKeyframesLate  ///< tracking never waits: keyframes are segmented and their masks applied when they come
};
MaskTiming parseMaskTiming(const std::string& s);  ///< none | every-frame | keyframes
std::string toString(MaskTiming t);

/// A keyframe as the dense mapper and the keyframe topic take it: the tracking
/// result (motion states of its objects included) with the images it was
/// judged on and its instance labels (empty when its masks never came).
struct KeyframeOutput {
  tracking::TrackingResult result;
  double stamp = 0;
  cv::Mat bgr, depth_m, labels;
  bool masks_missing = false;  ///< kKeyframesLate: released after the timeout without masks
};

/// The per-frame chain, the same in the runner (`geoyolo_run`, and so
/// `bench tracking`) and the SLAM node: depth completion inside the masks, tracking, the keyframe hand-off
/// to segmentation, late keyframe masks and the dense feed. Lockstep and real
/// time are the same computation; only who delivers the masks and when
/// differs (the runner after a fixed number of frames, the ROS node when the
/// detection node answers).
///
/// Threading: processFrame() and addKeyframeMasks() may come from different
/// threads (ROS callbacks); the keyframes awaiting masks have their own lock,
/// the sinks are called outside it.
class FramePipeline {
 public:
  struct Params {
    MaskTiming timing = MaskTiming::kKeyframesLate;
    /// kKeyframesLate: a keyframe whose masks have not come after this many
    /// frames goes to the dense feed without them (counted, never silently).
    int masks_timeout_frames = 30;
  };
  /// kKeyframesLate: a keyframe's image to segment (publish it, or run the detector).
  using SegmentRequest = std::function<void(double stamp, const cv::Mat& bgr)>;
  using KeyframeSink = std::function<void(const KeyframeOutput&)>;

  struct Stats {
    size_t frames = 0, keyframes = 0;
    size_t masks_applied = 0;          ///< late masks applied to their keyframe
    size_t masks_after_release = 0;    ///< masks after the dense feed's timeout: applied to tracking only
    size_t masks_unmatched = 0;        ///< masks whose stamp is no keyframe's (tracking's or waiting)
    size_t keyframes_without_masks = 0;///< released by the timeout or at the end
    size_t init_blind = 0;             ///< the map was built without masks (they never came)
    size_t restarts_blind = 0;         ///< new maps after a loss built without masks
    size_t restart_candidates_dropped = 0;  ///< relocalized before a new map's masks came
  };

  FramePipeline(SlamSystem& slam, const Params& params);

  /// What the tracker must know of the timing, set in the config the
  /// SlamSystem is built from (late masks: a keyframe's moving-probability
  /// observation waits for them).
  static void configure(SlamConfig& config, MaskTiming timing);

  void setSegmentRequest(SegmentRequest request) { request_ = std::move(request); }
  void setKeyframeSink(KeyframeSink sink) { sink_ = std::move(sink); }

  /// One frame (BGR8, CV_32F metres; depth is completed in place inside the
  /// masks). `masks`: this frame's own masks in kEveryFrame mode, ignored
  /// otherwise.
  tracking::TrackingResult processFrame(const cv::Mat& bgr, cv::Mat& depth_m, double stamp,
                                        const detection::Segmentation* masks);

  /// kKeyframesLate: the masks of a keyframe, by its image stamp. They are
  /// applied to it (motion states, its points' moving probability) and the
  /// keyframe goes to the dense feed with them. Returns the keyframe id, or
  /// 0 when no keyframe waiting for masks has this stamp.
  uint64_t addKeyframeMasks(double stamp, const detection::Segmentation& masks,
                            std::vector<map::TrackedObject>* objects = nullptr);

  /// End of the run: keyframes still waiting go to the dense feed without masks.
  void flush();

  Stats stats() const;
  SlamSystem& slam() { return slam_; }

 private:
  struct Awaiting {
    KeyframeOutput out;
    size_t frame;  ///< frames_ when it was made
  };
  void release(std::vector<KeyframeOutput>& out, size_t older_than_frame);
  /// kKeyframesLate, before the map exists or when tracking has been lost
  /// long enough for a new one (Tracker::restartDue): the frame to build it
  /// from waits for its own masks (people in view must not anchor the map).
  /// Before the first map the frames in between are not tracked; after a
  /// loss they go on to relocalization, and the candidate is dropped when one
  /// succeeds. After the timeout the map is built blind from the frame then.
  struct InitCandidate {
    bool pending = false;
    double stamp = 0;
    cv::Mat bgr, depth_m;
    size_t frame = 0;
  };
  InitCandidate init_;
  double dropped_candidate_ = -1;  ///< stamp of the last candidate dropped (its masks are ignored)
  bool initializeFromMasks(double stamp, const detection::Segmentation& masks, uint64_t& id);

  SlamSystem& slam_;
  Params params_;
  SegmentRequest request_;
  KeyframeSink sink_;
  mutable std::mutex mutex_;  ///< awaiting_ and stats_
  std::deque<Awaiting> awaiting_;
  Stats stats_;
};

}  // namespace geoyolo::system
