// SPDX-License-Identifier: GPL-3.0-or-later
// The SLAM core end to end on synthetic sequences rendered in memory, map
// point culling, and bad input.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/detection/mask_source.h"
#include "geoyolo_slam/io/trajectory_io.h"
#include "geoyolo_slam/io/tum_dataset.h"
#include "geoyolo_slam/synth/sequence.h"
#include "geoyolo_slam/eval/trajectory_eval.h"
#include "geoyolo_slam/mapping/local_mapper.h"
#include "geoyolo_slam/mapping/mapping_server.h"
#include "geoyolo_slam/system/frame_pipeline.h"
#include "geoyolo_slam/system/slam_system.h"
#include "geoyolo_slam/synth/renderer.h"
#include "geoyolo_slam/synth/scene.h"
#include "test_support.h"

using namespace geoyolo;

namespace {

/// A scenario of the generator by name (another seed: the same layout with other textures).
synth::SyntheticScene sceneNamed(const std::string& scenario, uint32_t seed = 1) {
  synth::SceneContent content;
  synth::CameraMotion motion;
  synth::parseScenario(scenario, content, motion);
  return synth::SyntheticScene(content, motion, seed);
}

/// Renders frame i of a scenario (30 fps) with the sensor model.
void renderFrame(const synth::SyntheticScene& scene, int i, cv::Mat& bgr, cv::Mat& depth) {
  const double t = i / 30.0;
  const synth::RenderedView v = synth::renderView(scene.boxesAt(t), scene.cameraPose(t), camera::Intrinsics{});
  synth::applySensorModel(v, synth::SensorModel{}, 1, static_cast<uint32_t>(i), bgr, depth);
}

struct RunOutcome {
  size_t frames = 0, tracked = 0;
  double ate = -1;
  size_t keyframes = 0;
};

/// `edit` changes the config; frames for which `dropped` is true are never
/// given to the system (a live graph busy when they came).
RunOutcome runSynthetic(const std::string& scenario, int frames, system::MappingMode mode,
                        const std::function<void(system::SlamConfig&)>& edit = {},
                        const std::function<bool(int)>& dropped = {}) {
  const synth::SyntheticScene scene = sceneNamed(scenario);
  system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  if (edit) edit(config);
  system::SlamSystem slam(config, mode);
  io::Trajectory gt;
  RunOutcome out;
  for (int i = 0; i < frames; ++i) {
    if (dropped && dropped(i)) continue;
    const double t = i / 30.0;
    const synth::RenderedView v = synth::renderView(scene.boxesAt(t), scene.cameraPose(t), camera::Intrinsics{});
    cv::Mat bgr, depth;
    synth::applySensorModel(v, synth::SensorModel{}, 1, static_cast<uint32_t>(i), bgr, depth);
    const auto r = slam.processFrame(bgr, depth, 100.0 + t);
    gt.push_back({100.0 + t, scene.cameraPose(t)});
    ++out.frames;
    out.tracked += r.tracked;
  }
  slam.finish();
  const io::Trajectory est = slam.frameTrajectory();
  out.keyframes = slam.map().numActiveKeyFrames();
  if (est.size() >= 3) out.ate = eval::evaluateTrajectory(gt, est, {}).ate.rmse;
  return out;
}

}  // namespace

TEST(Slam, StaticWorldXyzIsTrackedToMillimetres) {
  const RunOutcome r = runSynthetic("empty_xyz", 120, system::MappingMode::kLockstep);
  EXPECT_EQ(r.tracked, r.frames) << "every frame tracked";
  EXPECT_GT(r.keyframes, 3u);
  EXPECT_GE(r.ate, 0.0);
  EXPECT_LT(r.ate, 0.01);
}

TEST(Slam, RotatingCameraWithStillPeopleInThreadedMode) {
  const RunOutcome r = runSynthetic("sitting_rpy", 90, system::MappingMode::kThreaded);
  EXPECT_GE(r.tracked, r.frames - 1);
  EXPECT_GE(r.ate, 0.0);
  EXPECT_LT(r.ate, 0.02);
}

TEST(Slam, AMotionPriorSpansTheFramesALiveGraphDropped) {
  // A live graph busy with detection drops frames: gaps of 1 to 4 frames
  // between the frames it tracks. The constant-velocity prior must predict
  // over the real gap (the stamps), not one frame: a strong prior (5 mm,
  // 0.25 deg per frame) keeps the accuracy of the run without it. Measured:
  // 0.0051 m without, 0.0053 m with it; predicting one frame whatever the
  // gap: 0.0100 m.
  auto dropped = [](int i) { return i % 7 == 2 || i % 7 == 3 || i % 11 == 5 || (i % 13 >= 9 && i > 40); };
  auto prior = [](system::SlamConfig& c) {
    c.tracking.motion_prior_sigma_m = 0.005;
    c.tracking.motion_prior_sigma_deg = 0.25;
  };
  const RunOutcome without = runSynthetic("empty_halfsphere", 150, system::MappingMode::kLockstep, {}, dropped);
  const RunOutcome with = runSynthetic("empty_halfsphere", 150, system::MappingMode::kLockstep, prior, dropped);
  std::printf("%zu of 150 frames given: ATE %.4f m without the prior, %.4f m with it\n", with.frames, without.ate,
              with.ate);
  EXPECT_EQ(with.tracked, with.frames);
  EXPECT_GE(with.ate, 0.0);
  EXPECT_LT(with.ate, 1.3 * without.ate + 0.001);
  EXPECT_LT(with.ate, 0.01);
}

