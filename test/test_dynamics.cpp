// SPDX-License-Identifier: GPL-3.0-or-later
// Dynamic objects: joint residuals on constructed geometry, the Bayesian
// moving probability, the following dynamic window, and motion states of the
// scripted synthetic objects end to end.
#include <gtest/gtest.h>

#include <deque>
#include <fstream>
#include <map>
#include <random>
#include <unordered_map>

#include "geoyolo_slam/detection/mask_source.h"
#include "geoyolo_slam/dynamics/motion_check.h"
#include "geoyolo_slam/eval/trajectory_eval.h"
#include "geoyolo_slam/io/tum_dataset.h"
#include "geoyolo_slam/mapping/mapping_server.h"
#include "geoyolo_slam/matching/orb_matcher.h"
#include "geoyolo_slam/synth/renderer.h"
#include "geoyolo_slam/synth/scene.h"
#include "geoyolo_slam/synth/sequence.h"
#include "geoyolo_slam/system/detector_queue.h"
#include "geoyolo_slam/system/frame_pipeline.h"
#include "geoyolo_slam/system/slam_system.h"
#include "test_support.h"

using namespace geoyolo;

namespace {
camera::PinholeCamera testCamera() {
  camera::CameraConfig c;
  c.fx = c.fy = 525, c.cx = 319.5, c.cy = 239.5;
  return camera::PinholeCamera(c);
}

Eigen::Isometry3d sideways(double x) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(-x, 0, 0);  // camera 2 moved x to the right
  return T;
}

// One feature of `label` at camera point pc (pyramid level 0, depth, no
// right coordinate), on the occlusion edge with `edge_label` when non-zero.
void addFeature(features::FeatureSet& fs, const camera::PinholeCamera& cam, const Eigen::Vector3d& pc,
                const cv::Mat& desc, uint16_t label, uint16_t edge_label = 0) {
  const Eigen::Vector2d uv = cam.project(pc);
  fs.keypoints.emplace_back(static_cast<float>(uv.x()), static_cast<float>(uv.y()), 31.f, 0.f, 1.f, 0);
  fs.points.emplace_back(static_cast<float>(uv.x()), static_cast<float>(uv.y()));
  fs.depth.push_back(static_cast<float>(pc.z()));
  fs.u_right.push_back(-1);
  fs.instance.push_back(label);
  fs.boundary.push_back(edge_label);
  fs.descriptors.push_back(desc);
}

// A keyframe's masks, to be handed to the SLAM at frame `at` (real-time mode).
struct PendingMasks {
  size_t at;
  double stamp;
  uint64_t keyframe;
  detection::Segmentation seg;
};

// A synthetic sequence of `frames` frames in a new temporary folder.
std::string makeSequence(const std::string& tag, const std::string& scenario, int frames) {
  const std::string dir = test::makeTempDir(tag);
  synth::SequenceOptions o;
  o.scenario = scenario;
  o.frames = frames;
  o.out_dir = dir;
  synth::generateSequence(o);
  return dir;
}

cv::Mat randomDescriptor(std::mt19937& rng) {
  std::uniform_int_distribution<int> byte(0, 255);
  cv::Mat d(1, 32, CV_8U);
  for (int b = 0; b < 32; ++b) d.at<uint8_t>(b) = static_cast<uint8_t>(byte(rng));
  return d;
}

dynamics::Correspondence observe(const camera::PinholeCamera& cam, const Eigen::Isometry3d& T21,
                                 const Eigen::Vector3d& p1, const Eigen::Vector3d& p2_world_moved) {
  dynamics::Correspondence c;
  c.x1 = cam.project(p1);
  c.z1 = p1.z();
  const Eigen::Vector3d q = T21 * p2_world_moved;
  c.x2 = cam.project(q);
  c.z2 = q.z();
  return c;
}
}  // namespace

TEST(JointCheck, StaticPointHasNoResidual) {
  const auto cam = testCamera();
  const Eigen::Isometry3d T21 = sideways(0.2);
  const Eigen::Vector3d p(0.4, -0.3, 2.5);
  const auto r = dynamics::jointResiduals(observe(cam, T21, p, p), T21, matching::fundamental(T21, cam), cam, {});
  EXPECT_LT(r.epipolar_sigma, 1e-6);
  EXPECT_LT(r.depth_sigma, 1e-6);
  EXPECT_LT(r.reprojection_sigma, 1e-6);
  EXPECT_FALSE(r.outlier);
}

TEST(JointCheck, EachTermCatchesTheMotionTheOthersMiss) {
  const auto cam = testCamera();
  const Eigen::Isometry3d T21 = sideways(0.2);
  const Eigen::Matrix3d F = matching::fundamental(T21, cam);
  const Eigen::Vector3d p(0.4, -0.3, 2.5);
  const dynamics::MotionCheckParams params;
  // Up by 10 cm: off the (horizontal) epipolar line.
  const auto up = dynamics::jointResiduals(observe(cam, T21, p, p + Eigen::Vector3d(0, -0.1, 0)), T21, F, cam, params);
  EXPECT_GT(up.epipolar_sigma, params.epipolar_thresh_sigma);
  EXPECT_TRUE(up.outlier);
  // Away from the camera by 30 cm along the viewing ray of view 1: the
  // image point slides along the epipolar line; depth catches it.
  const Eigen::Vector3d away = p * (2.8 / 2.5);
  const auto d = dynamics::jointResiduals(observe(cam, T21, p, away), T21, F, cam, params);
  EXPECT_LT(d.epipolar_sigma, 0.01);
  EXPECT_GT(d.depth_sigma, params.depth_thresh_sigma);
  EXPECT_TRUE(d.outlier);
  // Sideways by 20 cm at the same depth: on the epipolar line, depth
  // unchanged; only the reprojection of the back-projected point sees it.
  const auto side = dynamics::jointResiduals(observe(cam, T21, p, p + Eigen::Vector3d(0.2, 0, 0)), T21, F, cam, params);
  EXPECT_LT(side.epipolar_sigma, 0.01);
  EXPECT_LT(side.depth_sigma, 1.0);
  EXPECT_GT(side.reprojection_sigma, params.reprojection_thresh_sigma);
  EXPECT_TRUE(side.outlier);
  // Depth noise of the model size is not an outlier.
  const auto noisy = dynamics::jointResiduals(observe(cam, T21, p, p * (1 + 2 * dynamics::depthSigma(2.5) / 2.5)), T21, F,
                                              cam, params);
  EXPECT_FALSE(noisy.outlier);
}

