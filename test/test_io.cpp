// SPDX-License-Identifier: GPL-3.0-or-later
// Dataset I/O: configs, depth decoding, association, the TUM/Bonn reader,
// trajectory files.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <opencv2/imgcodecs.hpp>

#include "geoyolo_slam/common/delay_line.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/io/depth.h"
#include "geoyolo_slam/io/trajectory_io.h"
#include "geoyolo_slam/io/tum_dataset.h"
#include "geoyolo_slam/system/slam_config.h"
#include "test_support.h"

namespace fs = std::filesystem;
using namespace geoyolo;
using geoyolo::test::configPath;
using geoyolo::test::makeTempDir;
using geoyolo::test::sharedDir;
using geoyolo::test::readText;
using geoyolo::test::writeText;

// Expects `stmt` to throw geoyolo::Error whose message contains `needle`.
#define EXPECT_ERROR_WITH(stmt, needle)                                             \
  do {                                                                              \
    try {                                                                           \
      stmt;                                                                         \
      ADD_FAILURE() << "no exception from " #stmt;                                 \
    } catch (const geoyolo::Error& e) {                                             \
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what(); \
    }                                                                               \
  } while (0)

TEST(CameraConfig, LoadsEveryShippedConfig) {
  for (const char* name : {"tum_fr1.yaml", "tum_fr2.yaml", "tum_fr3.yaml", "bonn.yaml", "synthetic.yaml"}) {
    const camera::CameraConfig c = io::loadCameraConfig(configPath(name));
    EXPECT_EQ(c.width, 640) << name;
    EXPECT_EQ(c.height, 480) << name;
    EXPECT_GT(c.fx, 500) << name;
    EXPECT_EQ(c.depth.encoding, camera::DepthEncoding::kUInt16Scaled) << name;
    EXPECT_DOUBLE_EQ(c.depth.factor, 5000.0) << name;
  }
  const camera::CameraConfig fr3 = io::loadCameraConfig(configPath("tum_fr3.yaml"));
  EXPECT_DOUBLE_EQ(fr3.fx, 535.4);
  EXPECT_DOUBLE_EQ(fr3.cy, 247.6);
  EXPECT_FALSE(fr3.hasDistortion());
  const camera::CameraConfig bonn = io::loadCameraConfig(configPath("bonn.yaml"));
  EXPECT_TRUE(bonn.hasDistortion());
  EXPECT_DOUBLE_EQ(bonn.distortion[0], 0.039903);
  EXPECT_EQ(bonn.groundtruth_frame, "bonn_marker");
}

TEST(CameraConfig, ErrorsNameFileAndKey) {
  const std::string dir = makeTempDir("cfg");
  EXPECT_ERROR_WITH(io::loadCameraConfig(dir + "/absent.yaml"), "absent.yaml");
  writeText(dir + "/nofx.yaml", "camera:\n  width: 640\n  height: 480\n  fy: 1\n  cx: 1\n  cy: 1\n");
  EXPECT_ERROR_WITH(io::loadCameraConfig(dir + "/nofx.yaml"), "'fx'");
  writeText(dir + "/badenc.yaml",
            "camera: {width: 640, height: 480, fx: 500, fy: 500, cx: 320, cy: 240}\ndepth: {encoding: 8UC1}\n");
  EXPECT_ERROR_WITH(io::loadCameraConfig(dir + "/badenc.yaml"), "8UC1");
}

namespace {

// A shipped config, bonn.yaml over its base algorithm.yaml, copied to dir as
// NAME.yaml over NAME_base.yaml with `from` replaced by `to`: in bonn.yaml
// when it is there, else in the base.
std::string editedConfig(const std::string& dir, const std::string& name, const std::string& from,
                         const std::string& to) {
  std::string top = readText(configPath("bonn.yaml"));
  std::string base = readText(configPath("algorithm.yaml"));
  const std::string base_line = "base: algorithm.yaml";
  const size_t b = top.find(base_line);
  EXPECT_NE(b, std::string::npos) << "bonn.yaml names no base";
  if (b != std::string::npos) top.replace(b, base_line.size(), "base: " + name + "_base.yaml");
  std::string& edited = top.find(from) != std::string::npos ? top : base;
  const size_t at = edited.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) edited.replace(at, from.size(), to);
  writeText(dir + "/" + name + "_base.yaml", base);
  const std::string path = dir + "/" + name + ".yaml";
  writeText(path, top);
  return path;
}

}  // namespace

