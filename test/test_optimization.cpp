// SPDX-License-Identifier: GPL-3.0-or-later
// Pose-only optimization and local bundle adjustment on constructed problems.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <random>

#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/map/frame.h"
#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/camera/depth_noise.h"
#include "geoyolo_slam/optimization/ba_terms.h"
#include "geoyolo_slam/optimization/local_bundle_adjustment.h"
#include "geoyolo_slam/optimization/pose_optimizer.h"
#include "geoyolo_slam/optimization/reprojection_error.h"

using namespace geoyolo;

namespace {

camera::CameraConfig testCamera() {
  camera::CameraConfig c;
  c.width = 640, c.height = 480, c.fx = 525, c.fy = 525, c.cx = 319.5, c.cy = 239.5;
  return c;
}

features::ScaleInfo testScales() {
  features::ScaleInfo s;
  s.levels = 8;
  s.scale_factor = 1.2f;
  s.log_scale_factor = std::log(1.2f);
  for (int i = 0; i < 8; ++i) {
    s.scale.push_back(std::pow(1.2f, i));
    s.sigma2.push_back(s.scale.back() * s.scale.back());
    s.inv_sigma2.push_back(1.0f / s.sigma2.back());
  }
  return s;
}

Eigen::Isometry3d pose(double rx, double ry, double rz, double tx, double ty, double tz) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(rz, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(ry, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(rx, Eigen::Vector3d::UnitX()))
                   .matrix();
  T.translation() = Eigen::Vector3d(tx, ty, tz);
  return T;
}

// A frame observing random world points from T_cw with pixel noise; a share
// of the matches are wrong (random positions).
map::Frame makeFrame(const camera::PinholeCamera& cam, const Eigen::Isometry3d& T_cw, int n, double noise_px,
                     double outlier_share, std::mt19937& rng, std::vector<char>& is_outlier, double z_min = 1.0,
                     double z_max = 4.0, bool with_depth = true) {
  std::uniform_real_distribution<double> ux(0, 640), uy(0, 480), uz(z_min, z_max), u01(0, 1);
  std::normal_distribution<double> g(0, noise_px);
  map::Frame f;
  f.T_cw = T_cw;
  const Eigen::Isometry3d T_wc = T_cw.inverse();
  for (int i = 0; i < n; ++i) {
    const double z = uz(rng);
    const Eigen::Vector3d pc = cam.backProject(ux(rng), uy(rng), z);
    const Eigen::Vector3d pw = T_wc * pc;
    const bool wrong = u01(rng) < outlier_share;
    is_outlier.push_back(wrong);
    Eigen::Vector2d uv = cam.project(pc);
    double zo = z;
    if (wrong) {
      uv = Eigen::Vector2d(ux(rng), uy(rng));
      zo = uz(rng);
    }
    cv::KeyPoint kp(static_cast<float>(uv.x() + g(rng)), static_cast<float>(uv.y() + g(rng)), 31, 0, 1, 0);
    f.features.keypoints.push_back(kp);
    f.features.points.push_back(kp.pt);
    f.features.depth.push_back(static_cast<float>(zo));
    f.features.u_right.push_back(with_depth ? static_cast<float>(kp.pt.x - cam.bf() / zo + g(rng)) : -1.0f);
    f.map_points.push_back(std::make_shared<map::MapPoint>(i + 1, pw, nullptr));
    f.outlier.push_back(0);
  }
  return f;
}

}  // namespace

TEST(PoseOptimization, RecoversKnownPoseWithThirtyPercentOutliers) {
  const camera::PinholeCamera cam(testCamera());
  const features::ScaleInfo scales = testScales();
  std::mt19937 rng(5);
  const Eigen::Isometry3d truth = pose(0.1, -0.2, 0.05, 0.3, -0.1, 0.2);
  std::vector<char> is_outlier;
  map::Frame f = makeFrame(cam, truth, 400, 0.5, 0.3, rng, is_outlier);
  f.T_cw = truth * pose(0.03, -0.02, 0.04, 0.05, 0.04, -0.06);  // a rough initial guess
  const int inliers = optimization::optimizePose(f, cam, scales);
  const Eigen::Isometry3d err = truth.inverse() * f.T_cw;
  EXPECT_LT(err.translation().norm(), 0.003);
  EXPECT_LT(Eigen::AngleAxisd(err.rotation()).angle(), 0.001);
  int correct_flags = 0;
  for (size_t i = 0; i < f.size(); ++i) correct_flags += (f.outlier[i] != 0) == (is_outlier[i] != 0);
  EXPECT_GT(correct_flags, 0.97 * f.size());
  EXPECT_GT(inliers, 250);
}

