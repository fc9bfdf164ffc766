// SPDX-License-Identifier: GPL-3.0-or-later
// rostest of link_relay_node (docs/reliability.md, "More than one host"):
// the delay and the loss it injects, the order it keeps, and messages of any
// type forwarded unchanged.
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/Header.h>

#include <algorithm>
#include <vector>

#include "ros_test_support.h"

using geoyolo::test::waitFor;

namespace {

bool waitForSubscriber(ros::Publisher& pub) {
  waitFor([&] { return pub.getNumSubscribers() > 0; }, 10.0);
  return pub.getNumSubscribers() > 0;
}

}  // namespace

TEST(LinkRelay, DelaysLosesAShareAndKeepsTheOrder) {
  ros::NodeHandle nh;
  ros::Publisher pub = nh.advertise<std_msgs::Header>("link_test/headers", 1000);
  std::vector<uint32_t> seqs;
  std::vector<double> delays;
  ros::Subscriber sub = nh.subscribe<std_msgs::Header>(
      "link_test/headers_relayed", 1000, [&](const std_msgs::HeaderConstPtr& h) {
        seqs.push_back(h->seq);
        delays.push_back((ros::WallTime::now() - ros::WallTime(h->stamp.sec, h->stamp.nsec)).toSec());
      });
  ASSERT_TRUE(waitForSubscriber(pub)) << "the relay never subscribed";
  // The relay advertises its output with the first message: send one and
  // wait until the test's subscriber is connected to it.
  const int n = 400;
  for (int i = 0; i < n; ++i) {
    std_msgs::Header h;
    h.seq = static_cast<uint32_t>(i);
    const ros::WallTime now = ros::WallTime::now();
    h.stamp = ros::Time(now.sec, now.nsec);
    pub.publish(h);
    if (i == 0) {
      waitFor([&] { return sub.getNumPublishers() > 0; }, 10.0);
      seqs.clear();
      delays.clear();
    }
    ros::spinOnce();
    ros::WallDuration(0.004).sleep();
  }
  waitFor([&] { return !seqs.empty() && seqs.back() == static_cast<uint32_t>(n - 1); }, 3.0);
  waitFor([] { return false; }, 0.3);  // the last ones still in the line
  const double sent = n - 1;           // the first was for the connection
  // 20 % loss of 399: 319 expected, sigma 8.
  EXPECT_GT(seqs.size(), static_cast<size_t>(0.8 * sent - 40)) << "lost more than 20 %";
  EXPECT_LT(seqs.size(), static_cast<size_t>(0.8 * sent + 40)) << "lost less than 20 %";
  EXPECT_TRUE(std::is_sorted(seqs.begin(), seqs.end())) << "the link reordered messages";
  EXPECT_EQ(std::adjacent_find(seqs.begin(), seqs.end()), seqs.end()) << "a message came twice";
  ASSERT_FALSE(delays.empty());
  std::sort(delays.begin(), delays.end());
  EXPECT_GE(delays.front(), 0.049) << "a message came before the link's delay";
  EXPECT_LT(delays[delays.size() / 2], 0.090) << "the median delay is far above the 50 ms asked for";
}

TEST(LinkRelay, ForwardsAnyTypeUnchanged) {
  ros::NodeHandle nh;
  ros::Publisher pub = nh.advertise<sensor_msgs::Image>("link_test/images", 10);
  std::vector<sensor_msgs::ImageConstPtr> got;
  ros::Subscriber sub = nh.subscribe<sensor_msgs::Image>(
      "link_test/images_relayed", 10, [&](const sensor_msgs::ImageConstPtr& m) { got.push_back(m); });
  ASSERT_TRUE(waitForSubscriber(pub));
  sensor_msgs::Image img;
  img.header.frame_id = "camera";
  img.height = 48;
  img.width = 64;
  img.encoding = "bgr8";
  img.step = 64 * 3;
  img.data.resize(img.step * img.height);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = static_cast<uint8_t>(i * 31 + 7);
  for (int i = 0; i < 3; ++i) {
    img.header.seq = static_cast<uint32_t>(i);
    pub.publish(img);
    if (i == 0) waitFor([&] { return sub.getNumPublishers() > 0; }, 10.0);
    waitFor([&] { return !got.empty() && got.back()->header.seq == static_cast<uint32_t>(i); }, 5.0);
  }
  ASSERT_FALSE(got.empty());
  const sensor_msgs::Image& last = *got.back();
  EXPECT_EQ(last.header.seq, 2u);
  EXPECT_EQ(last.header.frame_id, "camera");
  EXPECT_EQ(last.encoding, "bgr8");
  EXPECT_EQ(last.width, 64u);
  EXPECT_EQ(last.data, img.data);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_link_relay");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