// A misspelt key or section was ignored (the default ran instead, without a
// word); values no camera or tracker can have were accepted (cx: 99999 ran
// to an ATE of 4 m). Both are errors naming the file, section and key.
TEST(Config, UnknownKeysAndSectionsAreErrorsWithTheNearestName) {
  const std::string dir = makeTempDir("cfg_keys");
  EXPECT_NO_THROW(system::loadSlamConfig(configPath("bonn.yaml")));
  EXPECT_ERROR_WITH(system::loadSlamConfig(editedConfig(dir, "orb", "n_features:", "n_featurs:")),
                    "orb: unknown key 'n_featurs' (did you mean 'n_features'?)");
  EXPECT_ERROR_WITH(system::loadSlamConfig(editedConfig(dir, "section", "tracking:", "trackng:")),
                    "unknown section 'trackng' (did you mean 'tracking'?)");
  EXPECT_ERROR_WITH(io::loadCameraConfig(editedConfig(dir, "cam", "  fps: 30", "  fps: 30\n  k1: 0.1")),
                    "camera: unknown key 'k1'");
  // Far from every name: no guess.
  try {
    system::loadSlamConfig(editedConfig(dir, "far", "mapping:\n", "mapping:\n  completely_different: 1\n"));
    ADD_FAILURE() << "no error for an unknown key";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("unknown key 'completely_different'"), std::string::npos) << e.what();
    EXPECT_EQ(std::string(e.what()).find("did you mean"), std::string::npos) << e.what();
  }
}

TEST(Config, ValuesOutsideTheirRangeAreErrors) {
  const std::string dir = makeTempDir("cfg_range");
  EXPECT_ERROR_WITH(io::loadCameraConfig(editedConfig(dir, "cx", "cx: 315.593520", "cx: 99999")),
                    "principal point (cx, cy) must lie inside the 640x480 image");
  EXPECT_ERROR_WITH(io::loadCameraConfig(editedConfig(dir, "fx", "fx: 542.822841", "fx: 5.4")), "fx and fy must lie in");
  EXPECT_ERROR_WITH(system::loadSlamConfig(editedConfig(dir, "inl", "min_inliers: 30", "min_inliers: 0")),
                    "tracking: 'min_inliers' is 0, outside 6 .. 100000");
  EXPECT_ERROR_WITH(system::loadSlamConfig(editedConfig(dir, "fast", "fast_threshold_low: 7", "fast_threshold_low: 40")),
                    "'fast_threshold_low' is 40, outside 1 .. 20");
  EXPECT_ERROR_WITH(system::loadSlamConfig(editedConfig(dir, "ratio", "keyframe_ref_ratio: 0.75", "keyframe_ref_ratio: 7.5")),
                    "'keyframe_ref_ratio' is 7.5");
  EXPECT_ERROR_WITH(system::loadSlamConfig(editedConfig(dir, "alpha", "alpha: 0.9", "alpha: 1.0")), "'alpha' is 1");
  EXPECT_ERROR_WITH(system::loadSlamConfig(editedConfig(dir, "mode", "mode: full", "mode: fulll")),
                    "dynamics: unknown dynamics mode");
  EXPECT_ERROR_WITH(system::loadSlamConfig(editedConfig(dir, "prior", "motion_prior_sigma_deg: 1.0", "motion_prior_sigma_deg: 0")),
                    "motion_prior_sigma_m and motion_prior_sigma_deg are set together");
  EXPECT_EQ(system::loadSlamConfig(configPath("bonn.yaml")).tracking.motion_prior_sigma_m, 0.02);
  // The same values in range load.
  const system::SlamConfig ok =
      system::loadSlamConfig(editedConfig(dir, "ok", "min_inliers: 30", "min_inliers: 6"));
  EXPECT_EQ(ok.tracking.min_inliers, 6);
}