TEST(PoseOptimization, KeptObservationsFollowTheirPointsAndSkipMovingOnes) {
  // A tracked frame's matches kept for later (Tracker::refineRecentFrames):
  // local BA then moves the map by 4 cm and 1 deg; posed again from its old
  // pose against the points where they are now, the frame follows them.
  // Points meanwhile believed moving (excluded) or bad are left out.
  const camera::PinholeCamera cam(testCamera());
  const features::ScaleInfo scales = testScales();
  std::mt19937 rng(8);
  const Eigen::Isometry3d truth = pose(0.05, 0.1, -0.02, 0.2, 0.1, -0.1);
  std::vector<char> is_outlier;
  map::Frame f = makeFrame(cam, truth, 300, 0.5, 0.0, rng, is_outlier);
  std::vector<optimization::PoseObservation> obs;
  for (size_t i = 0; i < f.size(); ++i) {
    const cv::Point2f& p = f.features.points[i];
    obs.push_back({f.map_points[i], Eigen::Vector3d(p.x, p.y, f.features.u_right[i]), 1.0});
  }
  const Eigen::Isometry3d shift = pose(0.0, 0.0175, 0.0, 0.04, 0.0, 0.0);  // the BA's correction of the map
  for (const map::MapPointPtr& mp : f.map_points) mp->setPosition(shift * mp->position());
  // A third of the points now on a moving object: they were moved 30 cm more.
  for (size_t i = 0; i < f.size(); i += 3) {
    f.map_points[i]->setPosition(f.map_points[i]->position() + Eigen::Vector3d(0.3, 0, 0));
    f.map_points[i]->setMovingBelief(0.99, true);
  }
  f.map_points[1]->setBad();
  ASSERT_TRUE(f.map_points[0]->isExcluded());
  Eigen::Isometry3d T = truth;
  const int inliers = optimization::optimizePose(obs, cam, T);
  const Eigen::Isometry3d expected = truth * shift.inverse();  // the same view of the moved points
  const Eigen::Isometry3d err = expected.inverse() * T;
  EXPECT_LT(err.translation().norm(), 0.003);
  EXPECT_LT(Eigen::AngleAxisd(err.rotation()).angle(), 0.001);
  EXPECT_GT(inliers, 180);
  EXPECT_LE(inliers, 199);  // 199 points neither excluded nor bad
  // Too few points left: the pose stays and nothing is claimed.
  std::vector<optimization::PoseObservation> few(obs.begin(), obs.begin() + 2);
  Eigen::Isometry3d U = truth;
  EXPECT_EQ(optimization::optimizePose(few, cam, U), 0);
  EXPECT_TRUE(U.isApprox(truth));
}

TEST(PoseOptimization, NonFiniteInputNeverYieldsANaNPose) {
  // Map points with NaN positions (a corrupted map) or a NaN initial pose:
  // the optimizer must keep a finite pose and report no inliers.
  const camera::PinholeCamera cam(testCamera());
  const features::ScaleInfo scales = testScales();
  std::mt19937 rng(6);
  const Eigen::Isometry3d truth = pose(0.1, 0.0, 0.0, 0.1, 0.0, 0.0);
  std::vector<char> is_outlier;
  map::Frame f = makeFrame(cam, truth, 100, 0.5, 0.0, rng, is_outlier);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (auto& mp : f.map_points) mp->setPosition(Eigen::Vector3d(nan, 0, 1));
  const Eigen::Isometry3d before = f.T_cw;
  EXPECT_EQ(optimization::optimizePose(f, cam, scales), 0);
  EXPECT_TRUE(f.T_cw.matrix().allFinite());
  EXPECT_TRUE(f.T_cw.isApprox(before));
  map::Frame g = makeFrame(cam, truth, 100, 0.5, 0.0, rng, is_outlier);
  g.T_cw.translation().x() = nan;
  EXPECT_EQ(optimization::optimizePose(g, cam, scales), 0);
}

