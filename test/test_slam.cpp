// SPDX-License-Identifier: GPL-3.0-or-later
// The SLAM core end to end on synthetic sequences rendered in memory, map
// point culling, and bad input.
#include <gtest/gtest.h>

#include "geoyolo_slam/eval/trajectory_eval.h"
#include "geoyolo_slam/mapping/local_mapper.h"
#include "geoyolo_slam/system/slam_system.h"
#include "geoyolo_slam/synth/renderer.h"
#include "geoyolo_slam/synth/scene.h"
#include "test_support.h"

using namespace geoyolo;

namespace {

struct RunOutcome {
  size_t frames = 0, tracked = 0;
  double ate = -1;
  size_t keyframes = 0;
};

RunOutcome runSynthetic(const std::string& scenario, int frames, system::MappingMode mode) {
  synth::SceneContent content;
  synth::CameraMotion motion;
  synth::parseScenario(scenario, content, motion);
  const synth::SyntheticScene scene(content, motion, 1);
  const system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  system::SlamSystem slam(config, mode);
  io::Trajectory gt;
  RunOutcome out;
  for (int i = 0; i < frames; ++i) {
    const double t = i / 30.0;
    const synth::RenderedView v = synth::renderView(scene.boxesAt(t), scene.cameraPose(t), synth::PinholeIntrinsics{});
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
  synth::SceneContent content;
  synth::CameraMotion motion;
  synth::parseScenario("empty_xyz", content, motion);
  const synth::SyntheticScene scene(content, motion, 1);
  const system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  system::SlamSystem slam(config, system::MappingMode::kLockstep);
  const Eigen::Isometry3d first = scene.cameraPose(0.0);
  auto frameAt = [&](int i, cv::Mat& bgr, cv::Mat& depth) {
    const double t = i / 30.0;
    const synth::RenderedView v = synth::renderView(scene.boxesAt(t), scene.cameraPose(t), synth::PinholeIntrinsics{});
    synth::applySensorModel(v, synth::SensorModel{}, 1, static_cast<uint32_t>(i), bgr, depth);
  };
  cv::Mat bgr, depth;
  for (int i = 0; i < 90; ++i) {
    frameAt(i, bgr, depth);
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
    frameAt(i, bgr, depth);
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

TEST(MapPointCulling, RecentPointRules) {
  map::FeatureSet none;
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
