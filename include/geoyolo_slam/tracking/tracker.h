// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <deque>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/common/rotation.h"
#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/detection/segmentation.h"
#include "geoyolo_slam/dynamics/motion_check.h"
#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/io/trajectory_io.h"
#include "geoyolo_slam/map/frame.h"
#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/optimization/pose_optimizer.h"
#include "geoyolo_slam/place/keyframe_database.h"
#include "geoyolo_slam/place/vocabulary.h"

namespace geoyolo::tracking {

enum class TrackingState { kNotInitialized, kOk, kLost, kRelocalized };
std::string toString(TrackingState s);

/// How moving objects are handled (the ablation of issue 5).
enum class DynamicsMode {
  kOff,           ///< static-world SLAM: masks ignored
  kSemanticOnly,  ///< every prior-dynamic object dropped, no geometry
  kGeometryOnly,  ///< no masks: pose-optimization outliers feed the moving probability
  kFull           ///< masks + joint depth/epipolar check + moving probability
};
DynamicsMode parseDynamicsMode(const std::string& s);
std::string toString(DynamicsMode m);

struct TrackingParams {
  /// Static features with depth needed to start the map (ORB-SLAM: 500 of
  /// any kind; people are left out here, and a crowded first view of the
  /// Bonn crowd has 450 static ones).
  int min_init_features = 300;
  float motion_search_radius_px = 15;   ///< projection search against the last frame
  float local_map_radius_px = 3;        ///< projection search of the local map
  int min_inliers = 30;                 ///< local-map inliers for a tracked frame
  int min_inliers_after_reloc = 50;
  double close_depth_m = 3.0;           ///< "close" points: depth trusted like stereo
  /// Constant-velocity prior in pose optimization (sigma per frame of the
  /// deviation from the prediction; 0: none, ORB-SLAM's choice).
  double motion_prior_sigma_m = 0.0;
  double motion_prior_sigma_deg = 0.0;
  /// Weight of the newest frame-to-frame motion in the smoothed velocity
  /// that predicts the prior's pose (1: the last motion alone).
  double motion_prior_smoothing = 0.3;
  double frame_interval_s = 1.0 / 30.0;  ///< the camera's (1 / fps): the prior's unit of time
  int max_frames_between_keyframes = 30;
  int min_frames_between_keyframes = 0;
  /// Lockstep mode runs local mapping inline, so it is always idle when asked;
  /// it counts as busy for this many frames after a keyframe, about the time
  /// local mapping needs in real time (keeps the keyframe rate realistic).
  int lockstep_mapping_busy_frames = 0;
  float keyframe_ref_ratio = 0.75f;     ///< new keyframe when tracked < ratio * reference's points
  int min_new_points = 100;             ///< closest points created per keyframe at least
  int relocalization_candidates = 20;   ///< most recent keyframes tried after a loss
  /// With a vocabulary (setVocabulary): the keyframes of the whole map most
  /// like the lost frame, from the keyframe database, tried before the
  /// recent ones (a place left long ago is found again).
  int relocalization_database_candidates = 10;
  /// A new map after this many frames lost in a row (0: relocalize only),
  /// started from the current frame at the last tracked pose: ORB-SLAM's
  /// reset of a young map, here without discarding the frames before.
  int restart_after_lost_frames = 5;
  size_t max_local_keyframes = 80;
  DynamicsMode dynamics_mode = DynamicsMode::kFull;
  /// Real-time mode: masks come only for keyframes and after them
  /// (applyKeyFrameMasks), so a keyframe's moving-probability observation
  /// waits for its masks instead of being made blind.
  bool late_keyframe_masks = false;
  /// Real-time mode: the points a keyframe creates stay out of tracking and
  /// BA until its masks come, at most this many frames (0: used at once).
  int provisional_points_frames = 15;
  /// Real-time mode: the points local mapping triangulates from a keyframe
  /// whose masks are due wait for them too (tracking leaves them out; they
  /// are used once the masks have judged them, as its own new points).
  bool provisional_triangulated = true;
  /// Points local mapping makes from a keyframe after its masks came (it
  /// lags behind them in the live graph) get that keyframe's observation
  /// when they reach tracking (Tracker::observeLatePoints).
  bool observe_late_points = true;
  /// Split or threaded local mapping answers a keyframe some frames after
  /// it (120 ms in median live, 4 frames): the frames tracked meanwhile were
  /// posed against the map before its local BA. When the answer comes, they
  /// are optimized again against the same points where the BA put them
  /// (Tracker::refineRecentFrames); their published poses stay as they were.
  bool refine_recent_frames = true;
  /// At the end of a run every frame is posed again against the map as it
  /// is then (Tracker::refineAllFrames); its matches are kept until then.
  bool refine_final_frames = true;
  /// The frames whose matches wait for the end, at most (1800: 60 s at
  /// 30 Hz, 25-50 MB): an older one is posed again as it leaves, its
  /// points long out of local BA's window.
  int refine_final_kept_frames = 1800;
  /// In that pass a frame is held near its pose through its reference
  /// keyframe with these sigmas (those of bonn.yaml's motion prior), with
  /// the motion prior or without: frames whose points disagree after a
  /// loop's fusion slid off without it (synthetic sitting_loop, 0.06 m), and
  /// the share-of-inliers guard it replaces kept the bad poses of frames
  /// whose walker points had been culled (crowd_xyz). 0: no hold.
  double refine_final_sigma_m = 0.02;
  double refine_final_sigma_deg = 1.0;
  /// While local mapping is busy, a keyframe that tracking needs (a weak
  /// track, or max_frames_between_keyframes) is made only while fewer than
  /// this many keyframes wait besides the one it works on (ORB-SLAM3: 3);
  /// -1: no bound.
  int busy_mapping_max_queued = -1;
  /// Real-time mode: new points wait for the masks only while people may be
  /// in view: the newest masked keyframe (at most provisional_points_frames
  /// old) had a moving or undecided prior-dynamic object. Off: always.
  bool provisional_only_with_people = true;
  /// Real-time mode: a keyframe whose masks do not come in time (the
  /// detector was busy and took a newer one, or the masks were lost) has the
  /// points it created judged from the nearest keyframe whose masks came
  /// (Tracker::checkUnsegmented) instead of being used as they are.
  bool check_unsegmented_keyframes = true;
  dynamics::MotionCheckParams dynamics;
};

/// Per-frame outcome.
struct TrackingResult {
  TrackingState state = TrackingState::kNotInitialized;
  bool tracked = false;          ///< a pose was estimated for this frame
  bool keyframe = false;         ///< the frame became a keyframe
  uint64_t keyframe_id = 0;      ///< its id, when it did
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
  int features = 0, inliers = 0;
  int excluded = 0;              ///< features left out as on moving or undecided objects
  std::vector<map::TrackedObject> objects;  ///< objects in view with their motion states
};

/// ORB-SLAM-style RGB-D tracking: map initialisation from the first frame
/// with depth, constant-velocity prediction + projection search against the
/// last frame (with temporary depth points), fallback to appearance matching
/// against the reference keyframe, local-map tracking, robust pose-only
/// optimization, keyframe decision, relocalization by PnP + RANSAC.
///
/// Runs in the caller's thread; it hands keyframes to a sink (the local
/// mapper inline or its queue, or a ROS publisher) and never waits for them.
class Tracker {
 public:
  using KeyFrameSink = std::function<void(const map::KeyFramePtr&)>;
  /// How many keyframes handed to local mapping it has not finished (0: idle).
  using BacklogQuery = std::function<size_t()>;