TEST(MovingProbability, BayesSequenceMatchesHandComputedValues) {
  // alpha = beta = 0.9 from 0.5: d -> 0.9, d -> 0.81 / 0.82, s -> 0.9, d -> 0.81 / 0.82.
  double b = 0.5;
  b = dynamics::updateMovingProbability(b, true, 0.9, 0.9);
  EXPECT_NEAR(b, 0.9, 1e-12);
  b = dynamics::updateMovingProbability(b, true, 0.9, 0.9);
  EXPECT_NEAR(b, 0.81 / 0.82, 1e-12);
  b = dynamics::updateMovingProbability(b, false, 0.9, 0.9);
  EXPECT_NEAR(b, 0.9, 1e-12);
  b = dynamics::updateMovingProbability(b, true, 0.9, 0.9);
  EXPECT_NEAR(b, 0.81 / 0.82, 1e-12);
  map::MapPoint mp(1, Eigen::Vector3d::Zero(), nullptr);
  EXPECT_DOUBLE_EQ(mp.movingProbability(), 0.5);
  EXPECT_FALSE(mp.isExcluded());
  dynamics::observeMotion(mp, true, 0.9, 0.9, 0.5);
  EXPECT_TRUE(mp.isExcluded());
  dynamics::observeMotion(mp, false, 0.9, 0.9, 0.5);
  EXPECT_FALSE(mp.isExcluded()) << "0.9 -> 0.5 after one static observation";
}

TEST(DynamicWindow, FallsBackToAnEarlierFrameWhenTheKeyframeHasNoMatches) {
  const auto cam = testCamera();
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> ux(100, 540), uy(100, 380), uz(2.0, 3.0);
  // 40 features of object 7 seen from the window frame (pose identity) and,
  // after the camera moved 15 cm, from the current frame; the object itself
  // moved 25 cm sideways in between.
  features::FeatureSet window, current, keyframe;
  const Eigen::Isometry3d T_window = Eigen::Isometry3d::Identity(), T_cur = sideways(0.15);
  for (int i = 0; i < 40; ++i) {
    const Eigen::Vector3d p = cam.backProject(ux(rng), uy(rng), uz(rng));
    const cv::Mat d = randomDescriptor(rng);
    addFeature(window, cam, p, d, 7);
    addFeature(current, cam, T_cur * (p + Eigen::Vector3d(0.25, 0, 0)), d, 7);
    addFeature(keyframe, cam, p, randomDescriptor(rng), 7);  // nothing matches
  }
  const std::vector<float> scale(8, 1.0f);
  const dynamics::MotionCheckParams params;
  const std::vector<dynamics::ReferenceView> views = {{&keyframe, T_window, 7}, {&window, T_window, 7}};
  const auto d = dynamics::checkObject(current, T_cur, 7, views, cam, scale, params);
  EXPECT_EQ(d.view, 1) << "the keyframe has no matches: the window frame decides";
  EXPECT_EQ(d.matches, 40u);
  EXPECT_TRUE(d.moving);
  EXPECT_GT(d.outlier_ratio, 0.9);
  // The same object at rest: judged static from the same window frame.
  features::FeatureSet still = current;
  for (size_t i = 0; i < still.size(); ++i) {
    const Eigen::Vector3d p = cam.backProject(window.points[i].x, window.points[i].y, window.depth[i]);
    const Eigen::Vector2d uv = cam.project(T_cur * p);
    still.points[i] = cv::Point2f(static_cast<float>(uv.x()), static_cast<float>(uv.y()));
    still.depth[i] = static_cast<float>((T_cur * p).z());
  }
  const auto s = dynamics::checkObject(still, T_cur, 7, views, cam, scale, params);
  EXPECT_EQ(s.view, 1);
  EXPECT_FALSE(s.moving);
  EXPECT_LT(s.outlier_ratio, 0.05);
  // No view with the object: no decision.
  EXPECT_EQ(dynamics::checkObject(current, T_cur, 7, {{&keyframe, T_window, 0}}, cam, scale, params).view, -1);
}

TEST(OcclusionEdges, FeaturesBetweenTwoMasksCarryBothLabels) {
  // Object 1 left of x = 320, object 2 right of it, background below y = 200.
  cv::Mat labels(240, 640, CV_16U, cv::Scalar(0));
  labels(cv::Rect(0, 0, 320, 200)).setTo(1);
  labels(cv::Rect(320, 0, 320, 200)).setTo(2);
  features::FeatureSet fs;
  for (const cv::Point2f p : {cv::Point2f(300, 100), cv::Point2f(318, 100), cv::Point2f(322, 100),
                              cv::Point2f(100, 202), cv::Point2f(100, 230)}) {
    fs.keypoints.emplace_back(p, 31.f);
  }
  fs.assignInstances(labels, 4);
  EXPECT_EQ(fs.instance, (std::vector<uint16_t>{1, 1, 2, 1, 0}));
  EXPECT_EQ(fs.boundary, (std::vector<uint16_t>{0, 2, 1, 0, 0}));
  EXPECT_EQ(fs.boundaryLabel(99), 0);  // out of range (restored features): none
  fs.assignInstances(labels, 0);
  EXPECT_EQ(fs.boundary, (std::vector<uint16_t>(5, 0)));
}