TEST(PoseOptimization, AMotionPriorHoldsWhatFarPointsLeaveFreeAndYieldsToManyNearOnes) {
  // Far points without depth (a wall 6-8 m away, people hiding the rest):
  // a sideways shift and a turn look alike, and 1 px noise moves the pose
  // along that direction. A constant-velocity prior 5 mm / 0.1 deg from the
  // truth holds it there.
  const camera::PinholeCamera cam(testCamera());
  const features::ScaleInfo scales = testScales();
  const Eigen::Isometry3d truth = pose(0.02, -0.05, 0.01, 0.1, -0.05, 0.3);
  const Eigen::Isometry3d predicted = pose(0.0017, -0.0005, 0.0, 0.004, 0.003, 0.0) * truth;
  optimization::PosePrior prior;
  prior.T_cw = predicted;
  const double sr = 1.0 * M_PI / 180.0;
  prior.inv_sigma2_rotation = 1.0 / (sr * sr);
  prior.inv_sigma2_translation = 1.0 / (0.02 * 0.02);
  double free_err = 0, held_err = 0;
  const int trials = 20;
  for (int k = 0; k < trials; ++k) {
    std::mt19937 rng(100 + k);
    std::vector<char> is_outlier;
    map::Frame f = makeFrame(cam, truth, 40, 1.0, 0.0, rng, is_outlier, 6.0, 8.0, false);
    map::Frame g = f;
    f.T_cw = g.T_cw = predicted;
    optimization::optimizePose(f, cam, scales);
    optimization::optimizePose(g, cam, scales, &prior);
    free_err += (truth.inverse() * f.T_cw).translation().norm() / trials;
    held_err += (truth.inverse() * g.T_cw).translation().norm() / trials;
  }
  std::printf("far points only: mean translation error %.1f mm free, %.1f mm with the prior\n", 1e3 * free_err,
              1e3 * held_err);
  EXPECT_LT(held_err, 0.65 * free_err);  // measured: 19.2 mm free, 11.1 mm held
  EXPECT_LT(held_err, 0.015);

  // 400 near points with depth: the features decide, a prior 3 cm and
  // 1 deg off moves the pose by under 3 mm.
  std::mt19937 rng(7);
  std::vector<char> is_outlier;
  map::Frame f = makeFrame(cam, truth, 400, 0.5, 0.0, rng, is_outlier);
  prior.T_cw = pose(0.0, 0.017, 0.0, 0.03, 0.0, 0.0) * truth;
  f.T_cw = prior.T_cw;
  EXPECT_GT(optimization::optimizePose(f, cam, scales, &prior), 380);
  EXPECT_LT((truth.inverse() * f.T_cw).translation().norm(), 0.003);
}

TEST(ReprojectionJacobians, MatchNumericDifferencesOfTheResidual) {
  // The analytic Jacobians shared by the pose optimizer and local BA: of the
  // whitened (u, v, u_right) residual with respect to a left perturbation of
  // the pose and to the world point, against central differences.
  const camera::PinholeCamera cam(testCamera());
  const Eigen::Isometry3d T = pose(0.1, -0.2, 0.05, 0.3, -0.1, 0.2);
  const Eigen::Vector3d X(0.4, -0.3, 2.5);
  for (const bool stereo : {true, false}) {
    const optimization::Observation o{300, 200, stereo ? 280.0 : -1.0, 0.8, cam.fx(), cam.fy(),
                                      cam.cx(), cam.cy(), cam.bf()};
    auto residual = [&](const Eigen::Isometry3d& Tcw, const Eigen::Vector3d& x) {
      Eigen::Vector3d r = Eigen::Vector3d::Zero();
      EXPECT_TRUE(o.residual(Tcw * x, r.data()));
      return r;
    };
    const Eigen::Vector3d pc = T * X;
    const Eigen::Matrix3d Jproj =
        o.sqrt_info * optimization::projectionJacobian(pc, cam.fx(), cam.fy(), cam.bf(), stereo);
    const Eigen::Matrix<double, 3, 6> J_pose = Jproj * optimization::leftPerturbationJacobian(pc);
    const Eigen::Matrix3d J_point = Jproj * T.rotation();
    const double h = 1e-6;
    for (int k = 0; k < 6; ++k) {
      Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
      d(k) = h;
      auto step = [](const Eigen::Matrix<double, 6, 1>& delta) {
        Eigen::Isometry3d S = Eigen::Isometry3d::Identity();
        const Eigen::Vector3d w = delta.head<3>();
        if (w.norm() > 0) S.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
        S.translation() = delta.tail<3>();
        return S;
      };
      const Eigen::Vector3d num = (residual(step(d) * T, X) - residual(step(-d) * T, X)) / (2 * h);
      EXPECT_LT((num - J_pose.col(k)).norm(), 1e-5 * (1 + num.norm())) << "pose column " << k << " stereo " << stereo;
    }
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d e = Eigen::Vector3d::Unit(k) * h;
      const Eigen::Vector3d num = (residual(T, X + e) - residual(T, X - e)) / (2 * h);
      EXPECT_LT((num - J_point.col(k)).norm(), 1e-5 * (1 + num.norm())) << "point column " << k;
    }
    if (!stereo) {
      EXPECT_TRUE(J_pose.row(2).isZero()) << "a monocular observation has no third row";
    }
  }
}

namespace {

// Four keyframes over 300 points with depth, 0.3 px noise; every pose but the
// first (the gauge) and every point perturbed by about 2 cm.
struct PerturbedProblem {
  camera::PinholeCamera cam{testCamera()};
  features::ScaleInfo scales = testScales();
  map::Map m;
  std::vector<Eigen::Isometry3d> truth;
  std::vector<map::KeyFramePtr> kfs;

