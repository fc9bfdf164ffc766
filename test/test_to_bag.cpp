// SPDX-License-Identifier: GPL-3.0-or-later
// Folder -> bag conversion in the official TUM layout, read back with rosbag.
#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/ros/bag_frame_source.h"
#include "geoyolo_slam/ros/tum_bag_writer.h"
#include "geoyolo_slam/synth/sequence.h"
#include "test_support.h"

using namespace geoyolo;

namespace {

// A synthetic sequence of `frames` frames in dir/seq, read with `cam`'s settings.
io::TumDatasetReader syntheticReader(const std::string& dir, int frames, const io::CameraConfig& cam) {
  synth::SequenceOptions o;
  o.frames = frames;
  o.out_dir = dir + "/seq";
  synth::generateSequence(o);
  return io::TumDatasetReader(o.out_dir, {cam.max_association_dt_s, cam.depth});
}

}  // namespace

TEST(ToBag, SyntheticSequenceInTumLayout) {
  const std::string dir = test::makeTempDir("bag");
  const io::CameraConfig cam = io::loadCameraConfig(test::configPath("synthetic.yaml"));
  const io::TumDatasetReader reader = syntheticReader(dir, 5, cam);
  const std::string bag_path = dir + "/seq.bag";
  const auto s = ros_io::writeTumBag(reader, cam, bag_path);
  EXPECT_EQ(s.frames, 5u);
  EXPECT_EQ(s.groundtruth_poses, 5u);
  EXPECT_FALSE(std::filesystem::exists(bag_path + ".partial"));

  rosbag::Bag bag(bag_path, rosbag::bagmode::Read);
  std::map<std::string, int> count;
  int depth_checked = 0;
  for (const rosbag::MessageInstance& m : rosbag::View(bag)) {
    ++count[m.getTopic()];
    if (m.getTopic() == "/camera/depth/image") {
      const auto img = m.instantiate<sensor_msgs::Image>();
      ASSERT_TRUE(img);
      EXPECT_EQ(img->encoding, "32FC1");
      ASSERT_EQ(img->width, 640u);
      const size_t i = static_cast<size_t>(depth_checked);
      EXPECT_NEAR(img->header.stamp.toSec(), reader.records()[i].depth_stamp, 1e-6);
      EXPECT_NEAR(m.getTime().toSec(), reader.records()[i].depth_stamp, 1e-6);
      // Metres, equal to the PNG / 5000 decode; holes as NaN.
      const io::RgbdFrame f = reader.load(i);
      int finite = 0;
      for (int r = 0; r < 480; r += 7) {
        for (int c = 0; c < 640; c += 7) {
          float z;
          std::memcpy(&z, &img->data[static_cast<size_t>(r) * img->step + static_cast<size_t>(c) * 4], 4);
          const float expected = f.depth_m.at<float>(r, c);
          if (expected == 0) {
            EXPECT_TRUE(std::isnan(z));
          } else {
            EXPECT_FLOAT_EQ(z, expected);
            ++finite;
          }
        }
      }
      EXPECT_GT(finite, 3000);
      ++depth_checked;
    } else if (m.getTopic() == "/camera/rgb/image_color") {
      const auto img = m.instantiate<sensor_msgs::Image>();
      ASSERT_TRUE(img);
      EXPECT_EQ(img->encoding, "rgb8");
    } else if (m.getTopic() == "/camera/rgb/camera_info") {
      const auto info = m.instantiate<sensor_msgs::CameraInfo>();
      ASSERT_TRUE(info);
      EXPECT_DOUBLE_EQ(info->K[0], cam.fx);
      EXPECT_DOUBLE_EQ(info->K[5], cam.cy);
    } else if (m.getTopic() == "/tf") {
      const auto tf = m.instantiate<tf2_msgs::TFMessage>();
      ASSERT_TRUE(tf);
      ASSERT_EQ(tf->transforms.size(), 1u);
      EXPECT_EQ(tf->transforms[0].header.frame_id, "world");
    }
  }
  EXPECT_EQ(count["/camera/rgb/image_color"], 5);
  EXPECT_EQ(count["/camera/depth/image"], 5);
  EXPECT_EQ(count["/camera/rgb/camera_info"], 5);
  EXPECT_EQ(count["/camera/depth/camera_info"], 5);
  EXPECT_EQ(count["/tf"], 5);
}