TEST(OcclusionEdges, CornersMovingWithTheObjectInFrontDoNotMakeAStillOneMove) {
  // A still object 7 (30 features) and 25 corners on the edge where a
  // walker (object 9) passes in front of it: they carry label 7 but move
  // with the walker, 25 cm between the views. As edge features they vote
  // for neither object; counted as 7's, they would call it moving.
  const auto cam = testCamera();
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> ux(100, 540), uy(100, 380), uz(2.0, 3.0);
  features::FeatureSet ref, cur;
  const Eigen::Isometry3d T_ref = Eigen::Isometry3d::Identity(), T_cur = sideways(0.15);
  for (int i = 0; i < 55; ++i) {
    const bool edge = i >= 30;
    const Eigen::Vector3d p = cam.backProject(ux(rng), uy(rng), uz(rng));
    const cv::Mat d = randomDescriptor(rng);
    addFeature(ref, cam, p, d, 7, edge ? 9 : 0);
    addFeature(cur, cam, T_cur * (edge ? p + Eigen::Vector3d(0.25, 0, 0) : p), d, 7, edge ? 9 : 0);
  }
  const std::vector<float> scale(8, 1.0f);
  const dynamics::MotionCheckParams params;
  const std::vector<dynamics::ReferenceView> views = {{&ref, T_ref, 7}};
  const auto d = dynamics::checkObject(cur, T_cur, 7, views, cam, scale, params);
  EXPECT_EQ(d.matches, 30u);
  EXPECT_FALSE(d.moving);
  features::FeatureSet cur_blind = cur, ref_blind = ref;
  cur_blind.boundary.clear();
  ref_blind.boundary.clear();
  const auto blind = dynamics::checkObject(cur_blind, T_cur, 7, {{&ref_blind, T_ref, 7}}, cam, scale, params);
  EXPECT_EQ(blind.matches, 55u);
  EXPECT_TRUE(blind.moving) << "the edge corners are enough to call it moving when they vote";
}

TEST(DynamicScenes, ScriptedObjectsGetTheirTrueMotionState) {
  // 240 frames: the box rests 3 s, is carried 3 s, rests again.
  const std::string dir = makeSequence("dyn", "walking_xyz", 240);
  const system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  system::SlamSystem slam(config, system::MappingMode::kLockstep);
  io::TumDatasetReader reader(dir, {config.camera.max_association_dt_s, config.camera.depth});
  detection::OracleMaskSource oracle(dir);
  size_t seated_static = 0, seated_decided = 0, box_moving = 0, box_truly_moving = 0, walker_moving = 0, walker = 0;
  for (size_t i = 0; i < reader.size(); ++i) {
    io::RgbdFrame f = reader.load(i);
    const detection::Segmentation seg = oracle.masksFor(f.bgr, f.rgb_path);
    const auto r = slam.processFrame(f.bgr, f.depth_m, f.stamp, &seg);
    const auto truth = oracle.movingFlags(f.rgb_path);
    for (const auto& obj : r.objects) {
      if (obj.state == map::MotionState::kUnknown) continue;
      const bool moving = obj.state == map::MotionState::kMoving;
      if (obj.label == synth::SyntheticScene::kSeatedPerson) seated_static += !moving, ++seated_decided;
      if (obj.label == synth::SyntheticScene::kWalkingPerson) walker_moving += moving, ++walker;
      if (obj.label == synth::SyntheticScene::kCarriedBox && truth.at(obj.label)) box_moving += moving, ++box_truly_moving;
    }
  }
  slam.finish();
  ASSERT_GT(seated_decided, 100u);
  EXPECT_GE(seated_static, 0.95 * seated_decided) << "the seated person is a static object";
  ASSERT_GT(walker, 100u);
  EXPECT_GE(walker_moving, 0.9 * walker);
  ASSERT_GT(box_truly_moving, 20u);
  std::printf("decided object-frames: seated person static %zu/%zu, walker moving %zu/%zu, carried box moving %zu/%zu\n",
              seated_static, seated_decided, walker_moving, walker, box_moving, box_truly_moving);
  // The bar: moving in >= 95 % of the decided frames where it moves.
  EXPECT_GE(box_moving, 0.95 * box_truly_moving) << "a carried box (not a COCO dynamic class) is moving";
  const double ate_full = eval::evaluateTrajectory(reader.groundtruth(), slam.frameTrajectory(), {}).ate.rmse;
  EXPECT_LT(ate_full, 0.015);
  // The same sequence as a static-world SLAM: the walking person drags it away.
  system::SlamConfig off = config;
  off.tracking.dynamics_mode = tracking::DynamicsMode::kOff;
  system::SlamSystem baseline(off, system::MappingMode::kLockstep);
  for (size_t i = 0; i < reader.size(); ++i) {
    io::RgbdFrame f = reader.load(i);
    baseline.processFrame(f.bgr, f.depth_m, f.stamp);
  }
  baseline.finish();
  const double ate_off = eval::evaluateTrajectory(reader.groundtruth(), baseline.frameTrajectory(), {}).ate.rmse;
  std::printf("walking_xyz 240 frames: ATE full %.4f m, dynamics off %.4f m\n", ate_full, ate_off);
  EXPECT_GT(ate_off, 2.0 * ate_full);
}