// The algorithm section was copied into five configs: a change had to be
// made five times. Now each dataset's config holds its camera and what
// differs, over config/algorithm.yaml.
TEST(Config, DatasetConfigsHoldTheirCameraAndWhatDiffersOverOneAlgorithmFile) {
  const system::SlamConfig base_only = system::loadSlamConfig(configPath("tum_fr3.yaml"));
  for (const char* name : {"bonn.yaml", "synthetic.yaml", "tum_fr1.yaml", "tum_fr2.yaml", "tum_fr3.yaml"}) {
    const std::string text = readText(configPath(name));
    EXPECT_NE(text.find("\nbase: algorithm.yaml"), std::string::npos) << name;
    EXPECT_EQ(text.find("\norb:"), std::string::npos) << name << " repeats the algorithm settings";
    EXPECT_EQ(text.find("\ndynamics:"), std::string::npos) << name << " repeats the algorithm settings";
    EXPECT_NO_THROW(system::loadSlamConfig(configPath(name))) << name;
  }
  // What a dataset sets replaces the base; the rest comes from the base.
  const system::SlamConfig bonn = system::loadSlamConfig(configPath("bonn.yaml"));
  const system::SlamConfig synthetic = system::loadSlamConfig(configPath("synthetic.yaml"));
  EXPECT_EQ(base_only.tracking.motion_prior_sigma_m, 0.0);
  EXPECT_EQ(bonn.tracking.motion_prior_sigma_m, 0.02);
  EXPECT_EQ(synthetic.tracking.close_depth_m, 4.0);
  EXPECT_EQ(base_only.tracking.close_depth_m, 3.0);
  EXPECT_EQ(bonn.orb.n_features, base_only.orb.n_features);
  EXPECT_EQ(bonn.tracking.dynamics.alpha, base_only.tracking.dynamics.alpha);
  EXPECT_EQ(bonn.camera.fx, 542.822841);
}

TEST(Config, ErrorsNameTheFileThatSetTheKeyAndBasesMustExistWithoutCycles) {
  const std::string dir = makeTempDir("cfg_base");
  // A typo in the base is reported in the base, one in the top file in the top file.
  EXPECT_ERROR_WITH(system::loadSlamConfig(editedConfig(dir, "bt", "n_features:", "n_featurs:")),
                    dir + "/bt_base.yaml orb: unknown key 'n_featurs'");
  EXPECT_ERROR_WITH(system::loadSlamConfig(editedConfig(dir, "tt", "tracking:\n", "tracking:\n  min_inlier: 5\n")),
                    dir + "/tt.yaml tracking: unknown key 'min_inlier' (did you mean 'min_inliers'?)");
  EXPECT_ERROR_WITH(
      system::loadSlamConfig(editedConfig(dir, "tr", "motion_prior_sigma_m: 0.02", "motion_prior_sigma_m: 20")),
                    dir + "/tr.yaml tracking: 'motion_prior_sigma_m' is 20, outside 0 .. 10");
  // A key set in the top file over a bad one in the base: the top file's
  // value counts. Sections left out (orb, dynamics, ...) read their defaults.
  writeText(dir + "/over_base.yaml", "tracking:\n  min_inliers: 0\n");
  writeText(dir + "/over.yaml",
            "base: over_base.yaml\ncamera: {width: 640, height: 480, fx: 500, fy: 500, cx: 320, cy: 240}\n"
            "tracking:\n  min_inliers: 12\n");
  EXPECT_EQ(system::loadSlamConfig(dir + "/over.yaml").tracking.min_inliers, 12);
  // A missing base, a cycle, a base that is not a file name.
  writeText(dir + "/nobase.yaml", "base: missing.yaml\n");
  EXPECT_ERROR_WITH(system::loadSlamConfig(dir + "/nobase.yaml"), "base config not found: " + dir + "/missing.yaml");
  writeText(dir + "/a.yaml", "base: b.yaml\n");
  writeText(dir + "/b.yaml", "base: a.yaml\n");
  EXPECT_ERROR_WITH(system::loadSlamConfig(dir + "/a.yaml"), "'base' chain comes back to itself");
  writeText(dir + "/list.yaml", "base: [a.yaml, b.yaml]\n");
  EXPECT_ERROR_WITH(system::loadSlamConfig(dir + "/list.yaml"), "'base' names one config file");
  writeText(dir + "/scalar.yaml", "base: algorithm.yaml\ntracking: 3\n");
  EXPECT_ERROR_WITH(system::loadSlamConfig(dir + "/scalar.yaml"), "tracking: the section must be a mapping of keys");
}