  PerturbedProblem() {
    std::mt19937 rng(11);
    std::normal_distribution<double> g(0, 0.3), perturb(0, 0.02);
    std::uniform_real_distribution<double> ux(20, 620), uy(20, 460), uz(1.5, 4.0);
    truth = {pose(0, 0, 0, 0, 0, 0), pose(0.02, -0.05, 0.01, 0.15, 0.02, 0.05),
             pose(-0.03, -0.1, 0.02, 0.3, -0.03, 0.08), pose(0.01, -0.15, 0.0, 0.45, 0.0, 0.12)};
    // World points seen from the first camera.
    std::vector<Eigen::Vector3d> points;
    for (int i = 0; i < 300; ++i) points.push_back(cam.backProject(ux(rng), uy(rng), uz(rng)));
    std::vector<map::MapPointPtr> mps;
    for (size_t i = 0; i < points.size(); ++i) mps.push_back(std::make_shared<map::MapPoint>(i + 1, points[i], nullptr));
    for (size_t k = 0; k < truth.size(); ++k) {
      features::FeatureSet f;
      std::vector<map::MapPointPtr> seen;
      for (size_t i = 0; i < points.size(); ++i) {
        const Eigen::Vector3d pc = truth[k] * points[i];
        const Eigen::Vector2d uv = cam.project(pc);
        if (pc.z() <= 0 || !cam.inImage(uv.x(), uv.y())) continue;
        cv::KeyPoint kp(static_cast<float>(uv.x() + g(rng)), static_cast<float>(uv.y() + g(rng)), 31, 0, 1, 0);
        f.keypoints.push_back(kp);
        f.points.push_back(kp.pt);
        f.depth.push_back(static_cast<float>(pc.z()));
        f.u_right.push_back(static_cast<float>(kp.pt.x - cam.bf() / pc.z() + g(rng)));
        seen.push_back(mps[i]);
      }
      f.descriptors = cv::Mat::zeros(static_cast<int>(f.keypoints.size()), 32, CV_8U);
      // Start from perturbed poses (the first stays: it fixes the gauge).
      Eigen::Isometry3d start = truth[k];
      if (k > 0) start = pose(perturb(rng) * 0.5, perturb(rng) * 0.5, perturb(rng) * 0.5, perturb(rng), perturb(rng), perturb(rng)) * truth[k];
      auto kf = std::make_shared<map::KeyFrame>(m.newKeyFrameId(), k, static_cast<double>(k), f, seen, start);
      for (size_t j = 0; j < seen.size(); ++j) seen[j]->addObservation(kf.get(), j);
      m.addKeyFrame(kf);
      kfs.push_back(kf);
    }
    for (auto& mp : mps) {
      mp->setPosition(mp->position() + Eigen::Vector3d(perturb(rng), perturb(rng), perturb(rng)));
      m.addMapPoint(mp);
    }
    for (auto& kf : kfs) kf->updateConnections();
    for (auto& mp : mps) mp->updateNormalAndDepth(scales);
  }
  double poseError() const {  // mean camera-centre error of the free keyframes, m
    double e = 0;
    for (size_t k = 1; k < kfs.size(); ++k) e += (kfs[k]->cameraCenter() - truth[k].inverse().translation()).norm();
    return e / static_cast<double>(kfs.size() - 1);
  }
  optimization::LocalBaStats solve(const optimization::LocalBaParams& params = {}) {
    return optimization::localBundleAdjustment(kfs.back(), m, cam, scales, params);
  }
};

}  // namespace

TEST(LocalBundleAdjustment, ReducesErrorOfAPerturbedProblem) {
  PerturbedProblem p;
  const double before = p.poseError();
  const auto stats = p.solve();
  EXPECT_EQ(stats.keyframes, 4);
  EXPECT_GT(stats.points, 250);
  EXPECT_LT(stats.final_cost, 0.2 * stats.initial_cost);
  EXPECT_GT(before, 0.01);
  EXPECT_LT(p.poseError(), 0.003) << "before " << before;
  EXPECT_TRUE(p.kfs[0]->pose().isApprox(p.truth[0], 1e-12)) << "the first keyframe is the fixed gauge";
}

// The global BA takes every keyframe, not a window around one: all but the
// first (the gauge) are free, and the perturbation is undone as by local BA.
TEST(GlobalBundleAdjustment, AdjustsEveryKeyFrameButTheFirst) {
  PerturbedProblem p;
  const double before = p.poseError();
  const auto stats = optimization::globalBundleAdjustment(p.m, p.cam, p.scales);
  EXPECT_EQ(stats.keyframes, 3);
  EXPECT_EQ(stats.fixed_keyframes, 1);
  EXPECT_GT(stats.points, 250);
  EXPECT_GT(stats.iterations, 0);
  EXPECT_LT(stats.final_cost, 0.2 * stats.initial_cost);
  EXPECT_LT(p.poseError(), 0.003) << "before " << before;
  EXPECT_TRUE(p.kfs[0]->pose().isApprox(p.truth[0], 1e-12));
}