TEST(DynamicScenes, RealTimeKeyframeMasksArriveLateAndStillReachTracking) {
  // Real-time mode: frames are tracked without masks; each keyframe's masks
  // arrive 2 frames later and act on later frames through the map points.
  const std::string dir = makeSequence("dyn_rt", "walking_xyz", 240);
  system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  config.tracking.late_keyframe_masks = true;
  system::SlamSystem slam(config, system::MappingMode::kLockstep);
  io::TumDatasetReader reader(dir, {config.camera.max_association_dt_s, config.camera.depth});
  detection::OracleMaskSource oracle(dir);
  std::deque<PendingMasks> pending;
  size_t keyframes = 0, applied = 0, walker = 0, walker_moving = 0, seated = 0, seated_static = 0;
  size_t walker_points = 0, walker_points_excluded = 0, background_points = 0, background_excluded = 0;
  double last_plain_stamp = -1;
  for (size_t i = 0; i < reader.size(); ++i) {
    while (!pending.empty() && pending.front().at <= i) {
      std::vector<map::TrackedObject> objects;
      const uint64_t id = slam.addKeyFrameMasks(pending.front().stamp, pending.front().seg, &objects);
      pending.pop_front();
      ASSERT_NE(id, 0u) << "masks of a keyframe found their keyframe";
      ++applied;
      for (const auto& obj : objects) {
        if (obj.state == map::MotionState::kUnknown) continue;
        const bool moving = obj.state == map::MotionState::kMoving;
        if (obj.label == synth::SyntheticScene::kWalkingPerson) walker_moving += moving, ++walker;
        if (obj.label == synth::SyntheticScene::kSeatedPerson) seated_static += !moving, ++seated;
      }
      std::lock_guard<std::mutex> lock(slam.map().mutex());
      const map::KeyFramePtr kf = slam.map().keyframeById(id);
      ASSERT_TRUE(kf);
      for (size_t k = 0; k < kf->features().size(); ++k) {
        const map::MapPointPtr& mp = kf->mapPoint(k);
        if (!mp || mp->isBad()) continue;
        const uint16_t l = kf->features().instance[k];
        // Excluded by belief (not merely provisional while a newer keyframe's masks are due).
        const bool moving = mp->movingProbability() > config.tracking.dynamics.moving_threshold;
        if (l == synth::SyntheticScene::kWalkingPerson) walker_points++, walker_points_excluded += moving;
        if (l == 0) background_points++, background_excluded += moving;
      }
    }
    io::RgbdFrame f = reader.load(i);
    const auto r = slam.processFrame(f.bgr, f.depth_m, f.stamp);  // no masks at tracking time
    EXPECT_TRUE(r.objects.empty());
    if (r.keyframe) {
      ++keyframes;
      pending.push_back({i + 2, f.stamp, r.keyframe_id, oracle.masksFor(f.bgr, f.rgb_path)});
      // A frame that is not a keyframe has nothing to attach masks to.
      if (last_plain_stamp > 0) EXPECT_EQ(slam.addKeyFrameMasks(last_plain_stamp, pending.back().seg), 0u);
    } else {
      last_plain_stamp = f.stamp;
    }
  }
  slam.finish();
  std::printf("real-time: %zu keyframes, %zu masks applied; walker moving %zu/%zu, seated static %zu/%zu; "
              "walker points excluded %zu/%zu, background %zu/%zu\n",
              keyframes, applied, walker_moving, walker, seated_static, seated, walker_points_excluded, walker_points,
              background_excluded, background_points);
  EXPECT_GE(applied + 1, keyframes);
  ASSERT_GT(walker, 5u);
  EXPECT_GE(walker_moving, 0.8 * walker);
  // Enough decided views of the seated person to judge (5 with the
  // triangulated points waiting for the masks, 6 without).
  ASSERT_GE(seated, 5u);
  EXPECT_GE(seated_static, 0.8 * seated);
  EXPECT_GE(walker_points_excluded, 0.9 * walker_points) << "the walker's points leave tracking";
  EXPECT_LE(background_excluded, 0.02 * background_points);
  const double ate = eval::evaluateTrajectory(reader.groundtruth(), slam.frameTrajectory(), {}).ate.rmse;
  std::printf("real-time walking_xyz 240 frames: ATE %.4f m\n", ate);
  EXPECT_LT(ate, 0.015);

  // The beliefs are saved with the sparse map.
  const std::string ply = dir + "/map_points.ply";
  const size_t n = slam.writeMapPoints(ply);
  std::ifstream in(ply, std::ios::binary);
  std::string line, header;
  while (std::getline(in, line) && line != "end_header") header += line + "\n";
  ASSERT_NE(header.find("element vertex " + std::to_string(n) + "\n"), std::string::npos) << header;
  ASSERT_NE(header.find("property float moving_probability"), std::string::npos);
  size_t moving = 0;
  for (size_t k = 0; k < n; ++k) {
    float v[4];
    uint32_t obs = 0;
    in.read(reinterpret_cast<char*>(v), sizeof(v));
    in.read(reinterpret_cast<char*>(&obs), sizeof(obs));
    ASSERT_TRUE(in) << "point " << k << " of " << n;
    ASSERT_GE(v[3], 0.0f);
    ASSERT_LE(v[3], 1.0f);
    moving += v[3] > 0.5f;
  }
  std::printf("map_points.ply: %zu points, %zu with moving probability > 0.5\n", n, moving);
  EXPECT_GT(n, 1000u);
  EXPECT_GT(moving, 50u) << "the walker's points are saved as moving";
  EXPECT_LT(moving, n / 4);
}