TEST(Depth, Decodes16BitWithFactor) {
  cv::Mat raw(2, 3, CV_16UC1);
  raw.at<uint16_t>(0, 0) = 5000;
  raw.at<uint16_t>(0, 1) = 0;
  raw.at<uint16_t>(0, 2) = 12345;
  raw.at<uint16_t>(1, 0) = 1000;
  raw.at<uint16_t>(1, 1) = 65535;
  raw.at<uint16_t>(1, 2) = 1;
  camera::DepthSpec tum;  // 16UC1 / 5000
  const cv::Mat m = io::decodeDepth(raw, tum, "t");
  ASSERT_EQ(m.type(), CV_32FC1);
  EXPECT_FLOAT_EQ(m.at<float>(0, 0), 1.0f);
  EXPECT_FLOAT_EQ(m.at<float>(0, 1), 0.0f);
  EXPECT_NEAR(m.at<float>(0, 2), 2.469f, 1e-6);
  EXPECT_NEAR(m.at<float>(1, 1), 13.107f, 1e-4);
  camera::DepthSpec mm{camera::DepthEncoding::kUInt16Scaled, 1000.0, 5.0};
  const cv::Mat m2 = io::decodeDepth(raw, mm, "t");
  EXPECT_FLOAT_EQ(m2.at<float>(1, 0), 1.0f);
  EXPECT_FLOAT_EQ(m2.at<float>(1, 1), 0.0f) << "beyond max_depth_m must be invalid";
  // Round trip through the encoder.
  const cv::Mat back = io::encodeDepth16(m, 5000.0);
  EXPECT_EQ(cv::countNonZero(back != raw), 0);
}

TEST(Depth, Decodes32FMetresAndInvalidatesNaN) {
  cv::Mat raw(1, 4, CV_32FC1);
  raw.at<float>(0, 0) = 1.25f;
  raw.at<float>(0, 1) = std::nanf("");
  raw.at<float>(0, 2) = -1.0f;
  raw.at<float>(0, 3) = INFINITY;
  const cv::Mat m = io::decodeDepth(raw, {camera::DepthEncoding::kFloat32Metres, 1.0, 0.0}, "t");
  EXPECT_FLOAT_EQ(m.at<float>(0, 0), 1.25f);
  EXPECT_FLOAT_EQ(m.at<float>(0, 1), 0.0f);
  EXPECT_FLOAT_EQ(m.at<float>(0, 2), 0.0f);
  EXPECT_FLOAT_EQ(m.at<float>(0, 3), 0.0f);
}

TEST(Depth, RejectsTypeThatContradictsTheDeclaredEncoding) {
  const cv::Mat metres(4, 4, CV_32FC1, cv::Scalar(1.0));
  EXPECT_ERROR_WITH(io::decodeDepth(metres, camera::DepthSpec{}, "frame.png"),
                    "frame.png is CV_32FC1 but the config declares 16UC1");
  const cv::Mat raw16(4, 4, CV_16UC1, cv::Scalar(5000));
  EXPECT_ERROR_WITH(io::decodeDepth(raw16, {camera::DepthEncoding::kFloat32Metres, 1, 0}, "bag"),
                    "declares 32FC1");
  const cv::Mat colour(4, 4, CV_8UC3);
  EXPECT_ERROR_WITH(io::decodeDepth(colour, camera::DepthSpec{}, "x.png"), "CV_8UC3");
  EXPECT_ERROR_WITH(io::decodeDepth(cv::Mat(), camera::DepthSpec{}, "x.png"), "empty");
}