// Beside local mapping (mapping::GlobalBaThread) keyframes and points are
// made while the global BA solves: the keyframe keeps its pose relative to
// its spanning-tree parent, the point its position in its reference
// keyframe, as ORB-SLAM's merge after a global BA.
TEST(GlobalBundleAdjustment, KeyFramesAndPointsMadeWhileItSolvesFollowTheCorrection) {
  PerturbedProblem p;
  map::KeyFramePtr late;
  map::MapPointPtr late_point;
  Eigen::Isometry3d late_to_parent = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d parent_before = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d in_late(0.2, -0.1, 2.5);
  auto meanwhile = [&] {
    std::lock_guard<std::mutex> lock(p.m.mutex());
    const map::KeyFramePtr& last = p.kfs.back();
    late = std::make_shared<map::KeyFrame>(p.m.newKeyFrameId(), 99, 99.0, last->features(), last->mapPoints(),
                                           pose(0.01, -0.02, 0.01, 0.05, 0.0, 0.02) * last->pose());
    p.m.addKeyFrame(late);
    // Its parent the newest keyframe (the first, which sees every point,
    // would be chosen by covisibility, and it is fixed).
    late->restoreGraph({{last.get(), 100}}, last.get(), false, Eigen::Isometry3d::Identity());
    ASSERT_EQ(late->parent(), last.get());
    parent_before = late->parent()->pose();
    late_to_parent = late->pose() * parent_before.inverse();
    late_point = std::make_shared<map::MapPoint>(1000, late->pose().inverse() * in_late, late.get());
    late_point->addObservation(late.get(), 0);
    p.m.addMapPoint(late_point);
  };
  const auto stats = optimization::globalBundleAdjustment(p.m, p.cam, p.scales, {}, nullptr, meanwhile);
  ASSERT_TRUE(late);
  EXPECT_EQ(stats.keyframes, 3) << "the late keyframe was not in the problem";
  EXPECT_EQ(stats.keyframes_followed, 1);
  EXPECT_EQ(stats.points_followed, 1);
  EXPECT_LT(p.poseError(), 0.003);
  EXPECT_GT((late->parent()->pose().translation() - parent_before.translation()).norm(), 1e-3)
      << "its parent was moved by the BA";
  EXPECT_TRUE((late->pose() * late->parent()->pose().inverse()).isApprox(late_to_parent, 1e-9));
  EXPECT_LT((late->pose() * late_point->position() - in_late).norm(), 1e-9);
}

// A loop corrected while it solves aborts it: nothing is written back.
TEST(GlobalBundleAdjustment, AnAbortedOneWritesNothing) {
  PerturbedProblem p;
  std::vector<Eigen::Isometry3d> before;
  for (const auto& kf : p.kfs) before.push_back(kf->pose());
  const Eigen::Vector3d point_before = (*p.m.mapPoints().begin())->position();
  std::atomic<bool> abort{false};
  const auto stats =
      optimization::globalBundleAdjustment(p.m, p.cam, p.scales, {}, &abort, [&] { abort = true; });
  EXPECT_TRUE(stats.aborted);
  for (size_t k = 0; k < p.kfs.size(); ++k) EXPECT_TRUE(p.kfs[k]->pose().isApprox(before[k], 0.0)) << k;
  EXPECT_EQ((*p.m.mapPoints().begin())->position(), point_before);
}

// The function tolerance of the config (mapping.ba_function_tolerance)
// stops each round once an iteration gains little: fewer iterations than
// Ceres' own 1e-6, the same poses within a fraction of the error left.
TEST(LocalBundleAdjustment, AFunctionToleranceStopsEarlyAtNearlyTheSameSolution) {
  PerturbedProblem tight, loose;
  optimization::LocalBaParams params;
  params.function_tolerance = 1e-6;
  const auto a = tight.solve(params);
  params.function_tolerance = 3e-4;
  const auto b = loose.solve(params);
  EXPECT_EQ(a.initial_cost, b.initial_cost) << "the same problem";
  EXPECT_LT(b.iterations, a.iterations);
  EXPECT_GE(b.iterations, 2);
  EXPECT_LT(b.final_cost, 1.01 * a.final_cost);
  EXPECT_LT(loose.poseError(), 0.003);
  double moved = 0;
  for (size_t k = 1; k < tight.kfs.size(); ++k) {
    moved = std::max(moved, (tight.kfs[k]->cameraCenter() - loose.kfs[k]->cameraCenter()).norm());
  }
  EXPECT_LT(moved, 5e-4) << "iterations " << a.iterations << " vs " << b.iterations;
}

