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
#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/mapping/mapping_server.h"
#include "geoyolo_slam/ros/bag_frame_source.h"
#include "geoyolo_slam/ros/keyframe_msg.h"
#include "geoyolo_slam/system/slam_system.h"
#include "geoyolo_slam/ros/tum_bag_writer.h"
#include "geoyolo_slam/synth/sequence.h"
#include "test_support.h"

using namespace geoyolo;

namespace {

// A synthetic sequence of `frames` frames in dir/seq, read with `cam`'s settings.
io::TumDatasetReader syntheticReader(const std::string& dir, int frames, const camera::CameraConfig& cam) {
  synth::SequenceOptions o;
  o.frames = frames;
  o.out_dir = dir + "/seq";
  synth::generateSequence(o);
  return io::TumDatasetReader(o.out_dir, {cam.max_association_dt_s, cam.depth});
}

}  // namespace

TEST(ToBag, SyntheticSequenceInTumLayout) {
  const std::string dir = test::makeTempDir("bag");
  const camera::CameraConfig cam = io::loadCameraConfig(test::configPath("synthetic.yaml"));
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
  camera::CameraConfig cam = io::loadCameraConfig(test::configPath("synthetic.yaml"));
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
  const camera::CameraConfig bonn = io::loadCameraConfig(test::configPath("bonn.yaml"));
  const io::TumDatasetReader reader = syntheticReader(dir, 2, bonn);
  const std::string bag = dir + "/crowd.bag";
  ros_io::writeTumBag(reader, bonn, bag);

  const ros_io::BagFrameSource source(bag, 0.02);
  const camera::RecordedCamera* recorded = source.recordedCamera();
  ASSERT_NE(recorded, nullptr);
  EXPECT_DOUBLE_EQ(recorded->fx, bonn.fx);
  EXPECT_DOUBLE_EQ(recorded->cy, bonn.cy);
  EXPECT_DOUBLE_EQ(recorded->distortion[0], bonn.distortion[0]);
  camera::CameraConfig guessed = io::loadCameraConfig(test::configPath("tum_fr3.yaml"));
  const std::string warning = camera::adoptRecordedCamera(guessed, *recorded);
  EXPECT_NE(warning.find("disagrees with config 'tum_fr3'"), std::string::npos) << warning;
  EXPECT_NE(warning.find("fx 542.82"), std::string::npos) << warning;
  EXPECT_DOUBLE_EQ(guessed.fx, bonn.fx);
  EXPECT_DOUBLE_EQ(guessed.distortion[0], bonn.distortion[0]);
  EXPECT_EQ(camera::adoptRecordedCamera(guessed, *recorded), "") << "the same camera again: no warning";

  // The driver defaults keep the config's calibration.
  camera::RecordedCamera openni = *recorded;
  openni.fx = openni.fy = 525.0, openni.cx = 319.5, openni.cy = 239.5;
  openni.distortion = {};
  camera::CameraConfig fr1 = io::loadCameraConfig(test::configPath("tum_fr1.yaml"));
  EXPECT_NE(camera::adoptRecordedCamera(fr1, openni).find("uncalibrated OpenNI defaults"), std::string::npos);
  EXPECT_DOUBLE_EQ(fr1.fx, 517.306408);
  // Recorded intrinsics that are no camera's are an error, not adopted.
  camera::RecordedCamera bad = *recorded;
  bad.cx = 99999;
  EXPECT_THROW(camera::adoptRecordedCamera(fr1, bad), Error);

  const std::string script = std::string(GEOYOLO_SCRIPTS_DIR) + "/config_for_bag.py";
  const std::string chosen = commandOutput("/usr/bin/python3 " + script + " " + bag + " " + GEOYOLO_CONFIG_DIR);
  EXPECT_NE(chosen.find("/bonn.yaml"), std::string::npos) << chosen;
  // A synthetic sequence's camera is the OpenNI default: the name decides.
  const camera::CameraConfig synthetic = io::loadCameraConfig(test::configPath("synthetic.yaml"));
  ros_io::writeTumBag(reader, synthetic, dir + "/synthetic.bag");
  EXPECT_EQ(commandOutput("/usr/bin/python3 " + script + " " + dir + "/synthetic.bag " + GEOYOLO_CONFIG_DIR), "");
}