TEST(Association, NearestUniqueWithinTolerance) {
  const std::vector<double> rgb = {0.000, 0.033, 0.066, 0.100, 0.500};
  const std::vector<double> depth = {0.004, 0.030, 0.031, 0.071, 0.130};
  const auto m = io::associateStamps(rgb, depth, 0.02);
  // 0.500 has no partner; 0.100 is 0.029 from 0.071 and 0.030 from 0.130: none.
  ASSERT_EQ(m.size(), 3u);
  using Pair = std::pair<size_t, size_t>;
  EXPECT_EQ(m[0], Pair(0, 0));
  EXPECT_EQ(m[1], Pair(1, 2)) << "0.031 is closer to 0.033 than 0.030";
  EXPECT_EQ(m[2], Pair(2, 3));
  // Each depth stamp is used once even when two rgb stamps want it.
  const auto u = io::associateStamps({1.0, 1.01}, {1.005}, 0.02);
  ASSERT_EQ(u.size(), 1u);
  EXPECT_TRUE(io::associateStamps({1.0}, {1.5}, 0.02).empty());
}

TEST(TumDataset, ReadsBonnCrowdAndStreamsFrames) {
  GEOYOLO_REQUIRE_SHARED("data/rgbd_bonn_crowd_300/rgb.txt");
  const camera::CameraConfig bonn = io::loadCameraConfig(configPath("bonn.yaml"));
  io::TumDatasetReader reader(sharedDir() + "/data/rgbd_bonn_crowd_300",
                              {bonn.max_association_dt_s, bonn.depth});
  EXPECT_EQ(reader.size(), 300u);
  EXPECT_EQ(reader.unmatchedRgb(), 0u);
  ASSERT_TRUE(reader.hasGroundtruth());
  EXPECT_GT(reader.groundtruth().size(), 250u);
  for (const auto& rec : reader.records()) {
    ASSERT_LT(std::abs(rec.rgb_stamp - rec.depth_stamp), 0.02);
  }
  io::RgbdFrame f;
  int n = 0;
  double prev = -1;
  while (n < 3 && reader.next(f)) {
    ++n;
    EXPECT_GT(f.stamp, prev);
    prev = f.stamp;
    ASSERT_EQ(f.bgr.type(), CV_8UC3);
    ASSERT_EQ(f.depth_m.type(), CV_32FC1);
    EXPECT_EQ(f.bgr.size(), cv::Size(640, 480));
    const double valid = cv::countNonZero(f.depth_m) / static_cast<double>(f.depth_m.total());
    EXPECT_GT(valid, 0.5);
    cv::Mat valid_mask = f.depth_m > 0;
    const double mean_z = cv::mean(f.depth_m, valid_mask)[0];
    EXPECT_GT(mean_z, 0.5);  // a room seen by an Xtion: metres, not 1/5000 units
    EXPECT_LT(mean_z, 8.0);
  }
  EXPECT_EQ(n, 3);
}

TEST(TumDataset, SingleTumFrameDepthIs16BitPng) {
  GEOYOLO_REQUIRE_SHARED("data/tum_single_frame/TUM_depth.png");
  const cv::Mat raw = cv::imread(sharedDir() + "/data/tum_single_frame/TUM_depth.png", cv::IMREAD_UNCHANGED);
  ASSERT_EQ(raw.type(), CV_16UC1);
  const cv::Mat z = io::decodeDepth(raw, camera::DepthSpec{}, "TUM_depth.png");
  double lo, hi;
  cv::minMaxLoc(z, &lo, &hi, nullptr, nullptr, z > 0);
  EXPECT_GT(lo, 0.2);
  EXPECT_LT(hi, 10.0);
}