namespace {

// Central differences of a cost function's residual with respect to each
// parameter block: pose blocks through the left-perturbed manifold (6
// tangent columns), others directly; compared with its analytic Jacobians.
void expectJacobiansMatch(const ceres::CostFunction& cost, std::vector<std::vector<double>> params,
                          const std::vector<bool>& is_pose, const char* what) {
  const int n = cost.num_residuals();
  const auto& sizes = cost.parameter_block_sizes();
  std::vector<double*> ptrs;
  for (auto& p : params) ptrs.push_back(p.data());
  std::vector<std::vector<double>> jac(params.size());
  std::vector<double*> jptrs;
  for (size_t b = 0; b < params.size(); ++b) {
    jac[b].assign(static_cast<size_t>(n * sizes[b]), 0.0);
    jptrs.push_back(jac[b].data());
  }
  std::vector<double> r(static_cast<size_t>(n));
  ASSERT_TRUE(cost.Evaluate(ptrs.data(), r.data(), jptrs.data()));
  const optimization::LeftPerturbedPose manifold;
  const double h = 1e-6;
  for (size_t b = 0; b < params.size(); ++b) {
    const int cols = is_pose[b] ? 6 : sizes[b];
    for (int c = 0; c < cols; ++c) {
      std::vector<double> plus = params[b], minus = params[b];
      if (is_pose[b]) {
        double d[6] = {0, 0, 0, 0, 0, 0};
        d[c] = h;
        manifold.Plus(params[b].data(), d, plus.data());
        d[c] = -h;
        manifold.Plus(params[b].data(), d, minus.data());
      } else {
        plus[static_cast<size_t>(c)] += h;
        minus[static_cast<size_t>(c)] -= h;
      }
      std::vector<double> rp(static_cast<size_t>(n)), rm(static_cast<size_t>(n));
      std::vector<double*> pp = ptrs, pm = ptrs;
      pp[b] = plus.data();
      pm[b] = minus.data();
      ASSERT_TRUE(cost.Evaluate(pp.data(), rp.data(), nullptr));
      ASSERT_TRUE(cost.Evaluate(pm.data(), rm.data(), nullptr));
      for (int i = 0; i < n; ++i) {
        const double num = (rp[static_cast<size_t>(i)] - rm[static_cast<size_t>(i)]) / (2 * h);
        const double ana = jac[b][static_cast<size_t>(i * sizes[b] + c)];
        EXPECT_NEAR(ana, num, 1e-5 * (1 + std::abs(num))) << what << ": block " << b << " row " << i << " col " << c;
      }
    }
    if (is_pose[b]) {  // the ambient columns beyond the tangent ones are zero
      for (int i = 0; i < n; ++i) {
        for (int c = 6; c < sizes[b]; ++c) EXPECT_EQ(jac[b][static_cast<size_t>(i * sizes[b] + c)], 0.0);
      }
    }
  }
}

std::vector<double> poseVector(const Eigen::Isometry3d& T) {
  const auto p = optimization::toPoseParams(T);
  return std::vector<double>(p.begin(), p.end());
}

}  // namespace

TEST(BackendFactors, JacobiansMatchNumericDifferences) {
  const Eigen::Isometry3d T1 = pose(0.1, -0.2, 0.05, 0.3, -0.1, 0.2);
  const Eigen::Isometry3d T2 = pose(0.05, -0.1, 0.15, -0.2, 0.1, 0.4);
  const optimization::RigidSegmentCost segment({Eigen::Vector3d(0.3, -0.1, 0.05), 0.02},
                                               {Eigen::Vector3d(0.28, -0.12, 0.1), 0.03});
  expectJacobiansMatch(segment, {poseVector(T1), poseVector(T2), {0.5, 0.2, 3.0}, {0.2, 0.3, 3.1}},
                       {true, true, false, false}, "rigid segment");
  const optimization::EpipolarCost epipolar(Eigen::Vector2d(0.12, -0.08), Eigen::Vector2d(0.02, -0.05), 525.0, 0.8);
  expectJacobiansMatch(epipolar, {poseVector(T1), poseVector(T2)}, {true, true}, "epipolar");
}