TEST(ToBag, UnwritablePathAndWrongImageSize) {
  const std::string dir = test::makeTempDir("bagbad");
  io::CameraConfig cam = io::loadCameraConfig(test::configPath("synthetic.yaml"));
  const io::TumDatasetReader reader = syntheticReader(dir, 2, cam);
  EXPECT_THROW(ros_io::writeTumBag(reader, cam, "/proc/geoyolo/x.bag"), Error);
  cam.width = 320;
  try {
    ros_io::writeTumBag(reader, cam, dir + "/wrong.bag");
    ADD_FAILURE() << "size mismatch accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("config says 320x480"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(dir + "/wrong.bag"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/wrong.bag.partial"));
}

namespace {

std::string commandOutput(const std::string& command) {
  std::string out;
  if (FILE* p = popen(command.c_str(), "r")) {
    char buf[512];
    while (fgets(buf, sizeof buf, p)) out += buf;
    pclose(p);
  }
  return out;
}

}  // namespace

// A bag says which camera it is: its camera_info replaces the intrinsics of
// a config guessed from the file name (the same Bonn bag renamed crowd.bag
// ran with the TUM fr3 camera), with a warning naming both; the OpenNI
// defaults the official TUM bags carry never replace a calibration; and the
// wrapper picks the config whose camera matches the bag's.
TEST(ToBag, CameraInfoOfTheBagWinsOverAGuessedConfig) {
  const std::string dir = test::makeTempDir("baginfo");
  const io::CameraConfig bonn = io::loadCameraConfig(test::configPath("bonn.yaml"));
  const io::TumDatasetReader reader = syntheticReader(dir, 2, bonn);
  const std::string bag = dir + "/crowd.bag";
  ros_io::writeTumBag(reader, bonn, bag);

  const ros_io::BagFrameSource source(bag, 0.02);
  const io::RecordedCamera* recorded = source.recordedCamera();
  ASSERT_NE(recorded, nullptr);
  EXPECT_DOUBLE_EQ(recorded->fx, bonn.fx);
  EXPECT_DOUBLE_EQ(recorded->cy, bonn.cy);
  EXPECT_DOUBLE_EQ(recorded->distortion[0], bonn.distortion[0]);
  io::CameraConfig guessed = io::loadCameraConfig(test::configPath("tum_fr3.yaml"));
  const std::string warning = io::adoptRecordedCamera(guessed, *recorded);
  EXPECT_NE(warning.find("disagrees with config 'tum_fr3'"), std::string::npos) << warning;
  EXPECT_NE(warning.find("fx 542.82"), std::string::npos) << warning;
  EXPECT_DOUBLE_EQ(guessed.fx, bonn.fx);
  EXPECT_DOUBLE_EQ(guessed.distortion[0], bonn.distortion[0]);
  EXPECT_EQ(io::adoptRecordedCamera(guessed, *recorded), "") << "the same camera again: no warning";

  // The driver defaults keep the config's calibration.
  io::RecordedCamera openni = *recorded;
  openni.fx = openni.fy = 525.0, openni.cx = 319.5, openni.cy = 239.5;
  openni.distortion = {};
  io::CameraConfig fr1 = io::loadCameraConfig(test::configPath("tum_fr1.yaml"));
  EXPECT_NE(io::adoptRecordedCamera(fr1, openni).find("uncalibrated OpenNI defaults"), std::string::npos);
  EXPECT_DOUBLE_EQ(fr1.fx, 517.306408);
  // Recorded intrinsics that are no camera's are an error, not adopted.
  io::RecordedCamera bad = *recorded;
  bad.cx = 99999;
  EXPECT_THROW(io::adoptRecordedCamera(fr1, bad), Error);

  const std::string script = std::string(GEOYOLO_SCRIPTS_DIR) + "/config_for_bag.py";
  const std::string chosen = commandOutput("/usr/bin/python3 " + script + " " + bag + " " + GEOYOLO_CONFIG_DIR);
  EXPECT_NE(chosen.find("/bonn.yaml"), std::string::npos) << chosen;
  // A synthetic sequence's camera is the OpenNI default: the name decides.
  const io::CameraConfig synthetic = io::loadCameraConfig(test::configPath("synthetic.yaml"));
  ros_io::writeTumBag(reader, synthetic, dir + "/synthetic.bag");
  EXPECT_EQ(commandOutput("/usr/bin/python3 " + script + " " + dir + "/synthetic.bag " + GEOYOLO_CONFIG_DIR), "");
}
