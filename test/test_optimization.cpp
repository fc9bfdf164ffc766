// SPDX-License-Identifier: GPL-3.0-or-later
// Pose-only optimization and local bundle adjustment on constructed problems.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/map/frame.h"
#include "geoyolo_slam/map/map.h"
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

TEST(LocalBundleAdjustment, ReducesErrorOfAPerturbedProblem) {
  const camera::PinholeCamera cam(testCamera());
  const features::ScaleInfo scales = testScales();
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0, 0.3), perturb(0, 0.02);
  std::uniform_real_distribution<double> ux(20, 620), uy(20, 460), uz(1.5, 4.0);
  map::Map m;
  const std::vector<Eigen::Isometry3d> truth = {pose(0, 0, 0, 0, 0, 0), pose(0.02, -0.05, 0.01, 0.15, 0.02, 0.05),
                                                pose(-0.03, -0.1, 0.02, 0.3, -0.03, 0.08),
                                                pose(0.01, -0.15, 0.0, 0.45, 0.0, 0.12)};
  // World points seen from the first camera.
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 300; ++i) points.push_back(cam.backProject(ux(rng), uy(rng), uz(rng)));
  std::vector<map::KeyFramePtr> kfs;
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
  auto poseError = [&] {
    double e = 0;
    for (size_t k = 1; k < kfs.size(); ++k) e += (kfs[k]->cameraCenter() - truth[k].inverse().translation()).norm();
    return e / (kfs.size() - 1);
  };
  const double before = poseError();
  const auto stats = optimization::localBundleAdjustment(kfs.back(), m, cam, scales);
  EXPECT_EQ(stats.keyframes, 4);
  EXPECT_GT(stats.points, 250);
  EXPECT_LT(stats.final_cost, 0.2 * stats.initial_cost);
  EXPECT_GT(before, 0.01);
  EXPECT_LT(poseError(), 0.003) << "before " << before;
  EXPECT_TRUE(kfs[0]->pose().isApprox(truth[0], 1e-12)) << "the first keyframe is the fixed gauge";
}