  Tracker(map::Map& map, const camera::PinholeCamera& cam, const features::OrbParams& orb,
          const TrackingParams& params, TimingLog* timing = nullptr);

  void setKeyFrameSink(KeyFrameSink sink, BacklogQuery mapping_backlog);

  /// Place recognition (docs/loop_closing.md): every keyframe's static
  /// features go into a keyframe database over this vocabulary (again when
  /// its masks come), and relocalization asks it for the keyframes most like
  /// the lost frame. Without one, relocalization tries the recent keyframes
  /// only. Call before the first frame.
  void setVocabulary(std::shared_ptr<const place::Vocabulary> vocabulary);
  /// The keyframe database (null without a vocabulary). Under the map lock.
  const place::KeyFrameDatabase* keyFrameDatabase() const { return database_.get(); }
  /// Relocalizations whose keyframe came from the database and not from the
  /// recent keyframes.
  size_t databaseRelocalizations() const { return database_relocalizations_; }

  /// Tracks one frame: BGR8 (or grey) colour, CV_32F depth in metres and,
  /// optionally, the frame's instance masks.
  TrackingResult track(const cv::Mat& image, const cv::Mat& depth_m, double stamp,
                       const detection::Segmentation* masks = nullptr);

  /// Real-time mode (docs/architecture.md 5, 6): the masks of an earlier keyframe,
  /// found by its stamp among the recent ones. Its objects are followed from
  /// the previous masked keyframe (class + box IoU) and checked against the
  /// earlier masked keyframes (joint depth/epipolar test, window search); the
  /// motion states are stored on the keyframe and its map points get their
  /// Bayesian observation (moving, or undecided prior-dynamic: d; else s), so
  /// frames tracked from now on leave moving points out. Returns the
  /// keyframe id, or 0 when no recent keyframe has this stamp (the frame was
  /// not a keyframe, or masks came too late). Takes the map lock.
  ///
  /// Keyframes made before it whose masks have not come never get them (the
  /// detector takes the newest image; a link may lose them): the points they
  /// created are checked against these masks instead (checkUnsegmented).
  uint64_t applyKeyFrameMasks(double stamp, const detection::Segmentation& masks,
                              std::vector<map::TrackedObject>* objects = nullptr);