TEST(JointCheck, WrongMatchesOnASmallObjectNeitherPassNorDecide) {
  // A static object with 5 features seen from two views 15 cm apart. Some
  // current features carry the right descriptor at a wrong place (what a
  // wrong descriptor match looks like).
  const auto cam = testCamera();
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_real_distribution<double> ux(150, 490), uy(150, 330), uz(2.0, 3.0);
  const Eigen::Isometry3d T_ref = Eigen::Isometry3d::Identity(), T_cur = sideways(0.15);
  std::vector<Eigen::Vector3d> points;
  std::vector<cv::Mat> descs;
  for (int i = 0; i < 5; ++i) {
    points.push_back(cam.backProject(ux(rng), uy(rng), uz(rng)));
    cv::Mat d(1, 32, CV_8U);
    for (int b = 0; b < 32; ++b) d.at<uint8_t>(b) = static_cast<uint8_t>(byte(rng));
    descs.push_back(d);
  }
  // The first `wrong` features moved by one offset (a rigid motion), or
  // scattered: each by its own (wrong matches).
  const std::vector<Eigen::Vector3d> scatter{{0.0, 0.3, 0.0}, {0.35, -0.1, 0.2}, {-0.3, -0.25, -0.3}};
  auto build = [&](int wrong, features::FeatureSet& ref, features::FeatureSet& cur, bool scattered = false) {
    ref = {}, cur = {};
    for (int i = 0; i < 5; ++i) {
      addFeature(ref, cam, points[static_cast<size_t>(i)], descs[static_cast<size_t>(i)], 3);
      const Eigen::Vector3d off = i >= wrong    ? Eigen::Vector3d::Zero()
                                  : scattered ? scatter[static_cast<size_t>(i)]
                                              : Eigen::Vector3d(0.0, 0.3, 0.0);
      addFeature(cur, cam, T_cur * (points[static_cast<size_t>(i)] + off), descs[static_cast<size_t>(i)], 3);
    }
  };
  const std::vector<float> scale(8, 1.0f);
  dynamics::MotionCheckParams params;
  params.min_matches = 4;
  params.min_moving_outliers = 3;
  features::FeatureSet ref, cur;
  build(2, ref, cur);  // 2 of 5 wrong: ratio 0.4 > 0.35 but only 2 outliers
  EXPECT_EQ(dynamics::checkObject(cur, T_cur, 3, {{&ref, T_ref, 3}}, cam, scale, params).view, -1)
      << "two outliers are not enough for a moving verdict";
  build(3, ref, cur);  // 3 of 5 move: moving
  const auto three = dynamics::checkObject(cur, T_cur, 3, {{&ref, T_ref, 3}}, cam, scale, params);
  EXPECT_EQ(three.view, 0);
  EXPECT_TRUE(three.moving);
  build(1, ref, cur);  // 1 of 5: static
  const auto one = dynamics::checkObject(cur, T_cur, 3, {{&ref, T_ref, 3}}, cam, scale, params);
  EXPECT_EQ(one.view, 0);
  EXPECT_FALSE(one.moving);
  // 3 of 5 jumping each its own way: wrong matches, not a motion. Of 5
  // matches (under rigid_check_below_matches) no 3 outliers fit one rigid
  // motion, so the view decides nothing; without the check they would.
  build(3, ref, cur, true);
  const auto scattered = dynamics::checkObject(cur, T_cur, 3, {{&ref, T_ref, 3}}, cam, scale, params);
  EXPECT_EQ(scattered.view, -1);
  EXPECT_TRUE(scattered.suspicious);
  params.rigid_check_below_matches = 0;
  EXPECT_TRUE(dynamics::checkObject(cur, T_cur, 3, {{&ref, T_ref, 3}}, cam, scale, params).moving);
  params.rigid_check_below_matches = 10;
  params.min_moving_outliers = 1;  // the plain ratio rule judges 2 of 5 as moving
  build(2, ref, cur);
  EXPECT_TRUE(dynamics::checkObject(cur, T_cur, 3, {{&ref, T_ref, 3}}, cam, scale, params).moving);

  // Mutual matching: a sixth current feature far away whose descriptor
  // differs from feature 0's by one bit is matched to it one way only.
  build(0, ref, cur);
  cv::Mat near = descs[0].clone();
  near.at<uint8_t>(0) ^= 1;
  addFeature(cur, cam, T_cur * (points[0] + Eigen::Vector3d(0.3, 0.2, 0)), near, 3);
  params.min_moving_outliers = 3;
  const auto mutual = dynamics::checkObject(cur, T_cur, 3, {{&ref, T_ref, 3}}, cam, scale, params, true);
  EXPECT_EQ(mutual.matches, 5u);
  EXPECT_EQ(mutual.residuals.size(), 5u);
  EXPECT_DOUBLE_EQ(mutual.outlier_ratio, 0.0);
  params.mutual_matches = false;
  const auto one_way = dynamics::checkObject(cur, T_cur, 3, {{&ref, T_ref, 3}}, cam, scale, params);
  EXPECT_EQ(one_way.matches, 6u);
  EXPECT_NEAR(one_way.outlier_ratio, 1.0 / 6.0, 1e-9);
}

TEST(JointCheck, RigidOutliersCountDistinctCornersThatMoveTogether) {
  // Three outliers of an object 2.5 m away, seen from one camera pose
  // (T_21 = identity): moved together by 20 cm they fit one rigid motion;
  // one corner found at three pyramid levels counts once; wrong matches,
  // each jumping its own way, fit none.
  const auto cam = testCamera();
  const Eigen::Isometry3d T_21 = Eigen::Isometry3d::Identity();
  const std::vector<Eigen::Vector3d> pts{cam.backProject(200, 200, 2.5), cam.backProject(260, 230, 2.6),
                                         cam.backProject(230, 290, 2.4)};
  auto corr = [&](const Eigen::Vector3d& p1, const Eigen::Vector3d& p2) {
    dynamics::Correspondence c;
    c.x1 = cam.project(p1), c.x2 = cam.project(p2);
    c.z1 = p1.z(), c.z2 = p2.z();
    return c;
  };
  const std::vector<dynamics::Residuals> outliers(3, dynamics::Residuals{0, 0, 0, true});
  std::vector<dynamics::Correspondence> together, one_corner, jumping;
  const std::vector<Eigen::Vector3d> jumps{{-0.3, 0, 0}, {0.3, 0, 0}, {0, 0, 0.5}};
  for (size_t i = 0; i < 3; ++i) {
    together.push_back(corr(pts[i], pts[i] + Eigen::Vector3d(0.2, 0, 0)));
    one_corner.push_back(corr(pts[0], pts[0] + Eigen::Vector3d(0.2, 0, 0)));
    jumping.push_back(corr(pts[i], pts[i] + jumps[i]));
  }
  EXPECT_EQ(dynamics::rigidOutliers(together, outliers, T_21, cam), 3);
  EXPECT_EQ(dynamics::rigidOutliers(one_corner, outliers, T_21, cam), 1);
  EXPECT_EQ(dynamics::rigidOutliers(jumping, outliers, T_21, cam), 1);
  // Inliers and matches without depth are not counted.
  std::vector<dynamics::Residuals> two_out = outliers;
  two_out[2].outlier = false;
  EXPECT_EQ(dynamics::rigidOutliers(together, two_out, T_21, cam), 2);
  together[1].z2 = 0;
  EXPECT_EQ(dynamics::rigidOutliers(together, outliers, T_21, cam), 2);
}

