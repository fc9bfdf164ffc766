// SPDX-License-Identifier: GPL-3.0-or-later
// rostest of the detection node with the real YOLOv8n-seg model: masks are
// stamped with the image's stamp, a camera faster than inference makes it
// drop stale frames instead of queueing them, and in ~keyframes_only mode
// every keyframe image is answered.
#include <geoyolo_slam/ObjectMasks.h>
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <sensor_msgs/Image.h>

#include <algorithm>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <string>
#include <vector>

#include "geoyolo_slam/ros/sensor_conversions.h"
#include "test_support.h"
#include "ros_test_support.h"

namespace fs = std::filesystem;
using namespace geoyolo;

namespace {

std::vector<cv::Mat> sittingFrames() {
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(test::sharedDir() + "/data/tum_fr3_sitting_xyz_rgb20/rgb")) {
    files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  std::vector<cv::Mat> images;
  for (const auto& f : files) images.push_back(cv::imread(f, cv::IMREAD_COLOR));
  return images;
}

struct Received {
  std::vector<double> stamps;
  std::vector<float> latency_ms;
  std::vector<size_t> persons;
};

void record(Received& r, const geoyolo_slam::ObjectMasksConstPtr& m) {
  r.stamps.push_back(m->header.stamp.toSec());
  r.latency_ms.push_back(m->latency_ms);
  size_t persons = 0;
  for (const auto& in : m->instances) persons += in.class_name == "person";
  r.persons.push_back(persons);
  EXPECT_EQ(m->labels.encoding, "16UC1");
}

}  // namespace

TEST(DetectionNode, CameraFasterThanInferenceDropsStaleFramesAndKeepsStamps) {
  GEOYOLO_REQUIRE_SHARED("data/tum_fr3_sitting_xyz_rgb20/rgb");
  ros::NodeHandle nh;
  const std::vector<cv::Mat> images = sittingFrames();
  ASSERT_EQ(images.size(), 20u);
  Received live, keyframes;
  auto live_sub = nh.subscribe<geoyolo_slam::ObjectMasks>("geoyolo/masks", 100, [&](const auto& m) { record(live, m); });
  auto kf_sub = nh.subscribe<geoyolo_slam::ObjectMasks>("geoyolo/keyframe_masks", 100,
                                                        [&](const auto& m) { record(keyframes, m); });
  auto camera = nh.advertise<sensor_msgs::Image>("camera/rgb/image_color", 1);
  auto kf_images = nh.advertise<sensor_msgs::Image>("geoyolo/keyframe_image", 10);
  // The model loads and is checked at start-up: wait for both nodes.
  test::waitFor([&] { return camera.getNumSubscribers() > 0 && kf_images.getNumSubscribers() > 0 &&
                       live_sub.getNumPublishers() > 0 && kf_sub.getNumPublishers() > 0; }, 60.0);
  ASSERT_GT(camera.getNumSubscribers(), 0u) << "detection node did not start (model path?)";
  ASSERT_GT(kf_images.getNumSubscribers(), 0u) << "keyframes-only detection node did not start";
  ros::WallDuration(0.5).sleep();

  // A 100 Hz camera over the 20 frames, at least 100 frames and until the
  // node has answered 6 (at most 30 s): faster than any CPU YOLO call (38-57
  // ms on one machine, 320-370 ms on a slower one), so the node must drop
  // frames. A fixed 100 frames gave a slow machine too few answers to judge.
  int sent_frames = 0;
  std::set<double> sent;
  const ros::Time t0 = ros::Time::now();
  for (int k = 0; k < 3000 && (k < 100 || live.stamps.size() < 6); ++k, ++sent_frames) {
    const ros::Time stamp = ros::Time::now();
    sent.insert(stamp.toSec());
    camera.publish(ros_io::toImageMsg(images[static_cast<size_t>(k) % images.size()], "bgr8", stamp, "camera"));
    const ros::WallTime next = ros::WallTime::now() + ros::WallDuration(1.0 / 100);
    test::waitFor([&] { return ros::WallTime::now() >= next; }, 1.0);
  }
  test::waitFor([&] { return false; }, 3.0);  // the last frames finish
  const double span = (ros::Time::now() - t0).toSec();
  std::vector<float> lat = live.latency_ms;
  std::sort(lat.begin(), lat.end());
  const size_t with_two = static_cast<size_t>(std::count_if(live.persons.begin(), live.persons.end(), [](size_t p) { return p >= 2; }));
  std::printf("live: %zu of %d frames segmented in %.1f s, latency median %.0f ms, max %.0f ms; both persons in %zu\n",
              live.stamps.size(), sent_frames, span, lat.empty() ? 0.0 : lat[lat.size() / 2], lat.empty() ? 0.0 : lat.back(), with_two);
  ASSERT_GE(live.stamps.size(), 5u);
  EXPECT_LT(live.stamps.size(), static_cast<size_t>(sent_frames) * 3 / 4)
      << "a 100 Hz camera outruns CPU inference: stale frames are dropped";
  for (size_t i = 0; i < live.stamps.size(); ++i) {
    EXPECT_EQ(sent.count(live.stamps[i]), 1u) << "masks stamped with an image's stamp";
    if (i) {
      EXPECT_GT(live.stamps[i], live.stamps[i - 1]) << "newest first, never an older frame after a newer one";
    }
  }
  // No queue: each image waits at most for the call in progress.
  EXPECT_LT(lat.back(), 1000.0f);
  EXPECT_GE(with_two, 0.8 * live.stamps.size());

  // Keyframes-only mode: of a burst of 5 keyframe images, the one being
  // segmented and the newest are answered (~queue_size 1); the ones between
  // are skipped, never answered after a newer one.
  std::set<double> kf_sent;
  double newest = 0;
  for (int k = 0; k < 5; ++k) {
    const ros::Time stamp = ros::Time::now();
    kf_sent.insert(stamp.toSec());
    newest = stamp.toSec();
    kf_images.publish(ros_io::toImageMsg(images[static_cast<size_t>(4 * k)], "bgr8", stamp, "camera"));
    ros::WallDuration(0.005).sleep();
  }
  test::waitFor([&] { return !keyframes.stamps.empty() && keyframes.stamps.back() == newest; }, 20.0);
  test::waitFor([&] { return false; }, 1.0);  // nothing else comes
  ASSERT_GE(keyframes.stamps.size(), 2u);
  EXPECT_LT(keyframes.stamps.size(), 5u) << "keyframes that waited behind a newer one are skipped";
  EXPECT_EQ(keyframes.stamps.back(), newest) << "the newest keyframe is always answered";
  for (size_t i = 0; i < keyframes.stamps.size(); ++i) {
    EXPECT_EQ(kf_sent.count(keyframes.stamps[i]), 1u);
    if (i) EXPECT_GT(keyframes.stamps[i], keyframes.stamps[i - 1]);
  }
  EXPECT_EQ(static_cast<size_t>(std::count_if(keyframes.persons.begin(), keyframes.persons.end(),
                                              [](size_t p) { return p >= 2; })),
            keyframes.stamps.size());
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_detection_node");
  return RUN_ALL_TESTS();
}