  /// With recording on (the split nodes: those beliefs go to local
  /// mapping), the ids of keyframes whose points' beliefs checkUnsegmented
  /// changed since the last call. Call with the map lock held.
  void setRecordCheckedKeyFrames(bool on) { record_checked_ = on; }
  std::vector<uint64_t> takeCheckedKeyFrames() { return std::exchange(checked_, {}); }

  /// Every object decision of the per-frame / keyframe check, with the
  /// residuals of its matches (for calibrating the thresholds; off when unset).
  using MotionCheckObserver =
      std::function<void(uint64_t frame_id, const map::TrackedObject& object, const dynamics::ObjectDecision& d)>;
  void setMotionCheckObserver(MotionCheckObserver observer) { observer_ = std::move(observer); }

  /// After a saved map was loaded into the (empty) map, before the first
  /// frame: its keyframes become the relocalization candidates and enter the
  /// keyframe database, and tracking starts lost. It waits to relocalize in
  /// the saved map: no new map is started before (it would be anchored at
  /// the saved map's origin, wherever the camera is). Returns the keyframes
  /// adopted; throws geoyolo::Error when tracking has started or the map has
  /// no keyframe.
  size_t adoptLoadedMap();
  /// Localization only: no keyframe is made and no map is started after a
  /// loss; the map is left as it is.
  void setLocalizationOnly(bool on) { localization_only_ = on; }
  bool localizationOnly() const { return localization_only_; }

  /// Real-time mode: the point was first seen by a keyframe whose masks are
  /// due, and tracking leaves it out until they come
  /// (TrackingParams::provisional_triangulated; tracking's own new points are
  /// MapPoint::isProvisional as well). Under the map lock.
  bool awaitsMasks(const map::MapPoint& mp) const;