TEST(Slam, AllZeroDepthNeverInitialisesAndNeverCrashes) {
  const system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  system::SlamSystem slam(config, system::MappingMode::kLockstep);
  const cv::Mat bgr(480, 640, CV_8UC3, cv::Scalar(40, 90, 160));
  cv::Mat textured;
  cv::randu(textured = bgr.clone(), 0, 255);
  const cv::Mat zero_depth(480, 640, CV_32FC1, cv::Scalar(0));
  for (int i = 0; i < 3; ++i) {
    const auto r = slam.processFrame(textured, zero_depth, 1.0 + i);
    EXPECT_FALSE(r.tracked);
    EXPECT_EQ(r.state, tracking::TrackingState::kNotInitialized);
  }
  // An empty (black) image: no features, still no crash.
  const auto r = slam.processFrame(cv::Mat::zeros(480, 640, CV_8UC3), zero_depth, 5.0);
  EXPECT_FALSE(r.tracked);
  EXPECT_TRUE(slam.frameTrajectory().empty());
}

TEST(Slam, LostTrackingRelocalizesByPnPAgainstTheKeyframes) {
  // Map a static room for 90 frames, lose tracking on 5 blank frames, then
  // come back 0.7 s later (the motion model and the last frame are useless
  // there): relocalization must find the pose against the keyframes.
  const synth::SyntheticScene scene = sceneNamed("empty_xyz");
  const system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  system::SlamSystem slam(config, system::MappingMode::kLockstep);
  const Eigen::Isometry3d first = scene.cameraPose(0.0);
  cv::Mat bgr, depth;
  for (int i = 0; i < 90; ++i) {
    renderFrame(scene, i, bgr, depth);
    ASSERT_TRUE(slam.processFrame(bgr, depth, 100.0 + i / 30.0).tracked) << "frame " << i;
  }
  const cv::Mat blank = cv::Mat::zeros(480, 640, CV_8UC3), no_depth = cv::Mat::zeros(480, 640, CV_32FC1);
  for (int i = 90; i < 95; ++i) {
    const auto r = slam.processFrame(blank, no_depth, 100.0 + i / 30.0);
    EXPECT_FALSE(r.tracked);
    EXPECT_EQ(r.state, tracking::TrackingState::kLost);
  }
  int first_back = -1;
  for (int i = 111; i < 140; ++i) {
    renderFrame(scene, i, bgr, depth);
    const auto r = slam.processFrame(bgr, depth, 100.0 + i / 30.0);
    if (first_back < 0 && r.tracked) {
      first_back = i;
      EXPECT_EQ(r.state, tracking::TrackingState::kRelocalized);
      // The map frame is the first camera's: compare with the true pose there.
      const Eigen::Isometry3d truth = first.inverse() * scene.cameraPose(i / 30.0);
      const Eigen::Isometry3d err = truth.inverse() * r.T_wc;
      const double angle_deg = Eigen::AngleAxisd(err.linear()).angle() * 180.0 / M_PI;
      std::printf("relocalized at frame %d: position error %.4f m, rotation error %.3f deg\n", i,
                  err.translation().norm(), angle_deg);
      EXPECT_LT(err.translation().norm(), 0.03);
      EXPECT_LT(angle_deg, 1.0);
    }
    if (first_back >= 0 && i > first_back) EXPECT_EQ(r.state, tracking::TrackingState::kOk) << "frame " << i;
  }
  ASSERT_GE(first_back, 0) << "never relocalized";
  EXPECT_LE(first_back, 113) << "relocalization took more than 3 frames";
  EXPECT_EQ(slam.tracker().relocalizations(), 1u);
  EXPECT_EQ(slam.tracker().framesLost(), static_cast<size_t>(5 + first_back - 111));
}

TEST(Slam, LostWhereNoKeyframeRelocalizesStartsANewMapAtTheLastPose) {
  // Map a room for 60 frames, lose tracking on 8 blank frames, then come
  // back in a room no keyframe has seen (the same layout, other textures:
  // another seed). Relocalization cannot succeed there. With
  // restart_after_lost_frames a new map starts at the last tracked pose and
  // tracks the new room; without it every later frame stays lost.
  const synth::SyntheticScene a = sceneNamed("empty_xyz"), b = sceneNamed("empty_xyz", 7);
  // Local mapping inline, and on a replica (the local_mapping node's way).
  for (const auto& [restart_after, remote] : {std::pair{0, false}, {5, false}, {5, true}}) {
    SCOPED_TRACE("restart_after_lost_frames " + std::to_string(restart_after) + (remote ? ", replica" : ""));
    system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
    config.tracking.restart_after_lost_frames = restart_after;
    system::SlamSystem slam(config, remote ? system::MappingMode::kRemote : system::MappingMode::kLockstep);
    mapping::MappingServer server(slam.camera(), config.orb, config.mapping);
    if (remote) {
      slam.setRemoteMapping(
          [&](const mapping::KeyFramePacket& packet) { slam.applyMapUpdate(server.process(packet)); }, true);
    }
    cv::Mat bgr, depth;
    Eigen::Isometry3d last = Eigen::Isometry3d::Identity();
    for (int i = 0; i < 60; ++i) {
      renderFrame(a, i, bgr, depth);
      const auto r = slam.processFrame(bgr, depth, 100.0 + i / 30.0);
      ASSERT_TRUE(r.tracked) << "frame " << i;
      last = r.T_wc;
    }
    const cv::Mat blank = cv::Mat::zeros(480, 640, CV_8UC3), no_depth = cv::Mat::zeros(480, 640, CV_32FC1);
    for (int i = 60; i < 68; ++i) EXPECT_FALSE(slam.processFrame(blank, no_depth, 100.0 + i / 30.0).tracked);
    int tracked = 0, start = -1;
    Eigen::Isometry3d start_pose = Eigen::Isometry3d::Identity();
    double worst = 0;  // motion since the new map's first frame, against the truth
    for (int i = 68; i < 128; ++i) {
      renderFrame(b, i, bgr, depth);
      const auto r = slam.processFrame(bgr, depth, 100.0 + i / 30.0);
      if (!r.tracked) continue;
      ++tracked;
      if (start < 0) {
        start = i;
        start_pose = r.T_wc;
        EXPECT_TRUE(r.keyframe) << "the new map's first keyframe";
      }
      const Eigen::Isometry3d est = start_pose.inverse() * r.T_wc;
      const Eigen::Isometry3d truth = b.cameraPose(start / 30.0).inverse() * b.cameraPose(i / 30.0);
      worst = std::max(worst, (truth.inverse() * est).translation().norm());
    }
    slam.finish();
    if (restart_after == 0) {
      EXPECT_EQ(tracked, 0) << "relocalized into a room no keyframe has seen";
      EXPECT_EQ(slam.tracker().restarts(), 0u);
      continue;
    }
    EXPECT_EQ(slam.tracker().restarts(), 1u);
    EXPECT_EQ(start, 68) << "the first frame with enough static features starts the new map";
    EXPECT_EQ(tracked, 60);
    EXPECT_LT((last.inverse() * start_pose).translation().norm(), 1e-9) << "the new map starts at the last pose";
    EXPECT_LT(worst, 0.02) << "the new map tracks the new room";
    // Its first keyframe anchors it: bundle adjustment left it where it began.
    for (map::Map* m : {&slam.map(), remote ? &server.map() : nullptr}) {
      if (!m) continue;
      size_t anchors = 0;
      for (const map::KeyFramePtr& kf : m->keyframes()) {
        if (!kf->isAnchor()) continue;
        ++anchors;
        if (kf->id() != 1) EXPECT_LT((kf->pose() * start_pose).translation().norm(), 1e-9);
      }
      EXPECT_EQ(anchors, 2u) << "keyframe 1 and the new map's first" << (m == &slam.map() ? "" : " (local mapping's map)");
    }
    EXPECT_EQ(slam.frameTrajectory().size(), 120u) << "the old map's frames are kept";
  }
}

