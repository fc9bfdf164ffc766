// SPDX-License-Identifier: GPL-3.0-or-later
// The synthetic generator against analytic geometry: rendered depth lies on
// the known room planes, sensor noise follows the Kinect model, masks cover the
// projected objects, motion flags follow the script, outputs read back.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/io/depth.h"
#include "geoyolo_slam/io/tum_dataset.h"
#include "geoyolo_slam/synth/sequence.h"
#include "test_support.h"

using namespace geoyolo;
using synth::SyntheticScene;

namespace {

SyntheticScene walkingScene(synth::CameraMotion motion = synth::CameraMotion::kXyz) {
  return SyntheticScene(synth::SceneContent::kWalking, motion, 1);
}

Eigen::Vector3d rayWorld(const Eigen::Isometry3d& T_wc, const camera::Intrinsics& K, int u, int v) {
  return T_wc.rotation() * Eigen::Vector3d((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
}

}  // namespace

TEST(Scenario, ParsesNamesAndRejectsUnknown) {
  synth::SceneContent c;
  synth::CameraMotion m;
  synth::parseScenario("walking_halfsphere", c, m);
  EXPECT_EQ(c, synth::SceneContent::kWalking);
  EXPECT_EQ(m, synth::CameraMotion::kHalfsphere);
  synth::parseScenario("empty_static", c, m);
  EXPECT_EQ(c, synth::SceneContent::kEmpty);
  EXPECT_THROW(synth::parseScenario("walking_sideways", c, m), Error);
  EXPECT_THROW(synth::parseScenario("dancing_xyz", c, m), Error);
  synth::parseScenario("walking_loop", c, m);
  EXPECT_EQ(m, synth::CameraMotion::kLoop);
  EXPECT_THROW(synth::parseScenario("crowd_loop", c, m), Error);  // its walkers would cross the circle
  synth::parseScenario("companion_loop", c, m);
  EXPECT_EQ(c, synth::SceneContent::kCompanion);
  EXPECT_THROW(synth::parseScenario("companion_xyz", c, m), Error);  // it walks ahead of the loop camera only
  EXPECT_EQ(synth::scenarioNames().size(), 20u);
}

TEST(Scenario, TheCompanionStaysAheadOfTheLoopCamera) {
  // The same person in view, in front of every wall in turn: 0.8 m ahead of
  // the camera all the way round, and moving.
  const synth::SyntheticScene scene(synth::SceneContent::kCompanion, synth::CameraMotion::kLoop, 1);
  for (double t = 0; t < synth::kLoopPeriodSeconds; t += 1.0) {
    const Eigen::Isometry3d T_wc = scene.cameraPose(t);
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = -lo;
    for (const synth::Box& b : scene.instanceBoxesAt(synth::SyntheticScene::kWalkingPerson, t)) {
      const Eigen::Vector3d c = T_wc.inverse() * b.center.cast<double>();  // in the camera frame
      lo = lo.cwiseMin(c), hi = hi.cwiseMax(c);
    }
    ASSERT_LT(lo.x(), hi.x()) << "no person at t = " << t;
    const Eigen::Vector3d mid = 0.5 * (lo + hi);
    EXPECT_NEAR(mid.z(), 0.8, 0.2) << "t = " << t;   // ahead, along the optical axis
    EXPECT_LT(std::abs(mid.x()), 0.3) << "t = " << t;  // in the middle of the view
    EXPECT_TRUE(scene.isMoving(synth::SyntheticScene::kWalkingPerson, t));
  }
}

TEST(Scenario, TheLoopCameraTurnsOnceAndComesBackToEachPlace) {
  const SyntheticScene scene = walkingScene(synth::CameraMotion::kLoop);
  double turned = 0;  // heading travelled, radians
  Eigen::Vector3d last_heading = scene.cameraPose(0).rotation().col(2);
  const double step = 1.0 / 30;
  for (double t = step; t <= synth::kLoopPeriodSeconds + 1e-9; t += step) {
    const Eigen::Isometry3d T = scene.cameraPose(t);
    const Eigen::Vector3d heading = T.rotation().col(2);
    Eigen::Vector2d a(last_heading.x(), last_heading.y()), b(heading.x(), heading.y());
    turned += std::atan2(a.x() * b.y() - a.y() * b.x(), a.dot(b));
    last_heading = heading;
    // Inside the room, away from the walker's path (y = 1.75 m) and the walls.
    EXPECT_LT((T.translation() - Eigen::Vector3d(0, 0.4, 1.3)).head<2>().norm(), 0.51);
  }
  EXPECT_NEAR(turned, 2 * M_PI, 0.01);
  for (double t : {0.0, 3.3, 9.1}) {
    const Eigen::Isometry3d a = scene.cameraPose(t), b = scene.cameraPose(t + synth::kLoopPeriodSeconds);
    EXPECT_LT((a.translation() - b.translation()).norm(), 1e-9);
    EXPECT_LT((a.rotation() - b.rotation()).norm(), 1e-9);
    // Half a turn later it looks the other way.
    const Eigen::Isometry3d c = scene.cameraPose(t + synth::kLoopPeriodSeconds / 2);
    EXPECT_LT(a.rotation().col(2).dot(c.rotation().col(2)), -0.95);
  }
}

TEST(Renderer, DepthLiesOnTheFloorAndBackWallPlanes) {
  const SyntheticScene scene = walkingScene();
  const camera::Intrinsics K;
  for (double t : {0.0, 2.5, 7.0}) {
    const Eigen::Isometry3d T = scene.cameraPose(t);
    const synth::RenderedView v = synth::renderView(scene.boxesAt(t), T, K);
    int floor_rays = 0, floor_seen = 0, behind = 0, wall_seen = 0;
    for (int r = 0; r < K.height; r += 3) {
      for (int c = 0; c < K.width; c += 3) {
        const Eigen::Vector3d d = rayWorld(T, K, c, r);
        const double z = v.depth_m.at<float>(r, c);
        ASSERT_GT(z, 0.0) << "every ray inside the room hits something";
        // Analytic intersections: floor z = 0, back wall y = 3.0.
        double t_plane = 1e9;
        if (d.z() < -1e-6) t_plane = std::min(t_plane, -T.translation().z() / d.z());
        const double t_wall = d.y() > 1e-6 ? (3.0 - T.translation().y()) / d.y() : 1e9;
        if (t_plane < t_wall && t_plane < 1e8) {
          const Eigen::Vector3d hit = T.translation() + t_plane * d;
          if (std::abs(hit.x()) < 2.6 && hit.y() > -2.2 && hit.y() < 3.0) {
            ++floor_rays;
            if (z > t_plane + 1e-3) ++behind;  // nothing can be seen through the floor
            if (std::abs(z - t_plane) < 1e-3 * t_plane) ++floor_seen;
          }
        } else if (t_wall < 1e8 && std::abs(z - t_wall) < 1e-3 * t_wall) {
          ++wall_seen;
        }
      }
    }
    EXPECT_EQ(behind, 0) << "t=" << t;
    EXPECT_GT(floor_rays, 1000) << "t=" << t;
    EXPECT_GT(floor_seen, floor_rays / 5) << "floor mostly occluded? t=" << t;
    EXPECT_GT(wall_seen, 500) << "t=" << t;
  }
}

TEST(Renderer, SensorDepthBackProjectsOntoTheFloorWithinKinectNoise) {
  const SyntheticScene scene(synth::SceneContent::kEmpty, synth::CameraMotion::kRpy, 4);
  const camera::Intrinsics K;
  const double t = 1.3;
  const Eigen::Isometry3d T = scene.cameraPose(t);
  const synth::RenderedView v = synth::renderView(scene.boxesAt(t), T, K);
  cv::Mat bgr, depth;
  synth::applySensorModel(v, synth::SensorModel{}, 4, 39, bgr, depth);
  // Through the 16-bit PNG encoding, as written to disk.
  const cv::Mat decoded = io::decodeDepth(io::encodeDepth16(depth, 5000.0), camera::DepthSpec{}, "synthetic");
  int n = 0, within = 0;
  double sum_sq_norm = 0;
  for (int r = 0; r < K.height; r += 2) {
    for (int c = 0; c < K.width; c += 2) {
      const double z = decoded.at<float>(r, c), z_true = v.depth_m.at<float>(r, c);
      if (z <= 0) continue;
      const Eigen::Vector3d d = rayWorld(T, K, c, r);
      const Eigen::Vector3d p_true = T.translation() + z_true * d;
      if (p_true.z() > 1e-3) continue;  // floor pixels only (the rug is 6 mm high)
      const Eigen::Vector3d p = T.translation() + z * d;
      const double sigma_height = synth::kinectDepthSigma(z_true) * std::abs(d.z());
      const double err = std::abs(p.z() - 0.0);
      ++n;
      if (err < 4 * sigma_height + 2e-4) ++within;
      sum_sq_norm += (err / sigma_height) * (err / sigma_height);
    }
  }
  ASSERT_GT(n, 2000);
  EXPECT_GT(within, 0.995 * n);
  // Noise is really there and of the modelled size (normalised RMS ~ 1).
  EXPECT_NEAR(std::sqrt(sum_sq_norm / n), 1.0, 0.15);
}

TEST(Renderer, HolesConcentrateAtObjectBordersAndFarRange) {
  const SyntheticScene scene = walkingScene();
  const camera::Intrinsics K;
  const synth::RenderedView v = synth::renderView(scene.boxesAt(1.0), scene.cameraPose(1.0), K);
  cv::Mat bgr, depth;
  synth::applySensorModel(v, synth::SensorModel{}, 1, 30, bgr, depth);
  cv::Mat edges;
  cv::Laplacian(v.depth_m, edges, CV_32F);
  int edge_n = 0, edge_holes = 0, flat_n = 0, flat_holes = 0;
  for (int r = 1; r < K.height - 1; ++r) {
    for (int c = 1; c < K.width - 1; ++c) {
      const float z = v.depth_m.at<float>(r, c);
      if (z > 4.5f) {
        EXPECT_EQ(depth.at<float>(r, c), 0.0f);
        continue;
      }
      const bool edge = std::abs(edges.at<float>(r, c)) > 0.1f * z;
      (edge ? edge_n : flat_n)++;
      if (depth.at<float>(r, c) == 0) (edge ? edge_holes : flat_holes)++;
    }
  }
  ASSERT_GT(edge_n, 500);
  const double edge_rate = edge_holes / static_cast<double>(edge_n);
  const double flat_rate = flat_holes / static_cast<double>(flat_n);
  EXPECT_GT(edge_rate, 0.3);
  EXPECT_LT(flat_rate, 0.05);
}

TEST(Renderer, MasksCoverTheProjectedObjects) {
  const SyntheticScene scene = walkingScene(synth::CameraMotion::kStatic);
  const camera::Intrinsics K;
  int checked = 0;
  for (double t = 0.0; t < 10.0; t += 0.5) {
    const Eigen::Isometry3d T = scene.cameraPose(t);
    const synth::RenderedView v = synth::renderView(scene.boxesAt(t), T, K);
    for (uint16_t id : {SyntheticScene::kWalkingPerson, SyntheticScene::kCarriedBox, SyntheticScene::kSeatedPerson}) {
      // Projected bounding rectangle of the instance's boxes.
      double umin = 1e9, umax = -1e9, vmin = 1e9, vmax = -1e9;
      const auto boxes = scene.instanceBoxesAt(id, t);
      ASSERT_FALSE(boxes.empty());
      for (const synth::Box& b : boxes) {
        for (int k = 0; k < 8; ++k) {
          const Eigen::Vector3f corner(k & 1 ? b.half.x() : -b.half.x(), k & 2 ? b.half.y() : -b.half.y(),
                                       k & 4 ? b.half.z() : -b.half.z());
          const Eigen::Vector3d pc = T.inverse() * (b.center + b.R_wb * corner).cast<double>();
          umin = std::min(umin, K.fx * pc.x() / pc.z() + K.cx);
          umax = std::max(umax, K.fx * pc.x() / pc.z() + K.cx);
          vmin = std::min(vmin, K.fy * pc.y() / pc.z() + K.cy);
          vmax = std::max(vmax, K.fy * pc.y() / pc.z() + K.cy);
        }
      }
      const cv::Mat mask = v.labels == id;
      const int area = cv::countNonZero(mask);
      if (area == 0) continue;
      const cv::Rect bbox = cv::boundingRect(mask);
      EXPECT_GE(bbox.x, std::floor(umin) - 1) << "id " << id << " t " << t;
      EXPECT_LE(bbox.x + bbox.width, std::ceil(umax) + 1);
      EXPECT_GE(bbox.y, std::floor(vmin) - 1);
      EXPECT_LE(bbox.y + bbox.height, std::ceil(vmax) + 1);
      // The first box of a body is the torso (of the box: the box): its centre
      // projects inside the mask unless something stands in front.
      const Eigen::Vector3d pc = T.inverse() * boxes[0].center.cast<double>();
      const int u = static_cast<int>(std::lround(K.fx * pc.x() / pc.z() + K.cx));
      const int vv = static_cast<int>(std::lround(K.fy * pc.y() / pc.z() + K.cy));
      if (u >= 0 && u < K.width && vv >= 0 && vv < K.height && v.labels.at<uint16_t>(vv, u) != 0 &&
          v.labels.at<uint16_t>(vv, u) != id) {
        continue;  // occluded by another instance
      }
      if (u >= 0 && u < K.width && vv >= 0 && vv < K.height && v.depth_m.at<float>(vv, u) > pc.z() - 0.3) {
        EXPECT_EQ(v.labels.at<uint16_t>(vv, u), id) << "t " << t;
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 20);
}

TEST(Scene, MotionFlagsFollowTheScript) {
  const SyntheticScene scene = walkingScene();
  int box_moving = 0, box_frames = 0;
  for (int i = 0; i < 360; ++i) {
    const double t = i / 30.0;
    EXPECT_TRUE(scene.isMoving(SyntheticScene::kWalkingPerson, t));
    EXPECT_FALSE(scene.isMoving(SyntheticScene::kSeatedPerson, t));
    EXPECT_FALSE(scene.isMoving(SyntheticScene::kChair, t));
    ++box_frames;
    if (scene.isMoving(SyntheticScene::kCarriedBox, t)) ++box_moving;
  }
  EXPECT_FALSE(scene.isMoving(SyntheticScene::kCarriedBox, 1.0));
  EXPECT_TRUE(scene.isMoving(SyntheticScene::kCarriedBox, 4.5));
  EXPECT_FALSE(scene.isMoving(SyntheticScene::kCarriedBox, 7.5));
  // Causal at the carry's ends: the frame at its start still shows the box at
  // rest, the frame at its end shows where the last interval brought it.
  EXPECT_FALSE(scene.isMoving(SyntheticScene::kCarriedBox, 3.0));
  EXPECT_TRUE(scene.isMoving(SyntheticScene::kCarriedBox, 3.0 + 1.0 / 30));
  EXPECT_TRUE(scene.isMoving(SyntheticScene::kCarriedBox, 6.0));
  EXPECT_FALSE(scene.isMoving(SyntheticScene::kCarriedBox, 6.0 + 1.0 / 30));
  EXPECT_FALSE(scene.isMoving(SyntheticScene::kCarriedBox, 9.0));
  EXPECT_GT(box_moving, box_frames / 3);
  EXPECT_LT(box_moving, box_frames * 2 / 3);
  // The walking person's torso really moves ~0.7 m/s; the seated one not at all.
  const auto a = scene.instanceBoxesAt(SyntheticScene::kWalkingPerson, 1.0)[0].center;
  const auto b = scene.instanceBoxesAt(SyntheticScene::kWalkingPerson, 1.1)[0].center;
  EXPECT_NEAR((a - b).norm(), 0.07, 0.01);
  const auto s0 = scene.instanceBoxesAt(SyntheticScene::kSeatedPerson, 1.0)[0].center;
  const auto s1 = scene.instanceBoxesAt(SyntheticScene::kSeatedPerson, 8.0)[0].center;
  EXPECT_EQ((s0 - s1).norm(), 0.0f);
  // Static-world content has no moving instance at all.
  const SyntheticScene sitting(synth::SceneContent::kSitting, synth::CameraMotion::kXyz, 1);
  EXPECT_TRUE(sitting.instanceBoxesAt(SyntheticScene::kWalkingPerson, 1.0).empty());
}

TEST(Renderer, TextureGivesOrbFeaturesEverywhere) {
  const SyntheticScene scene = walkingScene();
  const camera::Intrinsics K;
  const synth::RenderedView v = synth::renderView(scene.boxesAt(0.0), scene.cameraPose(0.0), K);
  cv::Mat bgr, depth, grey;
  synth::applySensorModel(v, synth::SensorModel{}, 1, 0, bgr, depth);
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  std::vector<cv::KeyPoint> kps;
  cv::ORB::create(1000)->detect(grey, kps);
  EXPECT_GT(kps.size(), 900u);
  // Coverage: features in most cells of a 4x4 grid.
  bool cell[4][4] = {};
  for (const auto& k : kps) cell[static_cast<int>(k.pt.y * 4 / K.height)][static_cast<int>(k.pt.x * 4 / K.width)] = true;
  int covered = 0;
  for (auto& row : cell) for (bool c : row) covered += c;
  EXPECT_GE(covered, 14);
}

TEST(Sequence, WritesTumLayoutThatReadsBack) {
  const std::string dir = test::makeTempDir("synth");
  synth::SequenceOptions o;
  o.scenario = "walking_rpy";
  o.frames = 6;
  o.seed = 2;
  o.out_dir = dir;
  const auto summary = synth::generateSequence(o);
  EXPECT_EQ(summary.frames, 6);
  EXPECT_GT(summary.mean_valid_depth_fraction, 0.8);
  const camera::CameraConfig cam = io::loadCameraConfig(test::configPath("synthetic.yaml"));
  io::TumDatasetReader reader(dir, {cam.max_association_dt_s, cam.depth});
  ASSERT_EQ(reader.size(), 6u);
  ASSERT_EQ(reader.groundtruth().size(), 6u);
  const SyntheticScene scene(synth::SceneContent::kWalking, synth::CameraMotion::kRpy, 2);
  for (size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(reader.records()[i].depth_stamp - reader.records()[i].rgb_stamp, 0.002, 1e-5);
    EXPECT_TRUE(reader.groundtruth()[i].pose.isApprox(scene.cameraPose(i / 30.0), 1e-6));
  }
  const io::RgbdFrame f = reader.load(3);
  EXPECT_EQ(f.bgr.size(), cv::Size(cam.width, cam.height));
  const cv::Mat labels = cv::imread(dir + "/masks/" + synth::formatStamp(f.stamp) + ".png", cv::IMREAD_UNCHANGED);
  ASSERT_EQ(labels.type(), CV_16UC1);
  EXPECT_GT(cv::countNonZero(labels == SyntheticScene::kSeatedPerson), 200);
  EXPECT_TRUE(std::filesystem::exists(dir + "/objects.json"));
  // Determinism: a second run gives identical images.
  const std::string dir2 = test::makeTempDir("synth2");
  o.out_dir = dir2;
  synth::generateSequence(o);
  const std::string name = synth::formatStamp(f.stamp) + ".png";
  const cv::Mat a = cv::imread(dir + "/rgb/" + name), b = cv::imread(dir2 + "/rgb/" + name);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
  EXPECT_THROW(synth::generateSequence({"walking_nowhere", 3, 1, dir2}), Error);
}

TEST(Renderer, AShorterRangeLeavesTheFarWallsWithoutDepth) {
  // geoyolo_synth --max-depth: nothing beyond the range, nothing else lost.
  const SyntheticScene scene(synth::SceneContent::kWalking, synth::CameraMotion::kXyz, 2);
  const camera::Intrinsics K;
  const synth::RenderedView v = synth::renderView(scene.boxesAt(0.5), scene.cameraPose(0.5), K);
  synth::SensorModel full, cut;
  cut.max_depth_m = 3.0;
  cv::Mat bgr, depth_full, depth_cut;
  synth::applySensorModel(v, full, 2, 15, bgr, depth_full);
  synth::applySensorModel(v, cut, 2, 15, bgr, depth_cut);
  int valid_full = 0, valid_cut = 0, beyond = 0, near_lost = 0;
  for (int r = 0; r < K.height; ++r) {
    for (int c = 0; c < K.width; ++c) {
      const float zf = depth_full.at<float>(r, c), zc = depth_cut.at<float>(r, c);
      valid_full += zf > 0;
      valid_cut += zc > 0;
      beyond += zc > 3.0f + 0.05f;
      near_lost += zf > 0 && zf < 2.8f && zc <= 0;
    }
  }
  EXPECT_EQ(beyond, 0);
  EXPECT_EQ(near_lost, 0) << "pixels well inside the range keep their depth";
  EXPECT_GT(valid_full, 0.8 * K.width * K.height);
  EXPECT_LT(valid_cut, 0.6 * valid_full) << "the far walls lose their depth";
}