  /// Local mapping's answer for a keyframe made at frame `after_frame_id`
  /// reached the map: the frames tracked after it (at most the last
  /// kRefinedFrames) are posed again against the points they matched, where
  /// they are now, from their pose through their reference keyframe and with
  /// the motion prior's strength around it (TrackingParams::
  /// refine_recent_frames). Changes frameTrajectory() and the last frame the
  /// motion model starts from. Call under the map lock. Returns how many.
  size_t refineRecentFrames(uint64_t after_frame_id);
  static constexpr size_t kRefinedFrames = 30;
  /// At the end of a run (SlamSystem::finish): every tracked frame that is
  /// not a keyframe is posed again the same way against the map as it is
  /// now (TrackingParams::refine_final_frames). Under the map lock, with
  /// local mapping stopped. Returns how many.
  size_t refineAllFrames();

  TrackingState state() const { return state_; }
  const features::ScaleInfo& scales() const { return scales_; }
  const map::Frame& lastFrame() const { return last_; }

  /// Camera-to-world pose of every tracked frame, through its reference
  /// keyframe's current (optimized) pose. Call under the map lock or when
  /// local mapping is stopped.
  io::Trajectory frameTrajectory() const;
  io::Trajectory keyframeTrajectory() const;

  size_t framesLost() const { return frames_lost_; }
  size_t relocalizations() const { return relocalizations_; }
  /// New maps started after a loss (restart_after_lost_frames).
  size_t restarts() const { return restarts_; }
  /// Lost long enough for a new map: the next frame with enough static
  /// features starts one (with real-time masks: a frame given its masks).
  bool restartDue() const {
    return state_ == TrackingState::kLost && params_.restart_after_lost_frames > 0 && !localization_only_ &&
           !awaiting_loaded_map_ &&
           lost_in_row_ >= static_cast<size_t>(params_.restart_after_lost_frames);
  }

 private:
  /// The first keyframe of a map from the static features of f with depth:
  /// at the origin (the first map) or, after a loss, at the last tracked pose.
  bool startMap(map::Frame& f, bool after_loss);
  bool trackWithMotionModel(map::Frame& f);
  bool trackReferenceKeyFrame(map::Frame& f);
  bool trackLocalMap(map::Frame& f, int& inliers);
  bool relocalize(map::Frame& f);
  void updateLastFrame();
  void collectLocalMap(const map::Frame& f);
  /// Points local mapping made from a masked keyframe after its masks had
  /// come (it lags behind them in the live graph) get that keyframe's
  /// observation now, as if they had been there. Scans only when points
  /// were added since the last scan. Returns how many.
  size_t observeLatePoints(uint64_t frame_id);
  /// A keyframe's observation of one of its points from its masks: d on a
  /// moving or undecided prior-dynamic object, else s (semantic-only: d only).
  void observeFromMasks(map::MapPoint& mp, bool dynamic) const;
  bool needNewKeyFrame(const map::Frame& f, int inliers) const;
  map::KeyFramePtr createKeyFrame(map::Frame& f);
  /// Whether people may be in view (TrackerParams::provisional_only_with_people).
  bool peopleMayBeInView(uint64_t frame_id) const;
  void discardOutliers(map::Frame& f) const;
  /// Drops the matches pose optimization flagged; returns the inliers on map points.
  int dropOutlierMatches(map::Frame& f) const;
  /// A map point from keypoint i's depth, observed by kf, added to the map.
  map::MapPointPtr newMapPoint(const map::KeyFramePtr& kf, size_t i, const Eigen::Isometry3d& T_wc);
  // Dynamic objects (docs/architecture.md 5, 6).
  void followObjects(map::Frame& f, const detection::Segmentation& masks);
  /// Objects of `masks` (seen in frame `frame_id`), each with the track id
  /// and state of the same object in `previous` (class, IoU > 0.3 with its box
  /// moved on by its velocity), or a new track id.
  std::vector<map::TrackedObject> associateObjects(const detection::Segmentation& masks,
                                                   const std::vector<map::TrackedObject>& previous,
                                                   uint64_t frame_id);
  void applyExclusion(map::Frame& f) const;
  /// The dynamics mode uses the masks (full, semantic only).
  bool masksUsed() const {
    return params_.dynamics_mode == DynamicsMode::kFull || params_.dynamics_mode == DynamicsMode::kSemanticOnly;
  }
  void decideMotionStates(map::Frame& f);
  /// A view to check objects against: features, pose and its objects (for the labels by track id).
  struct ObjectView {
    const features::FeatureSet* features;
    Eigen::Isometry3d T_cw;
    const std::vector<map::TrackedObject>* objects;
  };
  /// Decides the motion state of each object seen in `features` at T_cw
  /// against the views in order (the first with enough matches decides);
  /// the observer, if any, hears of it as frame observed_frame (0: not told).
  void decideObjects(const features::FeatureSet& features, const Eigen::Isometry3d& T_cw,
                     const std::vector<ObjectView>& views, std::vector<map::TrackedObject>& objects,
                     uint64_t observed_frame);
  void updateMovingBeliefs(map::Frame& f, const cv::Mat& labels, const cv::Mat& depth_m);