TEST(Slam, InRealTimeANewMapAfterALossWaitsForItsFramesMasks) {
  // As the first map does: people in view must not anchor a new one. After a
  // loss the pipeline asks for a candidate frame's masks and builds the new
  // map from it when they come; the frames in between go on to
  // relocalization (a success drops the candidate). After the timeout the
  // new map is built blind, counted.
  const synth::SyntheticScene a = sceneNamed("empty_xyz"), b = sceneNamed("empty_xyz", 7);
  enum Case { kMasksCome, kMasksNeverCome, kBackInTheMappedRoom };
  for (const Case c : {kMasksCome, kMasksNeverCome, kBackInTheMappedRoom}) {
    SCOPED_TRACE(c == kMasksCome ? "masks come 4 frames late" : c == kMasksNeverCome ? "masks never come" : "relocalizes");
    // Back in the mapped room the masks come at once: after the frame that
    // relocalized, before the next one.
    const int delay = c == kBackInTheMappedRoom ? 0 : 4;
    system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
    system::FramePipeline::configure(config, system::MaskTiming::kKeyframesLate);
    system::SlamSystem slam(config, system::MappingMode::kLockstep);
    const int timeout = 10;
    system::FramePipeline pipeline(slam, {system::MaskTiming::kKeyframesLate, timeout});
    std::deque<double> requests;
    pipeline.setSegmentRequest([&](double stamp, const cv::Mat&) { requests.push_back(stamp); });
    detection::Segmentation nothing;  // the rooms hold no objects
    nothing.labels = cv::Mat::zeros(480, 640, CV_16UC1);
    cv::Mat bgr, depth;
    auto step = [&](const synth::SyntheticScene& scene, int i) {
      renderFrame(scene, i, bgr, depth);
      const auto r = pipeline.processFrame(bgr, depth, 100.0 + i / 30.0, nullptr);
      // Masks answer each request `delay` frames later (the first map's too).
      while (c != kMasksNeverCome && !requests.empty() && requests.front() <= 100.0 + (i - delay) / 30.0 + 1e-9) {
        pipeline.addKeyframeMasks(requests.front(), nothing);
        requests.pop_front();
      }
      return r;
    };
    for (int i = 0; i < 60; ++i) step(a, i);
    ASSERT_EQ(slam.tracker().state(), tracking::TrackingState::kOk);
    const cv::Mat blank = cv::Mat::zeros(480, 640, CV_8UC3), no_depth = cv::Mat::zeros(480, 640, CV_32FC1);
    for (int i = 60; i < 65; ++i) {  // 5 frames lost: a new map is due
      cv::Mat d = no_depth.clone();
      EXPECT_FALSE(pipeline.processFrame(blank, d, 100.0 + i / 30.0, nullptr).tracked);
    }
    ASSERT_TRUE(slam.tracker().restartDue());
    int first_tracked = -1;
    for (int i = 65; i < 110; ++i) {
      const auto r = step(c == kBackInTheMappedRoom ? a : b, i);
      if (first_tracked < 0 && !r.tracked) EXPECT_EQ(r.state, tracking::TrackingState::kLost) << "frame " << i;
      if (r.tracked && first_tracked < 0) first_tracked = i;
    }
    EXPECT_EQ(slam.tracker().state(), tracking::TrackingState::kOk);
    const auto stats = pipeline.stats();
    EXPECT_EQ(stats.masks_unmatched, 0u);
    const io::Trajectory traj = slam.frameTrajectory();
    for (size_t k = 1; k < traj.size(); ++k) {
      ASSERT_GT(traj[k].stamp, traj[k - 1].stamp) << "a frame tracked twice or out of order";
    }
    switch (c) {
      case kMasksCome:
        // Frame 65 is the candidate; its masks come after frame 69, which
        // relocalization could not place; 70 is tracked in the new map.
        EXPECT_EQ(slam.tracker().restarts(), 1u);
        EXPECT_EQ(first_tracked, 70);
        EXPECT_EQ(stats.restarts_blind, 0u);
        break;
      case kMasksNeverCome:
        EXPECT_EQ(slam.tracker().restarts(), 1u);
        EXPECT_EQ(first_tracked, 65 + timeout + 1) << "built blind after the timeout";
        EXPECT_EQ(stats.restarts_blind, 1u);
        break;
      case kBackInTheMappedRoom:
        EXPECT_EQ(slam.tracker().restarts(), 0u);
        EXPECT_EQ(slam.tracker().relocalizations(), 1u);
        EXPECT_EQ(first_tracked, 65) << "relocalized at once, not held for the candidate's masks";
        EXPECT_EQ(stats.restart_candidates_dropped, 1u) << "its masks came after the relocalization";
        break;
    }
  }
}