TEST(DynamicScenes, PointsTriangulatedFromAKeyframeWhoseMasksAreDueWaitForThem) {
  // Real time, masks 4 frames after each keyframe: local mapping triangulates
  // new points from the keyframe at once, before its masks could say which
  // lie on the walker. Tracking leaves them out until the masks come
  // (tracking.provisional_triangulated); switched off, it tracks them.
  const std::string dir = makeSequence("dyn_tri", "walking_xyz", 120);
  for (const bool wait : {true, false}) {
    system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
    config.tracking.late_keyframe_masks = true;
    config.tracking.provisional_triangulated = wait;
    config.tracking.provisional_only_with_people = false;  // every keyframe's new points wait, the walker or not
    system::SlamSystem slam(config, system::MappingMode::kLockstep);
    io::TumDatasetReader reader(dir, {config.camera.max_association_dt_s, config.camera.depth});
    detection::OracleMaskSource oracle(dir);
    std::deque<PendingMasks> pending;
    size_t early = 0, tracked_points = 0;  // tracked points first seen by a keyframe whose masks are due
    uint64_t first_keyframe = 0;  // the map's first: built from the first frame as it is, nothing waits
    for (size_t i = 0; i < reader.size(); ++i) {
      while (!pending.empty() && pending.front().at <= i) {
        slam.addKeyFrameMasks(pending.front().stamp, pending.front().seg);
        pending.pop_front();
      }
      io::RgbdFrame f = reader.load(i);
      const auto r = slam.processFrame(f.bgr, f.depth_m, f.stamp);
      const map::Frame& last = slam.tracker().lastFrame();
      if (r.tracked && last.id == i + 1) {
        for (size_t k = 0; k < last.size(); ++k) {
          const map::MapPointPtr& mp = last.map_points[k];
          if (!mp || last.outlier[k]) continue;
          ++tracked_points;
          for (const PendingMasks& p : pending) early += p.keyframe != first_keyframe && mp->firstKeyFrameId() == p.keyframe;
        }
      }
      if (r.keyframe && first_keyframe == 0) first_keyframe = r.keyframe_id;
      if (r.keyframe) pending.push_back({i + 4, f.stamp, r.keyframe_id, oracle.masksFor(f.bgr, f.rgb_path)});
    }
    slam.finish();
    const double ate = eval::evaluateTrajectory(reader.groundtruth(), slam.frameTrajectory(), {}).ate.rmse;
    std::printf("masks 4 frames late, triangulated points %s: %zu of %zu tracked points from keyframes awaiting "
                "masks; ATE %.4f m\n", wait ? "wait" : "used at once", early, tracked_points, ate);
    ASSERT_GT(tracked_points, 10000u);
    if (wait) {
      EXPECT_EQ(early, 0u);
    } else {
      EXPECT_GT(early, 100u) << "local mapping made points the frames could have tracked early";
    }
    EXPECT_LT(ate, 0.015);
  }
}

TEST(DynamicScenes, PointsLocalMappingMakesAfterTheMasksCameAreJudgedByThem) {
  // The split graph on a loaded machine: local mapping answers a keyframe
  // 6 frames after it, its masks come after 2. The points local mapping
  // triangulated from the keyframe reach tracking's replica after the masks
  // did, so the masks never observed them: on the walker they were used at
  // moving probability 0.5. Tracking now observes them from the keyframe's
  // masks when they arrive (tracking.observe_late_points).
  const std::string dir = makeSequence("late_points", "walking_xyz", 150);
  struct Run {
    size_t late_frames = 0, walker_point_frames = 0;
  };
  auto run = [&](bool observe_late) {
    system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
    config.tracking.late_keyframe_masks = true;
    config.tracking.observe_late_points = observe_late;
    system::SlamSystem slam(config, system::MappingMode::kRemote);
    mapping::MappingServer server(slam.camera(), config.orb, config.mapping);
    io::TumDatasetReader reader(dir, {config.camera.max_association_dt_s, config.camera.depth});
    detection::OracleMaskSource oracle(dir);
    struct Answer {
      size_t at;
      mapping::MapUpdatePacket update;
    };
    std::deque<Answer> answers;
    std::deque<PendingMasks> pending;
    size_t frame = 0;
    slam.setRemoteMapping([&](const mapping::KeyFramePacket& p) { answers.push_back({frame + 6, server.process(p)}); },
                          false);
    Run out;
    for (size_t i = 0; i < reader.size(); ++i) {
      frame = i;
      while (!pending.empty() && pending.front().at <= i) {
        slam.addKeyFrameMasks(pending.front().stamp, pending.front().seg);
        pending.pop_front();
      }
      while (!answers.empty() && answers.front().at <= i) {
        slam.applyMapUpdate(answers.front().update);
        answers.pop_front();
      }
      io::RgbdFrame f = reader.load(i);
      const auto r = slam.processFrame(f.bgr, f.depth_m, f.stamp);
      if (r.keyframe) pending.push_back({i + 2, f.stamp, r.keyframe_id, oracle.masksFor(f.bgr, f.rgb_path)});
      // Local mapping's points (even ids) first seen on the walker by a
      // masked keyframe that tracking may use.
      std::lock_guard<std::mutex> lock(slam.map().mutex());
      for (const map::MapPointPtr& mp : slam.map().mapPoints()) {
        if (mp->isBad() || mp->id() % 2 != 0 || mp->isExcluded() || slam.tracker().awaitsMasks(*mp)) continue;
        for (const auto& [kf, idx] : mp->observations()) {
          if (kf->id() != mp->firstKeyFrameId() || kf->objects.empty()) continue;
          out.walker_point_frames += kf->features().instance[idx] == synth::SyntheticScene::kWalkingPerson;
        }
      }
    }
    slam.finish();
    out.late_frames = slam.timing().summary("dynamics.late_points_observed").count;
    return out;
  };
  const Run on = run(true), off = run(false);
  std::printf("local mapping 6 frames behind, masks 2: late points in %zu frames; usable walker points of local "
              "mapping, summed over the frames: %zu observed late, %zu not\n",
              on.late_frames, on.walker_point_frames, off.walker_point_frames);
  ASSERT_GT(on.late_frames, 3u) << "the case this is about happens";
  EXPECT_EQ(off.late_frames, 0u);
  // Measured: 18 observed late, 62 not.
  ASSERT_GT(off.walker_point_frames, 40u);
  EXPECT_LT(on.walker_point_frames, off.walker_point_frames / 2);
}