  map::Map& map_;
  const camera::PinholeCamera& cam_;
  TrackingParams params_;
  TimingLog* timing_;
  features::OrbExtractor extractor_;
  features::ScaleInfo scales_;
  KeyFrameSink sink_;
  MotionCheckObserver observer_;
  BacklogQuery mapping_backlog_;
  size_t mappingBacklog() const { return mapping_backlog_ ? mapping_backlog_() : 0; }

  TrackingState state_ = TrackingState::kNotInitialized;
  uint64_t next_frame_id_ = 1;
  map::Frame last_;
  map::KeyFramePtr last_keyframe_;
  map::KeyFramePtr reference_;
  std::vector<map::KeyFramePtr> recent_keyframes_;
  Eigen::Isometry3d velocity_ = Eigen::Isometry3d::Identity();
  bool velocity_valid_ = false;
  /// The constant-velocity prediction of the frame being tracked, when the
  /// motion model tracked it (motion_prior_sigma_*).
  bool has_prior_ = false;
  optimization::PosePrior prior_;
  /// The motion per camera frame (rotation vector, translation; frames the
  /// graph dropped counted by their stamps), smoothed over recent frames: the
  /// prior's prediction, so that one frame's error is not extrapolated into
  /// the next frame's prior.
  Vector6d smoothed_velocity_ = Vector6d::Zero();
  bool smoothed_valid_ = false;
  const optimization::PosePrior* motionPrior() const { return has_prior_ ? &prior_ : nullptr; }
  uint64_t last_reloc_frame_ = 0;
  std::vector<map::KeyFrame*> local_keyframes_;
  std::vector<map::MapPointPtr> local_points_;
  std::vector<map::MapPointPtr> temporary_points_;
  std::deque<map::Frame> window_;  ///< recent frames for the following dynamic window
  std::deque<map::KeyFramePtr> masked_keyframes_;  ///< real-time mode: keyframes whose masks came, newest last
  uint64_t late_scan_points_added_ = 0;  ///< map_.pointsAdded() at the last observeLatePoints scan
  std::deque<map::KeyFramePtr> awaiting_masks_;    ///< real-time mode: keyframes with provisional points
  /// Real-time mode: keyframes whose masks have not come (yet), oldest first;
  /// checked against a newer keyframe's masks when those come first.
  std::deque<map::KeyFramePtr> unsegmented_;
  /// The newest keyframe whose masks came, with its labels and its objects'
  /// exclusion (what a keyframe whose masks do not come in time is judged by).
  map::KeyFramePtr last_masked_;
  cv::Mat last_masked_labels_;
  std::unordered_map<uint16_t, bool> last_masked_dynamic_;
  /// The newest keyframes whose new points wait for their masks (all of
  /// them unless provisional_only_with_people found nobody in view).
  std::deque<uint64_t> points_wait_;
  bool record_checked_ = false;
  std::vector<uint64_t> checked_;  ///< see takeCheckedKeyFrames
  /// The depth images (half resolution) of the newest keyframes made while
  /// masks were due: what checkUnsegmented compares a point's depth with.
  struct KeyframeDepth {
    map::KeyFramePtr kf;
    cv::Mat depth;
  };
  static constexpr size_t kKeptKeyframeDepths = 12;  ///< 0.3 MB each at 640 x 480
  std::deque<KeyframeDepth> keyframe_depths_;
  /// Releases the provisional points kf created (its masks came, or never will).
  static void releaseProvisional(const map::KeyFrame& kf);
  /// The points `orphan` created, seen from `other` (the nearest keyframe
  /// whose masks came, later or earlier): one in front of the surface
  /// `other` sees at its pixel (free space: what was there has gone), or at
  /// that surface's depth on a moving (or undecided prior-dynamic) object,
  /// is observed d; one behind the surface there (hidden) is not judged.
  /// Returns how many were observed d.
  size_t checkUnsegmented(const map::KeyFrame& orphan, const map::KeyFrame& other, const cv::Mat& labels,
                          const std::unordered_map<uint16_t, bool>& dynamic);
  int next_track_id_ = 1;
  std::shared_ptr<const place::Vocabulary> vocabulary_;
  std::unique_ptr<place::KeyFrameDatabase> database_;
  size_t database_relocalizations_ = 0;
  /// Puts kf's static features (place::staticFeatures) into the database, or replaces them.
  void indexKeyFrame(const map::KeyFrame& kf);