TEST(BackendFactors, TheEpipolarFactorAloneRecoversARotationWithoutDepth) {
  // Two keyframes and 200 matched features with no depth and no map point:
  // reprojection has nothing to work on. The second keyframe starts 1.5
  // degrees off; its epipolar links to the first turn it back.
  const camera::PinholeCamera cam(testCamera());
  const features::ScaleInfo scales = testScales();
  std::uniform_real_distribution<double> ux(20, 620), uy(20, 460), uz(1.0, 10.0);
  std::normal_distribution<double> g(0, 0.5);
  const Eigen::Isometry3d truth2 = pose(0.01, -0.03, 0.0, -0.25, 0.02, 0.05);
  const Eigen::Isometry3d start2 = pose(0.015, 0.02, -0.01, 0, 0, 0) * truth2;
  auto angleBetween = [](const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
    return Eigen::AngleAxisd(a.rotation() * b.rotation().transpose()).angle() * 180 / M_PI;
  };
  for (const bool with_epipolar : {false, true}) {
    std::mt19937 rng(5);
    map::Map m;
    features::FeatureSet f1, f2;
    for (int i = 0; i < 200; ++i) {
      const Eigen::Vector3d pw = cam.backProject(ux(rng), uy(rng), uz(rng));
      const Eigen::Vector3d pc2 = truth2 * pw;
      const Eigen::Vector2d uv1 = cam.project(pw), uv2 = cam.project(pc2);
      if (!cam.inImage(uv2.x(), uv2.y())) continue;
      for (auto [f, uv] : {std::pair<features::FeatureSet*, Eigen::Vector2d>{&f1, uv1}, {&f2, uv2}}) {
        cv::KeyPoint kp(static_cast<float>(uv.x() + g(rng)), static_cast<float>(uv.y() + g(rng)), 31, 0, 1, 0);
        f->keypoints.push_back(kp);
        f->points.push_back(kp.pt);
        f->depth.push_back(0.0f);
        f->u_right.push_back(-1.0f);
      }
    }
    const size_t n = f1.size();
    ASSERT_GT(n, 150u);
    f1.descriptors = f2.descriptors = cv::Mat::zeros(static_cast<int>(n), 32, CV_8U);
    auto kf1 = std::make_shared<map::KeyFrame>(m.newKeyFrameId(), 0, 0.0, f1, std::vector<map::MapPointPtr>(n),
                                               Eigen::Isometry3d::Identity());
    auto kf2 = std::make_shared<map::KeyFrame>(m.newKeyFrameId(), 1, 1.0, f2, std::vector<map::MapPointPtr>(n), start2);
    kf1->setAnchor();
    m.addKeyFrame(kf1);
    m.addKeyFrame(kf2);
    for (uint32_t i = 0; i < n; ++i) kf2->epipolar_links.push_back({kf1->id(), i, i});
    optimization::LocalBaParams params;
    params.epipolar = with_epipolar;
    const auto stats = optimization::localBundleAdjustment(kf2, m, cam, scales, params);
    const double error = angleBetween(kf2->pose(), truth2);
    std::printf("epipolar %s: %zu matches, %.3f degrees off (from %.3f)\n", with_epipolar ? "on" : "off", n, error,
                angleBetween(start2, truth2));
    if (with_epipolar) {
      EXPECT_EQ(stats.epipolar_factors, static_cast<int>(n));
      EXPECT_LT(stats.epipolar_outliers, static_cast<int>(n / 20));
      // What is left is the two-view ambiguity between a turn and a sideways
      // shift at 0.5 px noise (measured 0.055 degrees; the least-squares
      // optimum's own error: on other draws the truth's chi-square was no
      // lower than the optimum's).
      EXPECT_LT(error, 0.1 * angleBetween(start2, truth2)) << "degrees, from " << angleBetween(start2, truth2);
    } else {
      EXPECT_EQ(stats.epipolar_factors, 0);
      EXPECT_GT(error, 1.0) << "without the factor nothing moves the pose";
    }
    EXPECT_TRUE(kf1->pose().isApprox(Eigen::Isometry3d::Identity(), 1e-12)) << "the anchor stays";
  }
}