TEST(MapPointCulling, RecentPointRules) {
  features::FeatureSet none;
  none.keypoints.resize(2);
  auto kf1 = std::make_shared<map::KeyFrame>(1, 1, 0.0, none, std::vector<map::MapPointPtr>(2), Eigen::Isometry3d::Identity());
  auto kf2 = std::make_shared<map::KeyFrame>(2, 5, 0.2, none, std::vector<map::MapPointPtr>(2), Eigen::Isometry3d::Identity());
  // Matched often, seen by two keyframes: kept.
  map::MapPoint good(1, Eigen::Vector3d(0, 0, 2), kf1.get());
  good.addObservation(kf1.get(), 0);
  good.addObservation(kf2.get(), 0);
  good.increaseVisible(9);
  good.increaseFound(7);
  EXPECT_FALSE(mapping::shouldCullRecentPoint(good, 3));
  // Predicted visible in 10 frames, matched in 2: a wrong match.
  map::MapPoint rarely(2, Eigen::Vector3d(0, 0, 2), kf1.get());
  rarely.addObservation(kf1.get(), 1);
  rarely.addObservation(kf2.get(), 1);
  rarely.increaseVisible(9);
  rarely.increaseFound(1);
  EXPECT_TRUE(mapping::shouldCullRecentPoint(rarely, 2));
  // One keyframe only: fine right after creation, culled two keyframes later.
  map::MapPoint lonely(3, Eigen::Vector3d(0, 0, 2), kf1.get());
  lonely.addObservation(kf1.get(), 1);
  EXPECT_FALSE(mapping::shouldCullRecentPoint(lonely, 2));
  EXPECT_TRUE(mapping::shouldCullRecentPoint(lonely, 3));
}


// Tracking and local mapping as two replicas exchanging keyframe and
// map-update packets (the tracking and local_mapping nodes) must give the
// shared-map system's trajectory, and after every update the two maps must
// agree on keyframes, associations, covisibility and points (tracking
// counters included: local mapping's fusions add them up).
// With the back-end factors on (docs/backend.md), local mapping's replica
// must make the same factors as the shared map: the keyframe packets carry
// the objects and instance labels the segments need, and the epipolar links
// come from local mapping's own matching.
void twoReplicasTrackLikeOneSharedMap(bool backend) {
  const synth::SyntheticScene scene = sceneNamed("sitting_xyz");
  system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  config.mapping.ba.rigid_segments = config.mapping.ba.epipolar = backend;
  config.mapping.ba.rigid_prior_dynamic = backend;  // the seated person too: more segments to agree on
  system::SlamSystem shared(config, system::MappingMode::kLockstep);
  system::SlamSystem tracking(config, system::MappingMode::kRemote);
  mapping::MappingServer server(tracking.camera(), config.orb, config.mapping);
  size_t updates = 0, packet_points = 0, counter_mismatches = 0, compared_points = 0;
  std::string first_difference;
  tracking.setRemoteMapping(
      [&](const mapping::KeyFramePacket& packet) {
        packet_points += packet.new_points.size();
        const mapping::MapUpdatePacket update = server.process(packet);
        tracking.applyMapUpdate(update);
        ++updates;
        std::lock_guard<std::mutex> a(tracking.map().mutex()), b(server.map().mutex());
        const std::string d = mapping::replicaDifference(tracking.map(), server.map(), packet.id, true);
        if (first_difference.empty() && !d.empty()) first_difference = "after keyframe " + std::to_string(packet.id) + ": " + d;
        for (const map::MapPointPtr& mp : server.map().mapPoints()) {
          const map::MapPointPtr other = tracking.map().mapPointById(mp->id());
          if (!other) continue;
          ++compared_points;
          counter_mismatches += other->visibleCount() != mp->visibleCount() || other->foundCount() != mp->foundCount();
        }
      },
      true);
  io::Trajectory gt;
  if (!backend) {
    for (int i = 0; i < 150; ++i) {
      cv::Mat bgr, depth;
      renderFrame(scene, i, bgr, depth);
      const double stamp = 100.0 + i / 30.0;
      shared.processFrame(bgr, depth, stamp);
      const auto r = tracking.processFrame(bgr, depth, stamp);
      EXPECT_TRUE(r.tracked) << "frame " << i;
      gt.push_back({stamp, scene.cameraPose(i / 30.0)});
    }
  } else {
    // Segments need objects: a written sequence and its truth masks.
    synth::SequenceOptions o;
    o.scenario = "walking_xyz";
    o.frames = 150;
    o.out_dir = test::makeTempDir("replicas_backend");
    synth::generateSequence(o);
    io::TumDatasetReader reader(o.out_dir, {config.camera.max_association_dt_s, config.camera.depth});
    detection::OracleMaskSource oracle(o.out_dir);
    gt = io::readTumTrajectory(o.out_dir + "/groundtruth.txt");
    for (size_t i = 0; i < reader.size(); ++i) {
      const io::RgbdFrame f = reader.load(i);
      const detection::Segmentation seg = oracle.masksFor(f.bgr, f.rgb_path);
      shared.processFrame(f.bgr, f.depth_m, f.stamp, &seg);
      const auto r = tracking.processFrame(f.bgr, f.depth_m, f.stamp, &seg);
      EXPECT_TRUE(r.tracked || i < 2) << "frame " << i;
    }
  }
  shared.finish();
  tracking.finish();  // both trajectories posed again as a run's end does
  ASSERT_GT(updates, 4u);
  EXPECT_EQ(tracking.lastKeyFrameAnswered(), tracking.lastKeyFrameSent());
  EXPECT_GT(packet_points, 1000u) << "keyframes carry the points tracking made";
  EXPECT_EQ(first_difference, "");
  EXPECT_EQ(counter_mismatches, 0u) << "tracking counters, fusions included";
  const io::Trajectory a = shared.frameTrajectory(), b = tracking.frameTrajectory();
  ASSERT_EQ(a.size(), b.size());
  double max_diff = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    max_diff = std::max(max_diff, (a[i].pose.translation() - b[i].pose.translation()).norm());
  }
  EXPECT_LT(max_diff, 1e-3) << "same trajectory as the shared map within numerical noise";
  EXPECT_LT(eval::evaluateTrajectory(gt, b, {}).ate.rmse, 0.01);
  std::printf("replicated: %zu updates, max pose difference to the shared map %.2e m, counters differ on %zu of %zu\n",
              updates, max_diff, counter_mismatches, compared_points);
  const mapping::LocalMapper::BackendTotals& totals = server.localMapper().backendTotals();
  if (backend) {
    EXPECT_GT(totals.rigid, totals.solves) << "the seated person gives segments";
    EXPECT_GT(totals.epipolar, 0u);
    std::printf("back-end: %lu BAs, %lu rigid-segment and %lu epipolar factors\n",
                static_cast<unsigned long>(totals.solves), static_cast<unsigned long>(totals.rigid),
                static_cast<unsigned long>(totals.epipolar));
  } else {
    EXPECT_EQ(totals.rigid + totals.epipolar, 0u);
  }
}