TEST(TumDataset, BadInputGivesErrorsNamingTheFile) {
  const io::TumDatasetReader::Options opt;
  EXPECT_ERROR_WITH(io::TumDatasetReader("/nonexistent/geoyolo", opt), "dataset folder not found: /nonexistent/geoyolo");
  const std::string dir = makeTempDir("ds");
  EXPECT_ERROR_WITH(io::TumDatasetReader(dir, opt), "rgb.txt");
  writeText(dir + "/rgb.txt", "# only comments\n");
  writeText(dir + "/depth.txt", "1.0 depth/1.png\n");
  EXPECT_ERROR_WITH(io::TumDatasetReader(dir, opt), "no frames listed in " + dir + "/rgb.txt");
  writeText(dir + "/rgb.txt", "5.0 rgb/5.png\n");
  EXPECT_ERROR_WITH(io::TumDatasetReader(dir, opt), "no rgb/depth pair");
  writeText(dir + "/rgb.txt", "1.0\n");
  EXPECT_ERROR_WITH(io::TumDatasetReader(dir, opt), "rgb.txt:1");
  // Timestamps parsed whole: "15x8..." was read as 15 and the frame skipped
  // for "no depth within 0.020 s"; a repeated stamp had the same wrong cause.
  writeText(dir + "/rgb.txt", "# c\n15x8339820.44382 rgb/1.png\n");
  EXPECT_ERROR_WITH(io::TumDatasetReader(dir, opt), "rgb.txt:2: timestamp '15x8339820.44382' is not a number");
  writeText(dir + "/rgb.txt", "1.0 rgb/1.png\n2.0 rgb/2.png\n1.000 rgb/3.png\n");
  EXPECT_ERROR_WITH(io::TumDatasetReader(dir, opt), "rgb.txt:3: timestamp 1.000 repeats line 1");
  writeText(dir + "/rgb.txt", "-4 rgb/1.png\n");
  EXPECT_ERROR_WITH(io::TumDatasetReader(dir, opt), "timestamp '-4' is not a number of seconds");
  // Listed but unreadable PNG.
  fs::create_directories(dir + "/rgb");
  fs::create_directories(dir + "/depth");
  writeText(dir + "/rgb.txt", "1.0 rgb/1.png\n");
  writeText(dir + "/rgb/1.png", "this is not a png");
  cv::imwrite(dir + "/depth/1.png", cv::Mat(4, 4, CV_16UC1, cv::Scalar(5000)));
  io::TumDatasetReader reader(dir, opt);
  EXPECT_ERROR_WITH(reader.load(0), "cannot read image " + dir + "/rgb/1.png");
  // Wrong depth encoding: an 8-bit depth PNG.
  cv::imwrite(dir + "/rgb/1.png", cv::Mat(4, 4, CV_8UC3, cv::Scalar(1, 2, 3)));
  cv::imwrite(dir + "/depth/1.png", cv::Mat(4, 4, CV_8UC1, cv::Scalar(7)));
  EXPECT_ERROR_WITH(reader.load(0), "CV_8UC1 but the config declares 16UC1");
}

TEST(Trajectory, RoundTripAndAtomicWrite) {
  const std::string dir = makeTempDir("traj");
  io::Trajectory t;
  for (int i = 0; i < 5; ++i) {
    io::StampedPose p;
    p.stamp = 1548339819.88851 + i * 0.033;
    p.pose.linear() = Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
    p.pose.translation() = Eigen::Vector3d(0.1 * i, -0.2, 1.5 + i);
    t.push_back(p);
  }
  const std::string path = dir + "/trajectory.txt";
  io::writeTumTrajectory(path, t);
  for (const auto& e : fs::directory_iterator(dir)) {
    EXPECT_EQ(e.path().filename(), "trajectory.txt") << "temporary file left behind";
  }
  const io::Trajectory r = io::readTumTrajectory(path);
  ASSERT_EQ(r.size(), t.size());
  for (size_t i = 0; i < t.size(); ++i) {
    EXPECT_NEAR(r[i].stamp, t[i].stamp, 1e-6);
    EXPECT_TRUE(r[i].pose.isApprox(t[i].pose, 1e-7));
  }
}

