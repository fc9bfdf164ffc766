// SPDX-License-Identifier: GPL-3.0-or-later
// ORB extractor: count, spatial distribution, rotation invariance; matcher
// geometry helpers.
#include <gtest/gtest.h>

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/matching/orb_matcher.h"
#include "geoyolo_slam/synth/renderer.h"
#include "geoyolo_slam/synth/scene.h"

using namespace geoyolo;

namespace {
cv::Mat syntheticGrey(double t = 0.5) {
  const synth::SyntheticScene scene(synth::SceneContent::kSitting, synth::CameraMotion::kXyz, 3);
  const synth::RenderedView v = synth::renderView(scene.boxesAt(t), scene.cameraPose(t), camera::Intrinsics{});
  cv::Mat bgr, depth, grey;
  synth::applySensorModel(v, synth::SensorModel{}, 3, 0, bgr, depth);
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  return grey;
}

double gridCoverage(const std::vector<cv::KeyPoint>& kps, int cols, int rows, cv::Size size) {
  std::vector<int> cell(static_cast<size_t>(cols * rows), 0);
  for (const auto& k : kps) {
    const int c = std::min(cols - 1, static_cast<int>(k.pt.x * cols / size.width));
    const int r = std::min(rows - 1, static_cast<int>(k.pt.y * rows / size.height));
    cell[static_cast<size_t>(r * cols + c)] = 1;
  }
  int n = 0;
  for (int v : cell) n += v;
  return n / static_cast<double>(cell.size());
}
}  // namespace

TEST(OrbExtractor, DetectsTheRequestedNumberSpreadOverTheImage) {
  const cv::Mat grey = syntheticGrey();
  features::OrbExtractor orb;
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  orb.extract(grey, kps, desc);
  EXPECT_GE(kps.size(), 950u);
  EXPECT_LE(kps.size(), 1000u);
  EXPECT_EQ(desc.rows, static_cast<int>(kps.size()));
  EXPECT_EQ(desc.cols, 32);
  int levels_used[8] = {};
  for (const auto& k : kps) {
    ASSERT_GE(k.octave, 0);
    ASSERT_LT(k.octave, 8);
    levels_used[k.octave]++;
    EXPECT_GE(k.pt.x, 0);
    EXPECT_LT(k.pt.x, grey.cols);
  }
  for (int l = 0; l < 8; ++l) EXPECT_GT(levels_used[l], 0) << "level " << l;
  // Quadtree distribution: features in nearly every cell of an 8 x 6 grid,
  // and at least as even as OpenCV's ORB (which keeps the strongest corners).
  EXPECT_GT(gridCoverage(kps, 8, 6, grey.size()), 0.95);
  std::vector<cv::KeyPoint> cv_kps;
  cv::ORB::create(1000)->detect(grey, cv_kps);
  EXPECT_GE(gridCoverage(kps, 16, 12, grey.size()), gridCoverage(cv_kps, 16, 12, grey.size()));
  // Deterministic.
  std::vector<cv::KeyPoint> kps2;
  cv::Mat desc2;
  orb.extract(grey, kps2, desc2);
  EXPECT_EQ(cv::norm(desc, desc2, cv::NORM_HAMMING), 0.0);
}

