// SPDX-License-Identifier: GPL-3.0-or-later
// Trajectory evaluation: statistics, association, alignment, ATE, RPE, Bonn
// groundtruth conversion -- on analytic cases and on the real Bonn groundtruth.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/eval/trajectory_eval.h"
#include "test_support.h"

using namespace geoyolo;

namespace {

// A smooth hand-held-like trajectory: 30 Hz, translation loops, rotation wobble.
io::Trajectory makeTrajectory(int n, double t0 = 100.0) {
  io::Trajectory t;
  for (int i = 0; i < n; ++i) {
    const double s = i / 30.0;
    io::StampedPose p;
    p.stamp = t0 + s;
    p.pose.translation() = Eigen::Vector3d(std::sin(0.7 * s), 0.5 * std::cos(0.4 * s), 0.2 * s);
    p.pose.linear() = (Eigen::AngleAxisd(0.3 * std::sin(s), Eigen::Vector3d::UnitZ()) *
                       Eigen::AngleAxisd(0.2 * std::cos(0.5 * s), Eigen::Vector3d::UnitX()))
                          .matrix();
    t.push_back(p);
  }
  return t;
}

Eigen::Isometry3d someRigidTransform() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).matrix();
  T.translation() = Eigen::Vector3d(2.0, -1.0, 0.7);
  return T;
}

io::Trajectory transformed(const io::Trajectory& in, const Eigen::Isometry3d& T) {
  io::Trajectory out = in;
  for (auto& p : out) p.pose = T * p.pose;
  return out;
}

}  // namespace

TEST(Stats, MatchesHandComputedValues) {
  const eval::ErrorStats s = eval::computeStats({3.0, 1.0, 2.0, 4.0});
  EXPECT_EQ(s.count, 4u);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(30.0 / 4));
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(1.25));
  EXPECT_DOUBLE_EQ(s.min, 1.0);
  EXPECT_DOUBLE_EQ(s.max, 4.0);
  EXPECT_DOUBLE_EQ(s.sse, 30.0);
  EXPECT_DOUBLE_EQ(eval::computeStats({5.0, 1.0, 2.0}).median, 2.0);
}

TEST(Alignment, RecoversAKnownRigidTransform) {
  std::vector<Eigen::Vector3d> src, dst;
  const Eigen::Isometry3d T = someRigidTransform();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-2, 2);
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d p(u(rng), u(rng), u(rng));
    src.push_back(p);
    dst.push_back(T * p);
  }
  const Eigen::Isometry3d est = eval::alignRigid(src, dst);
  EXPECT_TRUE(est.isApprox(T, 1e-9));
  EXPECT_THROW(eval::alignRigid({src[0], src[1]}, {dst[0], dst[1]}), Error);
}

TEST(Ate, ZeroForARigidlyMovedCopy) {
  const io::Trajectory gt = makeTrajectory(300);
  const auto r = eval::evaluateTrajectory(gt, transformed(gt, someRigidTransform()), {});
  EXPECT_EQ(r.matched, 300u);
  EXPECT_EQ(r.unmatched_estimate, 0u);
  EXPECT_LT(r.ate.rmse, 1e-9);
  EXPECT_LT(r.rpe.rmse, 1e-9);
  EXPECT_TRUE(r.alignment.inverse().isApprox(someRigidTransform(), 1e-9));
}

TEST(Ate, NoiseOfKnownSigmaGivesSqrt3Sigma) {
  const io::Trajectory gt = makeTrajectory(3000);
  io::Trajectory est = transformed(gt, someRigidTransform());
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 0.01);
  for (auto& p : est) p.pose.translation() += Eigen::Vector3d(n(rng), n(rng), n(rng));
  const auto r = eval::evaluateTrajectory(gt, est, {});
  // E|e|^2 = 3 sigma^2 for isotropic noise; alignment absorbs only 6 dof of 9000.
  EXPECT_NEAR(r.ate.rmse, 0.01 * std::sqrt(3.0), 0.0006);
}

TEST(Ate, ReportsAnOffsetThatNoAlignmentCanRemove) {
  // Every other pose displaced +d / -d: zero mean, so the alignment stays at
  // identity and the ATE is exactly d.
  const io::Trajectory gt = makeTrajectory(600);
  io::Trajectory est = gt;
  const double d = 0.05;
  for (size_t i = 0; i < est.size(); ++i) est[i].pose.translation().y() += (i % 2 ? d : -d);
  const auto r = eval::evaluateTrajectory(gt, est, {});
  EXPECT_NEAR(r.ate.rmse, d, 1e-4);
  EXPECT_NEAR(r.ate.min, d, 1e-3);
}