TEST(Trajectory, RejectsNaNAndMalformedLines) {
  const std::string dir = makeTempDir("trajbad");
  io::Trajectory t(1);
  t[0].pose.translation().x() = std::nan("");
  EXPECT_ERROR_WITH(io::writeTumTrajectory(dir + "/nan.txt", t), "non-finite");
  EXPECT_FALSE(fs::exists(dir + "/nan.txt"));
  writeText(dir + "/bad.txt", "# header\n1.0 0 0 0 0 0 0 1\n2.0 0 0\n");
  EXPECT_ERROR_WITH(io::readTumTrajectory(dir + "/bad.txt"), "bad.txt:3");
  writeText(dir + "/typo.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 0 0x5 0 0 0 1\n");
  EXPECT_ERROR_WITH(io::readTumTrajectory(dir + "/typo.txt"), "typo.txt:2: '0x5' is not a number");
  writeText(dir + "/stamp.txt", "15x8339820.44382 0 0 0 0 0 0 1\n");
  EXPECT_ERROR_WITH(io::readTumTrajectory(dir + "/stamp.txt"), "'15x8339820.44382' is not a number");
  writeText(dir + "/nanread.txt", "1.0 nan 0 0 0 0 0 1\n");
  EXPECT_ERROR_WITH(io::readTumTrajectory(dir + "/nanread.txt"), "non-finite");
  EXPECT_ERROR_WITH(io::writeTumTrajectory("/proc/geoyolo/not/writable.txt", io::Trajectory{}),
                    "/proc/geoyolo/not/writable.txt");
}

TEST(DelayLine, DelaysInOrderLosesItsShareAndRepeatsForOneSeed) {
  geoyolo::DelayLine<int> line(0.02, 0.1, 3, 5000);
  for (int i = 0; i < 2000; ++i) line.push(i, i * 0.001);
  int out = -1, last = -1;
  EXPECT_FALSE(line.popDue(0.0199, out)) << "nothing is due before the delay";
  double due = 0;
  ASSERT_TRUE(line.nextDue(due));
  EXPECT_GE(due, 0.02);
  std::vector<int> got;
  for (double t = 0; t < 3.0; t += 0.001) {
    while (line.popDue(t, out)) {
      EXPECT_GT(out, last) << "out of order";
      EXPECT_GE(t + 1e-9, out * 0.001 + 0.02) << "item " << out << " left before its delay";
      last = out;
      got.push_back(out);
    }
  }
  const auto& st = line.stats();
  EXPECT_EQ(st.received, 2000u);
  EXPECT_EQ(st.lost + st.delivered, 2000u);
  EXPECT_GT(st.lost, 140u);  // 10 % of 2000, sigma 13
  EXPECT_LT(st.lost, 260u);
  geoyolo::DelayLine<int> again(0.02, 0.1, 3, 5000);
  std::vector<int> got2;
  for (int i = 0; i < 2000; ++i) again.push(i, i * 0.001);
  while (again.popDue(10.0, out)) got2.push_back(out);
  EXPECT_EQ(got, got2) << "the same seed must lose the same items";
  geoyolo::DelayLine<int> other(0.02, 0.1, 4, 5000);
  std::vector<int> got3;
  for (int i = 0; i < 2000; ++i) other.push(i, i * 0.001);
  while (other.popDue(10.0, out)) got3.push_back(out);
  EXPECT_NE(got, got3);
}

TEST(DelayLine, BoundedQueueAndBadSettings) {
  geoyolo::DelayLine<int> line(1.0, 0.0, 1, 5);
  for (int i = 0; i < 8; ++i) EXPECT_TRUE(line.push(i, 0.0));
  EXPECT_EQ(line.waiting(), 5u);
  EXPECT_EQ(line.stats().overflowed, 3u);
  int out = -1;
  ASSERT_TRUE(line.popDue(1.0, out));
  EXPECT_EQ(out, 3) << "the oldest are dropped when the line is full";
  EXPECT_THROW(geoyolo::DelayLine<int>(-0.1, 0.0, 1), geoyolo::Error);
  EXPECT_THROW(geoyolo::DelayLine<int>(0.0, 1.0, 1), geoyolo::Error);
  EXPECT_THROW(geoyolo::DelayLine<int>(0.0, -0.5, 1), geoyolo::Error);
  EXPECT_THROW(geoyolo::DelayLine<int>(0.0, std::nan(""), 1), geoyolo::Error);
  EXPECT_THROW(geoyolo::DelayLine<int>(0.0, 0.0, 1, 0), geoyolo::Error);
}