TEST(OrbExtractor, DescriptorsSurviveARotatedImage) {
  const cv::Mat grey = syntheticGrey(1.0);
  const double angle_deg = 30.0;
  const cv::Point2f center(grey.cols / 2.0f, grey.rows / 2.0f);
  const cv::Mat R = cv::getRotationMatrix2D(center, angle_deg, 1.0);
  cv::Mat rotated;
  cv::warpAffine(grey, rotated, R, grey.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
  // Fraction of descriptor matches that land at the rotated position.
  auto correctShare = [&](const std::vector<cv::KeyPoint>& k1, const cv::Mat& d1, const std::vector<cv::KeyPoint>& k2,
                          const cv::Mat& d2, int* angle_ok_out) {
    int tested = 0, correct = 0, angle_ok = 0;
    for (size_t i = 0; i < k1.size(); ++i) {
      const cv::Point2f& p = k1[i].pt;
      const cv::Point2f q(static_cast<float>(R.at<double>(0, 0) * p.x + R.at<double>(0, 1) * p.y + R.at<double>(0, 2)),
                          static_cast<float>(R.at<double>(1, 0) * p.x + R.at<double>(1, 1) * p.y + R.at<double>(1, 2)));
      if (q.x < 40 || q.y < 40 || q.x > grey.cols - 40 || q.y > grey.rows - 40) continue;
      int best = 256;
      size_t best_j = 0;
      for (size_t j = 0; j < k2.size(); ++j) {
        const int d = features::descriptorDistance(d1.ptr<uint8_t>(static_cast<int>(i)), d2.ptr<uint8_t>(static_cast<int>(j)));
        if (d < best) best = d, best_j = j;
      }
      if (best > 50) continue;
      ++tested;
      if (cv::norm(k2[best_j].pt - q) < 3.0 * std::pow(1.2, k1[i].octave)) {
        ++correct;
        float diff = std::fmod(k1[i].angle - k2[best_j].angle + 720.0f, 360.0f);  // image turned counter-clockwise
        if (std::abs(diff - angle_deg) < 10.0) ++angle_ok;
      }
    }
    if (angle_ok_out) *angle_ok_out = correct ? angle_ok * 100 / correct : 0;
    EXPECT_GT(tested, 100);
    return tested ? correct / static_cast<double>(tested) : 0.0;
  };
  features::OrbExtractor orb;
  std::vector<cv::KeyPoint> k1, k2, c1, c2;
  cv::Mat d1, d2, e1, e2;
  orb.extract(grey, k1, d1);
  orb.extract(rotated, k2, d2);
  auto cv_orb = cv::ORB::create(1000);
  cv_orb->detectAndCompute(grey, cv::noArray(), c1, e1);
  cv_orb->detectAndCompute(rotated, cv::noArray(), c2, e2);
  int angle_ok_percent = 0;
  const double ours = correctShare(k1, d1, k2, d2, &angle_ok_percent);
  const double theirs = correctShare(c1, e1, c2, e2, nullptr);
  std::printf("rotation 30 deg: correct matches ours %.2f, cv::ORB %.2f; orientation within 10 deg %d%%\n", ours, theirs,
              angle_ok_percent);
  // Our learned tests (23 training images) reach 0.86 here, cv::ORB's table
  // (learned on 300k patches) 0.99; an untrained steered BRIEF gets 0.71.
  EXPECT_GT(ours, 0.8);
  EXPECT_GT(ours, theirs - 0.16);
  EXPECT_GT(angle_ok_percent, 85);
}

TEST(Matcher, EpipolarDistanceOnConstructedGeometry) {
  camera::CameraConfig c;
  c.fx = c.fy = 500, c.cx = 320, c.cy = 240;
  const camera::PinholeCamera cam(c);
  Eigen::Isometry3d T21 = Eigen::Isometry3d::Identity();
  T21.translation() = Eigen::Vector3d(-0.1, 0, 0);  // camera 2 is 10 cm to the right
  const Eigen::Matrix3d F = matching::fundamental(T21, cam);
  const Eigen::Vector3d p1(0.3, -0.2, 2.0);
  const Eigen::Vector2d x1 = cam.project(p1), x2 = cam.project(T21 * p1);
  EXPECT_NEAR(matching::epipolarDistance(F, x1, x2), 0.0, 1e-9);
  // Pure sideways motion: epipolar lines are horizontal, a vertical offset is the distance.
  EXPECT_NEAR(matching::epipolarDistance(F, x1, x2 + Eigen::Vector2d(0, 4.0)), 4.0, 1e-6);
  EXPECT_NEAR(matching::epipolarDistance(F, x1, x2 + Eigen::Vector2d(7.0, 0)), 0.0, 1e-6);
}

TEST(PinholeCamera, DistortIsTheInverseOfUndistort) {
  // Masks live on the raw image; a projected point (undistorted) is looked
  // up there through distort(). Bonn's Xtion: k1 0.04, k2 -0.10.
  camera::CameraConfig c;
  c.width = 640, c.height = 480, c.fx = 542.8, c.fy = 542.6, c.cx = 315.6, c.cy = 237.8;
  c.distortion = {0.039903, -0.099343, -0.000730, -0.000144, 0.0};
  const camera::PinholeCamera cam(c);
  std::vector<cv::KeyPoint> raw;
  for (float v = 5; v < 480; v += 47) {
    for (float u = 5; u < 640; u += 53) raw.emplace_back(u, v, 7.f);
  }
  std::vector<cv::Point2f> und;
  cam.undistort(raw, und);
  double worst = 0, moved = 0;
  for (size_t i = 0; i < raw.size(); ++i) {
    const Eigen::Vector2d back = cam.distort({und[i].x, und[i].y});
    worst = std::max(worst, std::hypot(back.x() - raw[i].pt.x, back.y() - raw[i].pt.y));
    moved = std::max(moved, double(std::hypot(und[i].x - raw[i].pt.x, und[i].y - raw[i].pt.y)));
  }
  EXPECT_GT(moved, 1.0);    // the distortion is not negligible at the corners
  EXPECT_LT(worst, 0.2);    // px (OpenCV undistorts iteratively)
  c.distortion = {0, 0, 0, 0, 0};
  const camera::PinholeCamera plain(c);
  EXPECT_EQ(plain.distort({100.5, 200.25}), Eigen::Vector2d(100.5, 200.25));
}