TEST(Association, TimeOffsetsAndMissingPoses) {
  const io::Trajectory gt = makeTrajectory(300);
  io::Trajectory est = gt;
  for (auto& p : est) p.stamp += 0.015;  // within 0.02 s
  EXPECT_EQ(eval::evaluateTrajectory(gt, est, {}).matched, 300u);
  // Groundtruth at 10 Hz, estimate 25 ms late: outside the 0.02 s tolerance.
  io::Trajectory gt10, delayed;
  for (size_t i = 0; i < gt.size(); i += 3) gt10.push_back(gt[i]);
  for (auto p : gt10) {
    p.stamp += 0.025;
    delayed.push_back(p);
  }
  EXPECT_THROW(eval::evaluateTrajectory(gt10, delayed, {}), Error);
  for (auto& p : delayed) p.stamp -= 0.01;
  EXPECT_EQ(eval::evaluateTrajectory(gt10, delayed, {}).matched, gt10.size());
  for (auto& p : est) p.stamp += 100.0;  // no overlap at all
  EXPECT_THROW(eval::evaluateTrajectory(gt, est, {}), Error);
  // Tracking lost for a while: estimate has a gap; gt is longer.
  io::Trajectory gap;
  for (size_t i = 0; i < gt.size(); ++i) {
    if (i < 100 || i >= 180) gap.push_back(gt[i]);
  }
  const auto r = eval::evaluateTrajectory(gt, gap, {});
  EXPECT_EQ(r.matched, 220u);
  EXPECT_LT(r.ate.rmse, 1e-9);
  // Estimate poses without groundtruth are counted.
  io::Trajectory extra = gt;
  io::StampedPose late = gt.back();
  late.stamp += 5.0;
  extra.push_back(late);
  io::Trajectory short_gt(gt.begin(), gt.begin() + 200);
  const auto r2 = eval::evaluateTrajectory(short_gt, extra, {});
  EXPECT_EQ(r2.matched, 200u);
  EXPECT_EQ(r2.unmatched_estimate, 101u);
}

TEST(Rpe, MeasuresDriftPerSecond) {
  const io::Trajectory gt = makeTrajectory(300);
  io::Trajectory est = gt;
  for (auto& p : est) p.pose.translation().x() += 0.01 * (p.stamp - gt.front().stamp);  // 1 cm/s
  const auto r = eval::evaluateTrajectory(gt, est, {});
  EXPECT_GT(r.rpe.count, 250u);
  EXPECT_NEAR(r.rpe.mean, 0.01, 4e-4);  // pairs span 1 s to 1 s + one frame
  EXPECT_LT(r.rpe.max, 0.0104);
  EXPECT_GT(r.rpe.min, 0.0099);
}

TEST(Bonn, MarkerToCameraTransformIsARotation) {
  const Eigen::Isometry3d T_m = eval::bonnMarkerToCameraTransform();
  EXPECT_TRUE((T_m.linear().transpose() * T_m.linear()).isIdentity(1e-12));
  EXPECT_NEAR(T_m.linear().determinant(), 1.0, 1e-12);
  // Close to the published (slightly non-orthonormal) matrix.
  EXPECT_NEAR(T_m.linear()(0, 0), 1.0157, 0.1);
  EXPECT_NEAR(T_m.linear()(2, 2), -0.8085, 0.1);
  io::Trajectory identity(1);
  const auto cam = eval::bonnMarkerToCamera(identity);
  EXPECT_TRUE(cam[0].pose.isApprox(T_m, 1e-12)) << "T_ROS^-1 I T_ROS T_M = T_M";
}

TEST(Bonn, RealGroundtruthAgainstItself) {
  GEOYOLO_REQUIRE_SHARED("data/rgbd_bonn_crowd_300/groundtruth.txt");
  const std::string path = test::sharedDir() + "/data/rgbd_bonn_crowd_300/groundtruth.txt";
  const io::Trajectory gt = eval::bonnMarkerToCamera(io::readTumTrajectory(path));
  ASSERT_GT(gt.size(), 250u);
  const auto same = eval::evaluateTrajectory(gt, transformed(gt, someRigidTransform()), {});
  EXPECT_EQ(same.matched, gt.size());
  EXPECT_LT(same.ate.rmse, 1e-6);
  io::Trajectory offset = gt;
  for (size_t i = 0; i < offset.size(); ++i) offset[i].pose.translation().z() += (i % 2 ? 0.03 : -0.03);
  EXPECT_NEAR(eval::evaluateTrajectory(gt, offset, {}).ate.rmse, 0.03, 5e-4);
}

TEST(Json, HoldsTheDocumentedKeys) {
  const io::Trajectory gt = makeTrajectory(100);
  const std::string j = eval::toJson(eval::evaluateTrajectory(gt, gt, {}), "as-is");
  for (const char* key : {"\"ate\"", "\"rpe\"", "\"rmse\"", "\"median\"", "\"matched\": 100"}) {
    EXPECT_NE(j.find(key), std::string::npos) << key << " in " << j;
  }
}