TEST(DynamicScenes, RealTimeModeDoesNotStackKeyframesWhileMasksAreDue) {
  // Real time on a half-sphere camera path: while a keyframe's masks are due
  // its points are provisional; making keyframes on top of them again and
  // again once gave 93 keyframes in 150 frames (and a local BA each).
  synth::SceneContent content;
  synth::CameraMotion motion;
  synth::parseScenario("walking_halfsphere", content, motion);
  const synth::SyntheticScene scene(content, motion, 3);
  system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  config.tracking.late_keyframe_masks = true;
  system::SlamSystem slam(config, system::MappingMode::kLockstep);
  size_t keyframes = 0, tracked = 0;
  const int frames = 150;
  for (int i = 0; i < frames; ++i) {
    const double t = i / 30.0;
    const synth::RenderedView v = synth::renderView(scene.boxesAt(t), scene.cameraPose(t), camera::Intrinsics{});
    cv::Mat bgr, depth;
    synth::applySensorModel(v, synth::SensorModel{}, 3, static_cast<uint32_t>(i), bgr, depth);
    const auto r = slam.processFrame(bgr, depth, 10.0 + t);  // masks never come: released after 15 frames
    keyframes += r.keyframe;
    tracked += r.tracked;
  }
  slam.finish();
  std::printf("real-time half-sphere, no masks: %zu keyframes in %d frames, %zu tracked\n", keyframes, frames, tracked);
  EXPECT_EQ(tracked, static_cast<size_t>(frames));
  // Measured 36 (21 when the points local mapping triangulates are used at
  // once: tracking then has the new keyframes' points). Limiting keyframes
  // while masks are due brought it to 28 but cost ATE on the Bonn crowd
  // (docs/crowds.md, session 21).
  EXPECT_LE(keyframes, 40u);
  EXPECT_GE(keyframes, 3u);
}

namespace {

struct CrowdRun {
  double ate = -1;
  size_t keyframes = 0, tp = 0, fp = 0, fn = 0, masks_applied = 0, dense_fed = 0, dense_labelled = 0;
  size_t after_release = 0, unmatched = 0, skipped = 0;
  /// Map points made on a walker (the truth mask of the keyframe they were
  /// made in, at their feature) that tracking could use (neither excluded by
  /// their moving probability nor provisional), summed over the frames.
  size_t walker_point_frames = 0;
};

struct CrowdOptions {
  system::MaskTiming timing = system::MaskTiming::kKeyframesLate;
  size_t delay = 3;             ///< frames from a keyframe to its masks (detector_period 0)
  int timeout_frames = 30;      ///< the dense feed's
  size_t detector_period = 0;   ///< a busy detector (system::DetectorQueue)
  bool check_unsegmented = true;
  bool count_walker_points = false;  ///< CrowdRun::walker_point_frames (a scan of the map per frame)
};

/// The per-frame chain (system::FramePipeline) over a synthetic sequence
/// with its truth masks: every frame with its own masks, or keyframes only
/// with their masks late (the real-time computation).
CrowdRun runCrowd(const std::string& dir, const CrowdOptions& opt) {
  const system::MaskTiming timing = opt.timing;
  system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  system::FramePipeline::configure(config, timing);
  config.tracking.check_unsegmented_keyframes = opt.check_unsegmented;
  system::SlamSystem slam(config, system::MappingMode::kLockstep);
  system::FramePipeline pipeline(slam, {timing, opt.timeout_frames});
  io::TumDatasetReader reader(dir, {config.camera.max_association_dt_s, config.camera.depth});
  detection::OracleMaskSource oracle(dir);
  CrowdRun run;
  pipeline.setKeyframeSink([&](const system::KeyframeOutput& k) {
    ++run.dense_fed;
    run.dense_labelled += !k.labels.empty();
  });
  auto score = [&](const std::vector<map::TrackedObject>& objects, const std::string& rgb) {
    const auto truth = oracle.movingFlags(rgb);
    for (const auto& o : objects) {
      if (o.state == map::MotionState::kUnknown || !truth.count(o.label)) continue;
      const bool moving = o.state == map::MotionState::kMoving, truly = truth.at(o.label);
      run.tp += moving && truly, run.fp += moving && !truly, run.fn += !moving && truly;
    }
  };
  struct Request {
    double stamp;
    std::string rgb;
    detection::Segmentation seg;
  };
  system::DetectorQueue<Request> detector(opt.detector_period, opt.delay);
  std::map<double, std::string> rgb_of;  // by stamp
  std::string rgb_path;
  size_t index = 0;
  pipeline.setSegmentRequest([&](double stamp, const cv::Mat& bgr) {
    detector.request(index, {stamp, rgb_path, oracle.masksFor(bgr, rgb_path)});
  });
  std::unordered_map<uint64_t, bool> on_walker;  // by map point id
  std::map<std::string, detection::Segmentation> truth_masks;
  auto onWalker = [&](const map::MapPoint& mp) {
    const auto known = on_walker.find(mp.id());
    if (known != on_walker.end()) return known->second;
    bool walker = false;
    for (const auto& [kf, i] : mp.observations()) {
      if (kf->id() != mp.firstKeyFrameId()) continue;
      const std::string& rgb = rgb_of.at(kf->stamp());
      auto it = truth_masks.find(rgb);
      if (it == truth_masks.end()) it = truth_masks.emplace(rgb, oracle.masksFor(cv::Mat(), rgb)).first;
      const cv::Mat& labels = it->second.labels;
      const cv::Point2f px = kf->features().keypoints[i].pt;
      const uint16_t label = labels.at<uint16_t>(std::min(cvRound(px.y), labels.rows - 1),
                                                 std::min(cvRound(px.x), labels.cols - 1));
      const auto moving = oracle.movingFlags(rgb);
      walker = label && moving.count(label) && moving.at(label);
    }
    on_walker[mp.id()] = walker;
    return walker;
  };
  for (size_t i = 0; i <= reader.size(); ++i) {
    for (Request& m : detector.due(i == reader.size() ? detector.kEnd : i)) {
      std::vector<map::TrackedObject> objects;
      if (pipeline.addKeyframeMasks(m.stamp, m.seg, &objects) != 0) score(objects, m.rgb);
    }
    if (i == reader.size()) break;
    io::RgbdFrame f = reader.load(i);
    index = i;
    rgb_path = f.rgb_path;
    rgb_of[f.stamp] = f.rgb_path;
    detection::Segmentation seg;
    if (timing == system::MaskTiming::kEveryFrame) seg = oracle.masksFor(f.bgr, f.rgb_path);
    const auto r = pipeline.processFrame(f.bgr, f.depth_m, f.stamp, &seg);
    if (timing == system::MaskTiming::kEveryFrame) score(r.objects, f.rgb_path);
    if (opt.count_walker_points) {
      for (const map::MapPointPtr& mp : slam.map().mapPoints()) {
        if (!mp->isBad() && !mp->isExcluded() && !slam.tracker().awaitsMasks(*mp) && onWalker(*mp)) {
          ++run.walker_point_frames;
        }
      }
    }
  }
  pipeline.flush();
  slam.finish();
  run.masks_applied = pipeline.stats().masks_applied;
  run.after_release = pipeline.stats().masks_after_release;
  run.unmatched = pipeline.stats().masks_unmatched;
  run.keyframes = pipeline.stats().keyframes;  // the first one included (built when its masks came)
  run.skipped = detector.skipped();
  run.ate = eval::evaluateTrajectory(reader.groundtruth(), slam.frameTrajectory(), {}).ate.rmse;
  return run;
}

CrowdRun runCrowd(const std::string& dir, system::MaskTiming timing, size_t delay, int timeout_frames = 30) {
  CrowdOptions opt;
  opt.timing = timing;
  opt.delay = delay;
  opt.timeout_frames = timeout_frames;
  return runCrowd(dir, opt);
}

}  // namespace