  struct FrameRecord {
    double stamp;
    map::KeyFramePtr reference;
    Eigen::Isometry3d T_cr;  // camera pose relative to the reference keyframe
    /// Its inlier matches, kept for refineAllFrames (refine_final_frames).
    std::vector<optimization::PoseObservation> observations;
  };
  std::vector<FrameRecord> history_;
  /// history_ indices of the frames whose matches are kept for
  /// refineAllFrames, oldest first; at most refine_final_kept_frames (older ones are
  /// posed again as they leave, their points settled).
  std::deque<size_t> final_pending_;
  /// The matches of the newest tracked frames (a ring of kRefinedFrames,
  /// reused), for refineRecentFrames.
  struct RecentFrame {
    uint64_t frame_id = 0;
    size_t history_index = 0;
    std::vector<optimization::PoseObservation> observations;
  };
  std::vector<RecentFrame> recent_frames_;
  size_t recent_next_ = 0;  ///< the ring's slot written next
  /// `collected`: f's matches, already gathered for refineAllFrames.
  void keepRecentFrame(const map::Frame& f, const std::vector<optimization::PoseObservation>* collected);
  void collectObservations(const map::Frame& f, std::vector<optimization::PoseObservation>& out) const;
  /// Poses h again against `observations` (see refineRecentFrames), held
  /// near its pose through its reference keyframe by the motion prior or,
  /// in the pass at the end (`final_pass`), by refine_final_sigma_*; false
  /// when fewer than min_inliers of its points are left: its pose stays.
  bool reposeFrame(FrameRecord& h, std::vector<optimization::PoseObservation>& observations,
                   bool final_pass = false) const;
  /// The constant-velocity prior's sigmas (motion_prior_sigma_*) over a gap
  /// of `frames` camera frames (at least one); false when the prior is off.
  bool motionPriorSigmas(double frames, optimization::PosePrior& prior) const;
  size_t frames_lost_ = 0, relocalizations_ = 0, restarts_ = 0;
  size_t lost_in_row_ = 0;
  size_t map_keyframes_ = 0;  ///< keyframes made in the current map (since its anchor)
  bool localization_only_ = false;
  bool awaiting_loaded_map_ = false;  ///< a loaded map, not relocalized in yet
};

}  // namespace geoyolo::tracking