TEST(Replication, TwoReplicasTrackLikeOneSharedMap) { twoReplicasTrackLikeOneSharedMap(false); }

TEST(Replication, TwoReplicasAgreeWithTheBackEndFactorsOn) { twoReplicasTrackLikeOneSharedMap(true); }

// Local mapping dies at frame 20 (nothing answers from then on) and a new
// one starts at frame 50 from tracking's snapshot, as a respawned
// local_mapping node does. Tracking must notice the silence, go on making
// keyframes on its replica, and after the snapshot the two replicas must
// agree exactly again while the run goes on.
TEST(Replication, ARestartedLocalMappingCarriesOnFromTrackingsSnapshot) {
  const synth::SyntheticScene scene = sceneNamed("sitting_halfsphere");
  const system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  system::SlamSystem undisturbed(config, system::MappingMode::kLockstep);
  system::SlamSystem tracking(config, system::MappingMode::kRemote);
  tracking.setRemoteMappingTimeout(0.05);
  auto first = std::make_unique<mapping::MappingServer>(tracking.camera(), config.orb, config.mapping);
  mapping::MappingServer second(tracking.camera(), config.orb, config.mapping);
  mapping::MappingServer* alive = first.get();
  std::string first_difference;
  size_t compared = 0, dropped = 0;
  tracking.setRemoteMapping(
      [&](const mapping::KeyFramePacket& packet) {
        if (!alive) {
          ++dropped;  // sent into the void: nobody listens
          return;
        }
        ASSERT_TRUE(alive->follows(packet.id)) << "keyframe " << packet.id << " after " << alive->lastKeyFrame();
        tracking.applyMapUpdate(alive->process(packet));
        std::lock_guard<std::mutex> a(tracking.map().mutex()), b(alive->map().mutex());
        const std::string d = mapping::replicaDifference(tracking.map(), alive->map(), packet.id, true);
        if (first_difference.empty() && !d.empty()) first_difference = "after keyframe " + std::to_string(packet.id) + ": " + d;
        compared += alive == &second;
      },
      true);
  io::Trajectory gt;
  uint64_t sent_at_death = 0, sent_at_restart = 0;
  bool lost_seen = false;
  for (int i = 0; i < 150; ++i) {
    if (i == 20) {
      first.reset();  // killed: its map is gone with it
      alive = nullptr;
      sent_at_death = tracking.lastKeyFrameSent();
    }
    if (i == 50) {
      EXPECT_GT(dropped, 0u) << "keyframes were made while local mapping was gone";
      sent_at_restart = tracking.lastKeyFrameSent();
      const mapping::MapSnapshot snap = tracking.mapSnapshot();
      EXPECT_EQ(snap.newestKeyFrame(), sent_at_restart);
      second.load(snap);
      alive = &second;
      std::lock_guard<std::mutex> a(tracking.map().mutex()), b(second.map().mutex());
      EXPECT_EQ(mapping::replicaDifference(tracking.map(), second.map(), snap.newestKeyFrame(), true), "")
          << "the loaded replica is tracking's";
      EXPECT_EQ(mapping::replicaDifference(second.map(), tracking.map(), snap.newestKeyFrame(), true), "");
    }
    cv::Mat bgr, depth;
    renderFrame(scene, i, bgr, depth);
    const double stamp = 100.0 + i / 30.0;
    undisturbed.processFrame(bgr, depth, stamp);
    const auto r = tracking.processFrame(bgr, depth, stamp);
    EXPECT_TRUE(r.tracked) << "frame " << i;
    gt.push_back({stamp, scene.cameraPose(i / 30.0)});
    if (i >= 20 && i < 50) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      lost_seen = lost_seen || tracking.remoteMappingHealth().lost;
    }
  }
  undisturbed.finish();
  const system::SlamSystem::RemoteMappingHealth h = tracking.remoteMappingHealth();
  EXPECT_TRUE(lost_seen) << "50 ms without an answer while keyframes waited";
  EXPECT_FALSE(h.lost);
  EXPECT_EQ(h.losses, 1u);
  EXPECT_EQ(h.resyncs, 1u);
  EXPECT_GT(h.lost_s, 0.05);
  EXPECT_GT(sent_at_restart, sent_at_death + 1) << "tracking made keyframes alone";
  EXPECT_GT(tracking.lastKeyFrameSent(), sent_at_restart) << "keyframes after the restart";
  EXPECT_EQ(tracking.lastKeyFrameAnswered(), tracking.lastKeyFrameSent());
  EXPECT_EQ(second.loads(), 1u);
  EXPECT_GE(compared, 1u) << "the restarted replica answered";
  EXPECT_EQ(first_difference, "");
  const double ate = eval::evaluateTrajectory(gt, tracking.frameTrajectory(), {}).ate.rmse;
  const double ate_undisturbed = eval::evaluateTrajectory(gt, undisturbed.frameTrajectory(), {}).ate.rmse;
  std::printf("local mapping gone for frames 20-49 (%zu keyframes unanswered, %.2f s lost), restarted from a snapshot "
              "of %lu keyframes: ATE %.4f m (undisturbed %.4f m)\n", dropped, h.lost_s,
              static_cast<unsigned long>(sent_at_restart), ate, ate_undisturbed);
  // Within 2x of the undisturbed run, or 1 cm (the undisturbed one is a few mm).
  EXPECT_LT(ate, std::max(2 * ate_undisturbed, 0.01));
}