TEST(BackendFactors, RigidSegmentsHoldAStaticObjectTogether) {
  // A chair 3.6-4.2 m away, beyond close_depth: reprojection takes its
  // features as monocular and, over a 4 cm baseline, hardly fixes how far
  // along their rays its points lie. They start pulled apart along the rays
  // by the depth noise;
  // the rigid-segment factors bring the depths back in (with their noise)
  // and the pairs return to their measured length. When the newest keyframe
  // judges the chair moving, no factor is made.
  const camera::PinholeCamera cam(testCamera());
  const features::ScaleInfo scales = testScales();
  const std::vector<Eigen::Isometry3d> truth = {pose(0, 0, 0, 0, 0, 0), pose(0, -0.01, 0, 0.015, 0, 0),
                                                pose(0, -0.02, 0.005, 0.03, 0.005, 0),
                                                pose(0.005, -0.025, 0.005, 0.04, 0.005, 0.01)};
  // outline: the first chair point is a corner on the chair's outline, its
  // depth in every keyframe that of the wall 1.2 m behind.
  auto run = [&](bool segments, bool moving_at_end, double* mean_error, optimization::LocalBaStats* out,
                 bool outline = false) {
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> ux(40, 600), uy(40, 440), uz(1.2, 2.5), chair_u(250, 390),
        chair_v(180, 300), chair_z(3.6, 4.2);
    std::normal_distribution<double> g(0, 0.3), unit(0, 1);
    map::Map m;
    std::vector<Eigen::Vector3d> world;
    std::vector<bool> on_chair;
    for (int i = 0; i < 150; ++i) world.push_back(cam.backProject(ux(rng), uy(rng), uz(rng))), on_chair.push_back(false);
    for (int i = 0; i < 7; ++i) {
      world.push_back(cam.backProject(chair_u(rng), chair_v(rng), chair_z(rng)));
      on_chair.push_back(true);
    }
    std::vector<map::MapPointPtr> mps;
    for (size_t i = 0; i < world.size(); ++i) mps.push_back(std::make_shared<map::MapPoint>(i + 1, world[i], nullptr));
    std::vector<map::KeyFramePtr> kfs;
    for (size_t k = 0; k < truth.size(); ++k) {
      features::FeatureSet f;
      for (size_t i = 0; i < world.size(); ++i) {
        const Eigen::Vector3d pc = truth[k] * world[i];
        const Eigen::Vector2d uv = cam.project(pc);
        cv::KeyPoint kp(static_cast<float>(uv.x() + g(rng)), static_cast<float>(uv.y() + g(rng)), 31, 0, 1, 0);
        f.keypoints.push_back(kp);
        f.points.push_back(kp.pt);
        const double z = pc.z() + camera::depthSigma(pc.z()) * unit(rng) + (outline && i == 150 ? 1.2 : 0.0);
        f.depth.push_back(static_cast<float>(z));
        // The chair is beyond close_depth: a monocular observation with a depth.
        f.u_right.push_back(on_chair[i] ? -1.0f : static_cast<float>(kp.pt.x - cam.bf() / z));
        f.instance.push_back(on_chair[i] ? 1 : 0);
      }
      f.descriptors = cv::Mat::zeros(static_cast<int>(f.size()), 32, CV_8U);
      auto kf = std::make_shared<map::KeyFrame>(m.newKeyFrameId(), k, static_cast<double>(k), f, mps, truth[k]);
      map::TrackedObject chair;
      chair.label = 1;
      chair.track_id = 7;
      chair.class_name = "chair";
      chair.state = moving_at_end && k + 1 == truth.size() ? map::MotionState::kMoving : map::MotionState::kStatic;
      kf->objects.push_back(chair);
      if (k == 0) kf->setAnchor();
      for (size_t j = 0; j < mps.size(); ++j) mps[j]->addObservation(kf.get(), j);
      m.addKeyFrame(kf);
      kfs.push_back(kf);
    }
    // Chair points pulled apart along the first camera's rays by noise,
    // alternately 2.5 sigma(z) nearer and farther (6-8 cm): within what a
    // segment's depths may correct (kChi2DepthAgreement).
    for (size_t i = 0; i < mps.size(); ++i) {
      const double shift = 1.5 * camera::depthSigma(world[i].z());
      if (on_chair[i]) mps[i]->setPosition(world[i] * (1.0 + ((i % 2) ? shift : -shift) / world[i].norm()));
      m.addMapPoint(mps[i]);
    }
    for (auto& kf : kfs) kf->updateConnections();
    for (auto& mp : mps) mp->updateNormalAndDepth(scales);
    optimization::LocalBaParams params;
    params.rigid_segments = segments;
    *out = optimization::localBundleAdjustment(kfs.back(), m, cam, scales, params);
    // Every pair of chair points: how far their distance is from the truth.
    double sum = 0;
    int pairs = 0;
    for (size_t i = 0; i < mps.size(); ++i) {
      for (size_t j = i + 1; j < mps.size(); ++j) {
        if (!on_chair[i] || !on_chair[j]) continue;
        sum += std::abs((mps[i]->position() - mps[j]->position()).norm() - (world[i] - world[j]).norm());
        ++pairs;
      }
    }
    *mean_error = sum / pairs;
  };
  double off = 0, on = 0, moving = 0;
  optimization::LocalBaStats s_off, s_on, s_moving;
  run(false, false, &off, &s_off);
  run(true, false, &on, &s_on);
  run(true, true, &moving, &s_moving);
  EXPECT_EQ(s_off.rigid_factors, 0);
  // A star over the 7 points (a centre, 6 leaves) for each of the 3
  // consecutive keyframe pairs, less segments shorter than 0.1 m.
  EXPECT_GE(s_on.rigid_factors, 12);
  EXPECT_LE(s_on.rigid_factors, 18);
  EXPECT_EQ(s_moving.rigid_factors, 0) << "the newest keyframe judges the chair moving";
  EXPECT_GT(off, 0.1) << "monocular reprojection alone leaves the chair pulled apart";
  EXPECT_LT(on, 0.5 * off) << "segments hold it together: off " << off << " m, on " << on << " m";
  EXPECT_EQ(s_on.rigid_outliers, 0);
  EXPECT_LT(on, 0.02);

  // The outline corner's depth is 30 % behind its map point: its segments
  // are not made (they would pull the chair towards the wall until the
  // outlier rule dropped them), the others still hold the chair.
  double outlined = 0;
  optimization::LocalBaStats s_outline;
  run(true, false, &outlined, &s_outline, true);
  EXPECT_LT(s_outline.rigid_factors, s_on.rigid_factors);
  EXPECT_GE(s_outline.rigid_factors, 9);
  EXPECT_EQ(s_outline.rigid_outliers, 0);
  EXPECT_LT(outlined, 0.5 * off) << "outline: " << outlined << " m";
  std::printf("chair pairs' length error: off %.4f m, on %.4f m (%d segments), outline corner %.4f m (%d segments)\n",
              off, on, s_on.rigid_factors, outlined, s_outline.rigid_factors);
}