TEST(DynamicScenes, CrowdCloseToTheCameraInBothTimingsOfThePipeline) {
  // crowd_xyz: three walkers cross 0.75 to 1.9 m in front of the camera
  // (19 % of the image on average over these 300 frames, up to 50 %, over
  // 30 % in 85 frames), passing in front of a seated person and a chair.
  const std::string dir = makeSequence("crowd", "crowd_xyz", 300);
  const CrowdRun every = runCrowd(dir, system::MaskTiming::kEveryFrame, 0);
  const CrowdRun late = runCrowd(dir, system::MaskTiming::kKeyframesLate, 3);
  auto precision = [](const CrowdRun& r) { return r.tp + r.fp ? double(r.tp) / (r.tp + r.fp) : 1.0; };
  auto recall = [](const CrowdRun& r) { return r.tp + r.fn ? double(r.tp) / (r.tp + r.fn) : 1.0; };
  std::printf("crowd_xyz 300 frames: every frame ATE %.4f m, %zu keyframes, moving precision %.3f recall %.3f; "
              "keyframes late (3 frames) ATE %.4f m, %zu keyframes, %zu masks applied, precision %.3f recall %.3f\n",
              every.ate, every.keyframes, precision(every), recall(every), late.ate, late.keyframes,
              late.masks_applied, precision(late), recall(late));
  EXPECT_LT(every.ate, 0.010);
  EXPECT_LT(late.ate, 0.012);
  // Keyframe discipline: people close to the camera call for no keyframes
  // (was one every 2-3 frames on the Bonn crowd). At most 20 per 100 frames
  // (measured: 41-44 and 43 made in 300 frames).
  EXPECT_LE(every.keyframes, 60u);
  EXPECT_LE(late.keyframes, 60u);
  ASSERT_GT(every.tp, 100u);
  EXPECT_GE(recall(every), 0.95);
  // Every frame: a still chair is called moving in some of its decided
  // frames (measured precision 0.958), from relative-pose error over long
  // baselines; in the default keyframe timing it never is (1.000; 0.942
  // before the rigid-outlier check, dynamics::rigidOutliers).
  EXPECT_GE(precision(every), 0.95);
  EXPECT_GE(recall(late), 0.95);
  EXPECT_GE(precision(late), 0.95);
  // Every keyframe reaches the dense feed, and in the late timing each with the masks it was judged by.
  EXPECT_EQ(every.dense_fed, every.keyframes);
  EXPECT_EQ(late.dense_fed, late.keyframes);
  EXPECT_EQ(late.masks_applied, late.keyframes);
  EXPECT_EQ(late.dense_labelled, late.keyframes);
  EXPECT_EQ(late.after_release, 0u);

  // A starved detector: masks 8 frames late, the dense feed waiting 4. The
  // dense map gets the keyframes without them, but tracking still applies
  // every one (they were dropped as "later than 30 frames" before), and the
  // objects are still decided.
  const CrowdRun starved = runCrowd(dir, system::MaskTiming::kKeyframesLate, 8, 4);
  std::printf("masks 8 frames late, dense timeout 4: ATE %.4f m, %zu keyframes, %zu masks after the timeout, "
              "%zu unmatched, precision %.3f recall %.3f\n",
              starved.ate, starved.keyframes, starved.after_release, starved.unmatched, precision(starved),
              recall(starved));
  // The first map is built without masks when its candidate's come after
  // the timeout; those masks then match no keyframe (at most that one).
  EXPECT_LE(starved.unmatched, 1u);
  EXPECT_GE(starved.after_release + starved.masks_applied, starved.keyframes - 1);
  EXPECT_GE(starved.after_release, starved.keyframes - 1);  // the first map waits for its masks
  EXPECT_EQ(starved.dense_labelled, starved.masks_applied);
  EXPECT_GT(starved.tp, 20u);
  EXPECT_GE(recall(starved), 0.9);
  EXPECT_LT(starved.ate, 0.015);
}

TEST(DynamicScenes, KeyframesABusyDetectorNeverSegmentsAreJudgedFromTheNextMasks) {
  // The detection node on a loaded machine: busy 6 frames per image, it
  // takes the newest keyframe when it is free, and the keyframes in between
  // never get masks. Their points were used as they were after 15 frames,
  // walkers included; they are now judged from the keyframe whose masks come
  // next (Tracker::checkUnsegmented).
  const std::string dir = makeSequence("crowd", "crowd_xyz", 300);
  CrowdOptions opt;
  opt.detector_period = 6;
  opt.count_walker_points = true;
  const CrowdRun on = runCrowd(dir, opt);
  opt.check_unsegmented = false;
  const CrowdRun off = runCrowd(dir, opt);
  for (const auto& [name, r] : {std::pair<const char*, const CrowdRun&>{"checked", on}, {"used as they are", off}}) {
    std::printf("detector busy 6 frames, unsegmented keyframes %s: ATE %.4f m, %zu keyframes, %zu never segmented, "
                "usable map points on walkers %zu (summed over the frames)\n",
                name, r.ate, r.keyframes, r.skipped, r.walker_point_frames);
  }
  ASSERT_GT(on.skipped, 5u);  // the case this is about happens
  ASSERT_GT(off.walker_point_frames, 100u);
  EXPECT_LT(on.walker_point_frames, off.walker_point_frames / 2);
  EXPECT_LT(on.ate, 0.012);
}