// A snapshot that does not hold together is refused whole.
TEST(Replication, ABadSnapshotIsRefusedAndTheServerWaitsForAGoodOne) {
  const synth::SyntheticScene scene = sceneNamed("sitting_halfsphere");
  const system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  system::SlamSystem tracking(config, system::MappingMode::kRemote);
  tracking.setRemoteMapping([](const mapping::KeyFramePacket&) {}, false);
  for (int i = 0; i < 60; ++i) {
    cv::Mat bgr, depth;
    renderFrame(scene, i, bgr, depth);
    tracking.processFrame(bgr, depth, 100.0 + i / 30.0);
  }
  const mapping::MapSnapshot good = tracking.mapSnapshot();
  ASSERT_GE(good.keyframes.size(), 2u);
  ASSERT_GT(good.points.size(), 100u);
  mapping::MappingServer server(tracking.camera(), config.orb, config.mapping);
  EXPECT_FALSE(server.follows(good.newestKeyFrame() + 1)) << "a fresh server cannot take keyframe " << good.newestKeyFrame() + 1;
  auto refused = [&](mapping::MapSnapshot bad, const std::string& why) {
    EXPECT_THROW(server.load(bad), Error) << why;
    EXPECT_EQ(server.map().allKeyFrames().size(), 0u) << why;
    EXPECT_EQ(server.lastKeyFrame(), 0u) << why;
  };
  mapping::MapSnapshot bad = good;
  bad.statuses.pop_back();
  refused(bad, "a status short");
  bad = good;
  bad.keyframes[1].point_ids[0] = 999999999;
  refused(bad, "an unknown point");
  bad = good;
  bad.graph[1].parent = 12345;
  refused(bad, "an unknown parent");
  bad = good;
  std::swap(bad.keyframes[0], bad.keyframes[1]);
  refused(bad, "keyframes out of order");
  bad = good;
  bad.points[0].position.x() = std::nan("");
  refused(bad, "a NaN point");
  server.load(good);
  EXPECT_EQ(server.lastKeyFrame(), good.newestKeyFrame());
  EXPECT_TRUE(server.follows(good.newestKeyFrame() + 1));
  std::lock_guard<std::mutex> a(tracking.map().mutex()), b(server.map().mutex());
  EXPECT_EQ(mapping::replicaDifference(tracking.map(), server.map(), good.newestKeyFrame(), true), "");
}