// The keyframe images as they cross to the dense node: raw, and compressed
// for a link between hosts (JPEG colour, PNG depth in millimetres, labels).
TEST(Messages, KeyframeImagesComeBackRawAndCompressed) {
  const std::string dir = test::makeTempDir("kf_images");
  const io::TumDatasetReader reader = syntheticReader(dir, 1, io::loadCameraConfig(test::configPath("synthetic.yaml")));
  const io::RgbdFrame f = reader.load(0);
  cv::Mat labels(f.bgr.size(), CV_16UC1, cv::Scalar(0));
  cv::rectangle(labels, {100, 100, 80, 120}, cv::Scalar(3), cv::FILLED);
  size_t raw_bytes = 0;
  for (const bool compressed : {false, true}) {
    geoyolo_slam::DenseKeyframe m;
    m.header.stamp = ros::Time(f.stamp);
    ros_io::setKeyframeImages(m, f.bgr, f.depth_m, labels, compressed);
    const size_t bytes = ros::serialization::serializationLength(m);
    if (!compressed) raw_bytes = bytes;
    const ros_io::KeyframeImages back = ros_io::keyframeImagesOf(m);
    ASSERT_EQ(back.bgr.size(), f.bgr.size());
    EXPECT_EQ(cv::countNonZero(back.labels != labels), 0) << "labels are exact";
    double max_depth_error = 0;
    for (int v = 0; v < f.depth_m.rows; ++v)
      for (int u = 0; u < f.depth_m.cols; ++u)
        max_depth_error = std::max(max_depth_error, std::abs(double(back.depth_m.at<float>(v, u)) - f.depth_m.at<float>(v, u)));
    EXPECT_LE(max_depth_error, compressed ? 0.0005 + 1e-6 : 0.0) << "depth to the millimetre";
    cv::Mat diff;
    cv::absdiff(back.bgr, f.bgr, diff);
    const double mean_colour_error = cv::mean(diff.reshape(1))[0];
    EXPECT_LT(mean_colour_error, compressed ? 3.0 : 1e-9);
    std::printf("keyframe images %s: %zu bytes, depth error up to %.4f m, colour %.2f grey levels\n",
                compressed ? "compressed" : "raw", bytes, max_depth_error, mean_colour_error);
    if (compressed) {
      EXPECT_LT(bytes * 4, raw_bytes) << "compressed is at least 4x smaller";
      geoyolo_slam::DenseKeyframe bad = m;
      bad.depth_compressed.format = "png 16UC1 cm";
      EXPECT_THROW(ros_io::keyframeImagesOf(bad), Error);
      bad = m;
      bad.rgb_compressed.data.resize(100);
      EXPECT_THROW(ros_io::keyframeImagesOf(bad), Error);
    }
  }
}

// Tracking's whole replica through the MapSnapshot message, as a respawned
// local mapping node receives it.
TEST(Messages, AMapSnapshotCrossesWhole) {
  const system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  const std::string dir = test::makeTempDir("snapshot_msg");
  const io::TumDatasetReader reader = syntheticReader(dir, 45, config.camera);
  system::SlamSystem tracking(config, system::MappingMode::kRemote);
  mapping::MappingServer server(tracking.camera(), config.orb, config.mapping);
  tracking.setRemoteMapping([&](const mapping::KeyFramePacket& p) { tracking.applyMapUpdate(server.process(p)); }, true);
  for (size_t i = 0; i < reader.size(); ++i) {
    const io::RgbdFrame f = reader.load(i);
    tracking.processFrame(f.bgr, f.depth_m, f.stamp);
  }
  const mapping::MapSnapshot a = tracking.mapSnapshot();
  ASSERT_GE(a.keyframes.size(), 2u);
  std_msgs::Header h;
  h.frame_id = "map";
  const geoyolo_slam::MapSnapshot msg = ros_io::toSnapshotMsg(a, h);
  const mapping::MapSnapshot b = ros_io::snapshotFromMsg(msg);
  ASSERT_EQ(b.keyframes.size(), a.keyframes.size());
  ASSERT_EQ(b.points.size(), a.points.size());
  for (size_t k = 0; k < a.keyframes.size(); ++k) {
    EXPECT_EQ(b.keyframes[k].id, a.keyframes[k].id);
    EXPECT_EQ(b.keyframes[k].point_ids, a.keyframes[k].point_ids);
    EXPECT_EQ(b.keyframes[k].anchor, a.keyframes[k].anchor);
    EXPECT_LT((b.keyframes[k].T_cw.matrix() - a.keyframes[k].T_cw.matrix()).norm(), 1e-9);
    EXPECT_EQ(b.graph[k].parent, a.graph[k].parent);
    EXPECT_EQ(b.graph[k].culled, a.graph[k].culled);
    EXPECT_EQ(b.graph[k].connections, a.graph[k].connections);
  }
  for (size_t k = 0; k < a.points.size(); ++k) {
    EXPECT_EQ(b.points[k].position, a.points[k].position);
    EXPECT_EQ(b.points[k].descriptor, a.points[k].descriptor);
    EXPECT_EQ(b.statuses[k].visible, a.statuses[k].visible);
    EXPECT_EQ(b.statuses[k].moving_probability, a.statuses[k].moving_probability);
    EXPECT_EQ(b.first_keyframes[k], a.first_keyframes[k]);
  }
  mapping::MappingServer restarted(tracking.camera(), config.orb, config.mapping);
  restarted.load(b);
  EXPECT_EQ(restarted.map().mapPoints().size(), a.points.size());
  geoyolo_slam::MapSnapshot bad = msg;
  bad.status_flags.pop_back();
  EXPECT_THROW(ros_io::snapshotFromMsg(bad), Error);
  std::printf("map snapshot: %zu keyframes, %zu points, %u bytes as a message\n", a.keyframes.size(), a.points.size(),
              ros::serialization::serializationLength(msg));
}