TEST(Replication, BadPacketsAreRefusedAndTheMapSurvives) {
  const synth::SyntheticScene scene = sceneNamed("empty_xyz");
  const system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  system::SlamSystem tracking(config, system::MappingMode::kRemote);
  std::vector<mapping::KeyFramePacket> packets;
  tracking.setRemoteMapping([&](const mapping::KeyFramePacket& p) { packets.push_back(p); }, false);
  for (int i = 0; i < 60; ++i) {
    cv::Mat bgr, depth;
    renderFrame(scene, i, bgr, depth);
    tracking.processFrame(bgr, depth, 100.0 + i / 30.0);
  }
  ASSERT_GE(packets.size(), 1u);
  EXPECT_EQ(tracking.lastKeyFrameAnswered(), 0u) << "nothing answered yet";
  mapping::MappingServer server(tracking.camera(), config.orb, config.mapping);
  mapping::KeyFramePacket truncated = packets[0];
  truncated.point_ids.pop_back();
  EXPECT_THROW(server.process(truncated), Error);
  mapping::KeyFramePacket nan_pose = packets[0];
  nan_pose.T_cw.translation().x() = std::nan("");
  EXPECT_THROW(server.process(nan_pose), Error);
  mapping::KeyFramePacket bad_point = packets[0];
  bad_point.new_points.at(0).feature = 1u << 30;
  EXPECT_THROW(server.process(bad_point), Error);
  EXPECT_EQ(server.map().allKeyFrames().size(), 0u) << "a refused packet leaves no keyframe behind";
  const mapping::MapUpdatePacket u = server.process(packets[0]);
  EXPECT_EQ(u.keyframe_id, packets[0].id);
  EXPECT_THROW(server.process(packets[0]), Error) << "the same keyframe twice";
  // An update naming keyframes and points the replica never had is applied
  // to what it knows, without a crash.
  mapping::MapUpdatePacket stray = u;
  stray.keyframe_id = 999;
  stray.keyframes.push_back({999, std::vector<int64_t>(10, 12345)});
  stray.poses.emplace_back(999, Eigen::Isometry3d::Identity());
  stray.culled_keyframes.push_back(998);
  stray.erased_points.push_back({777777, 888888, 1, 1});
  EXPECT_NO_THROW(tracking.applyMapUpdate(stray));
  EXPECT_EQ(tracking.lastKeyFrameAnswered(), 999u);
}

namespace {

struct LateRun {
  double ate = -1;
  size_t tracked = 0, refined_updates = 0;
  size_t late = 0;           ///< frames tracked while an answer was due
  size_t in_flight_max = 0;  ///< keyframes sent and not answered, at most
  size_t keyframes = 0;      ///< sent in all
};

/// The split graph with local mapping answering `delay` frames after each
/// keyframe, applied between frames as the tracking node's callback does
/// (deterministic). `edit` changes the config (refine_recent_frames is
/// `refine`); `at_end` sees both replicas once every answer is in.
LateRun runLateAnswers(const std::string& scenario, int frames, int delay, bool refine,
                       const std::function<void(system::SlamConfig&)>& edit = {},
                       const std::function<void(system::SlamSystem&, mapping::MappingServer&)>& at_end = {}) {
  const synth::SyntheticScene scene = sceneNamed(scenario);
  system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  config.tracking.refine_recent_frames = refine;
  if (edit) edit(config);
  system::SlamSystem tracking(config, system::MappingMode::kRemote);
  mapping::MappingServer server(tracking.camera(), config.orb, config.mapping);
  std::deque<std::pair<int, mapping::KeyFramePacket>> queue;  // frame sent, packet
  int frame = 0;
  tracking.setRemoteMapping([&](const mapping::KeyFramePacket& p) { queue.emplace_back(frame, p); }, false);
  io::Trajectory gt;
  LateRun out;
  for (frame = 0; frame < frames; ++frame) {
    while (!queue.empty() && queue.front().first + delay <= frame) {
      tracking.applyMapUpdate(server.process(queue.front().second));
      queue.pop_front();
    }
    cv::Mat bgr, depth;
    renderFrame(scene, frame, bgr, depth);
    const double stamp = 100.0 + frame / 30.0;
    out.tracked += tracking.processFrame(bgr, depth, stamp).tracked;
    out.late += tracking.lastKeyFrameAnswered() < tracking.lastKeyFrameSent();
    out.in_flight_max = std::max(out.in_flight_max, queue.size());
    gt.push_back({stamp, scene.cameraPose(frame / 30.0)});
  }
  for (; !queue.empty(); queue.pop_front()) tracking.applyMapUpdate(server.process(queue.front().second));
  out.keyframes = tracking.lastKeyFrameSent();
  out.ate = eval::evaluateTrajectory(gt, tracking.frameTrajectory(), {}).ate.rmse;
  out.refined_updates = tracking.timing().summary("tracking.frames_refined").count;
  if (at_end) at_end(tracking, server);
  return out;
}

}  // namespace

// The real-time split: local mapping answers 6 frames (200 ms) after each keyframe,
// while tracking goes on with a replica that has not heard of it (and may
// make the next keyframe meanwhile). Tracking must stay on track, every
// keyframe must be answered, and once the queue is drained the replicas
// must agree on nearly every association.
TEST(Replication, LateAnswersKeepTrackingOnTrack) {
  size_t associations = 0, differing = 0;
  bool all_answered = false;
  const LateRun r = runLateAnswers("sitting_rpy", 150, 6, true, {}, [&](system::SlamSystem& tracking,
                                                                      mapping::MappingServer& server) {
    all_answered = tracking.lastKeyFrameAnswered() == tracking.lastKeyFrameSent();
    std::lock_guard<std::mutex> a(tracking.map().mutex()), b(server.map().mutex());
    for (const map::KeyFramePtr& kb : server.map().keyframes()) {
      const map::KeyFramePtr ka = tracking.map().keyframeById(kb->id());
      ASSERT_TRUE(ka);
      for (size_t i = 0; i < kb->mapPoints().size(); ++i) {
        const map::MapPointPtr& pa = ka->mapPoint(i);
        const map::MapPointPtr& pb = kb->mapPoint(i);
        if (!pb && !pa) continue;
        ++associations;
        differing += !pa || !pb || pa->id() != pb->id();
      }
    }
  });
  EXPECT_EQ(r.tracked, 150u);
  EXPECT_GE(r.late, 25u) << "answers must really come late for this test to mean anything";
  EXPECT_TRUE(all_answered);
  std::printf("late answers: %zu frames tracked with one due (up to %zu keyframes in flight); %zu of %zu associations "
              "differ after the drain; ATE %.4f m\n", r.late, r.in_flight_max, differing, associations, r.ate);
  EXPECT_LT(differing, associations / 50 + 1);
  // Later answers mean fewer keyframes (tracking asks for one only when
  // local mapping is idle or tracking weakens, as ORB-SLAM). Measured ATE by
  // answer delay: 0 frames 0.0091 m, 4 frames 0.0168, 6 frames 0.0105,
  // 8 frames 0.0200, 12 frames 0.0266.
  EXPECT_LT(r.ate, 0.025);
}


// Late answers cost accuracy because the frames tracked while local mapping
// worked were posed against the map before its local BA (Bonn crowd in the
// runner, --mapping-frames 5: 0.0119 -> 0.0166 m on 0-299). When the answer
// comes, tracking poses them again against the same points where the BA put
// them (tracking.refine_recent_frames). Measured (sitting_rpy, no motion
// prior, as synthetic.yaml): 0.0168 -> 0.0165 m with answers 4 frames late,
// 0.0199 -> 0.0185 m 8 frames late. The gain on Bonn, with the prior, is
// larger (docs/crowds.md, session 22).
TEST(Replication, FramesTrackedWhileAnAnswerWasDueArePosedAgainWhenItComes) {
  double sum_on = 0, sum_off = 0;
  for (const int delay : {4, 8}) {
    const LateRun on = runLateAnswers("sitting_rpy", 150, delay, true);
    const LateRun off = runLateAnswers("sitting_rpy", 150, delay, false);
    std::printf("answers %d frames late: ATE %.4f m posed again (%zu answers did), %.4f m not\n", delay, on.ate,
                on.refined_updates, off.ate);
    EXPECT_EQ(on.tracked, 150u);
    EXPECT_GE(on.refined_updates, 3u) << "answers must come while frames wait for them";
    EXPECT_EQ(off.refined_updates, 0u);
    sum_on += on.ate;
    sum_off += off.ate;
  }
  EXPECT_LT(sum_on, sum_off);
}

// At the end of a run (SlamSystem::finish) every tracked frame that is not a
// keyframe is posed again against the map as it is then: the frames tracked
// before local BA moved their points and their keyframes, here answers 6
// frames late, are no longer off by what it moved (measured 0.0088 ->
// 0.0041 m). With only 100 frames' matches kept the older frames are posed as
// they leave, to the same result here.
TEST(Replication, EveryFrameIsPosedAgainAgainstTheMapAsTheRunEnds) {
  const synth::SyntheticScene scene = sceneNamed("sitting_rpy");
  io::Trajectory gt;
  for (int frame = 0; frame < 150; ++frame) gt.push_back({100.0 + frame / 30.0, scene.cameraPose(frame / 30.0)});
  struct Ends {
    double before = -1, after = -1;
    size_t posed = 0;
  };
  auto run = [&](bool refine_final, int kept) {
    Ends e;
    runLateAnswers("sitting_rpy", 150, 6, true,
                   [&](system::SlamConfig& c) {
                     c.tracking.refine_final_frames = refine_final;
                     c.tracking.refine_final_kept_frames = kept;
                   },
                   [&](system::SlamSystem& tracking, mapping::MappingServer&) {
                     e.before = eval::evaluateTrajectory(gt, tracking.frameTrajectory(), {}).ate.rmse;
                     tracking.finish();
                     e.after = eval::evaluateTrajectory(gt, tracking.frameTrajectory(), {}).ate.rmse;
                     e.posed = tracking.timing().summary("tracking.refine_settled_frame").count;
                     tracking.finish();  // a second call poses nothing again
                     EXPECT_DOUBLE_EQ(eval::evaluateTrajectory(gt, tracking.frameTrajectory(), {}).ate.rmse, e.after);
                   });
    return e;
  };
  const Ends off = run(false, 1800), all = run(true, 1800), kept100 = run(true, 100);
  std::printf("ATE before / after finish: off %.4f / %.4f m, every frame kept %.4f / %.4f m, 100 kept %.4f / %.4f m "
              "(%zu posed as they left)\n",
              off.before, off.after, all.before, all.after, kept100.before, kept100.after, kept100.posed);
  EXPECT_DOUBLE_EQ(off.after, off.before);
  EXPECT_EQ(all.posed, 0u);
  EXPECT_LT(all.after, 0.9 * all.before);
  EXPECT_GE(kept100.posed, 40u);
  EXPECT_LT(kept100.after, 0.9 * kept100.before);
  EXPECT_LT(kept100.after, 1.1 * all.after);
}

// While local mapping is busy, tracking makes the keyframes it needs (a weak
// track, or 30 frames since the last) only while at most
// tracking.busy_mapping_max_queued wait besides the one local mapping works
// on (ORB-SLAM3 allows 3 waiting): a slow local mapping's queue, and its
// lag, stay bounded.
TEST(Replication, KeyframesWaitingForABusyLocalMappingAreBounded) {
  auto bounded = [](system::SlamConfig& c) { c.tracking.busy_mapping_max_queued = 1; };
  // Answers 70 frames (2.3 s) late: a stalled local mapping; the 30-frame
  // rule asks for keyframes while it works.
  const LateRun free = runLateAnswers("sitting_rpy", 150, 70, true);
  const LateRun held = runLateAnswers("sitting_rpy", 150, 70, true, bounded);
  std::printf("answers 70 frames late: at most %zu keyframes in flight (%zu sent) without a bound, %zu (%zu) with "
              "one waiting at most; ATE %.4f / %.4f m\n",
              free.in_flight_max, free.keyframes, held.in_flight_max, held.keyframes, free.ate, held.ate);
  ASSERT_GT(free.in_flight_max, 2u) << "the queue must grow without the bound for this test to mean anything";
  EXPECT_LE(held.in_flight_max, 2u);
  EXPECT_EQ(held.tracked, 150u);
  EXPECT_LT(held.ate, 0.03);
}
