// SPDX-License-Identifier: GPL-3.0-or-later
// rostest of the measure node (docs/architecture.md 9): a click in another frame is
// brought into the map frame through tf and snaps to the static cloud; the
// distances, markers, the reset service, the CSV and bad clicks.
#include <geometry_msgs/PointStamped.h>
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <sensor_msgs/PointCloud2.h>
#include <sensor_msgs/point_cloud2_iterator.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <visualization_msgs/MarkerArray.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <string>
#include <vector>
#include "ros_test_support.h"

using geoyolo::test::waitFor;

namespace {

std::vector<std::string> csvRows(const std::string& path) {
  std::ifstream f(path);
  std::vector<std::string> rows;
  for (std::string l; std::getline(f, l);) rows.push_back(l);
  return rows;
}

/// A 1 x 1 m plane at z = 1 m in the map frame, 2 cm spacing, grey.
sensor_msgs::PointCloud2 planeCloud() {
  sensor_msgs::PointCloud2 msg;
  msg.header.frame_id = "map";
  msg.header.stamp = ros::Time::now();
  sensor_msgs::PointCloud2Modifier mod(msg);
  mod.setPointCloud2FieldsByString(2, "xyz", "rgb");
  mod.resize(51 * 51);
  sensor_msgs::PointCloud2Iterator<float> x(msg, "x"), y(msg, "y"), z(msg, "z");
  sensor_msgs::PointCloud2Iterator<uint8_t> rgb(msg, "rgb");
  for (int i = 0; i <= 50; ++i) {
    for (int j = 0; j <= 50; ++j, ++x, ++y, ++z, ++rgb) {
      *x = 0.02f * i, *y = 0.02f * j, *z = 1.0f;
      rgb[0] = 10, rgb[1] = 20, rgb[2] = 30;  // b, g, r
    }
  }
  return msg;
}

geometry_msgs::PointStamped click(const std::string& frame, double x, double y, double z) {
  geometry_msgs::PointStamped p;
  p.header.frame_id = frame;
  p.header.stamp = ros::Time(0);  // latest transform, as rviz's tool sends
  p.point.x = x, p.point.y = y, p.point.z = z;
  return p;
}

}  // namespace

TEST(MeasureNode, ClicksSnapToTheCloudInTheMapFrameAndAreMeasured) {
  ros::NodeHandle nh;
  tf2_ros::StaticTransformBroadcaster tf;
  geometry_msgs::TransformStamped t;  // camera frame origin at map (1, 0, 0)
  t.header.stamp = ros::Time::now();
  t.header.frame_id = "map";
  t.child_frame_id = "camera";
  t.transform.translation.x = 1.0;
  t.transform.rotation.w = 1.0;
  tf.sendTransform(t);

  std::vector<geometry_msgs::PointStamped> picked;
  visualization_msgs::MarkerArray markers;
  size_t marker_msgs = 0;
  auto picked_sub = nh.subscribe<geometry_msgs::PointStamped>(
      "geoyolo/measurement/picked", 10, [&](const geometry_msgs::PointStampedConstPtr& m) { picked.push_back(*m); });
  auto markers_sub = nh.subscribe<visualization_msgs::MarkerArray>(
      "geoyolo/measurement/markers", 10, [&](const visualization_msgs::MarkerArrayConstPtr& m) {
        markers = *m;
        ++marker_msgs;
      });
  auto cloud_pub = nh.advertise<sensor_msgs::PointCloud2>("geoyolo/static_cloud", 1, true);
  auto click_pub = nh.advertise<geometry_msgs::PointStamped>("clicked_point", 10);
  waitFor([&] { return cloud_pub.getNumSubscribers() > 0 && click_pub.getNumSubscribers() > 0; }, 20.0);
  ASSERT_GT(click_pub.getNumSubscribers(), 0u) << "the measure node never subscribed to clicked_point";
  cloud_pub.publish(planeCloud());
  ros::WallDuration(0.5).sleep();  // the latched cloud reaches the node first

  // In the camera frame: map (0.013, 0.007, 1.01), 1.4 cm from the cloud point (0.02, 0, 1).
  click_pub.publish(click("camera", -0.987, 0.007, 1.01));
  waitFor([&] { return picked.size() >= 1; }, 5.0);
  ASSERT_EQ(picked.size(), 1u);
  EXPECT_EQ(picked[0].header.frame_id, "map");
  EXPECT_NEAR(picked[0].point.x, 0.02, 1e-5);
  EXPECT_NEAR(picked[0].point.y, 0.0, 1e-5);
  EXPECT_NEAR(picked[0].point.z, 1.0, 1e-5);

  click_pub.publish(click("map", 0.62, 0.401, 1.003));
  waitFor([&] { return picked.size() >= 2; }, 5.0);
  ASSERT_EQ(picked.size(), 2u);
  EXPECT_NEAR(picked[1].point.x, 0.62, 1e-5);
  EXPECT_NEAR(picked[1].point.y, 0.40, 1e-5);
  waitFor([&] { return markers.markers.size() >= 5; }, 2.0);
  bool line = false;
  std::string label;
  for (const auto& m : markers.markers) {
    line |= m.type == visualization_msgs::Marker::LINE_STRIP && m.points.size() == 2;
    if (m.type == visualization_msgs::Marker::TEXT_VIEW_FACING && m.text.find(" m") != std::string::npos &&
        m.text[0] != 'P')
      label = m.text;
  }
  EXPECT_TRUE(line);
  EXPECT_EQ(label, "0.721 m");  // |(0.6, 0.4, 0)|

  // Bad clicks: not finite, a frame tf does not know. Neither is picked.
  click_pub.publish(click("map", std::numeric_limits<double>::quiet_NaN(), 0, 1));
  click_pub.publish(click("no_such_frame", 0.5, 0.5, 1));
  waitFor([&] { return picked.size() > 2; }, 1.5);
  EXPECT_EQ(picked.size(), 2u);

  std::string csv_path;
  ASSERT_TRUE(ros::param::get("/geoyolo_measure/output_file", csv_path));
  std::vector<std::string> rows = csvRows(csv_path);
  ASSERT_EQ(rows.size(), 3u) << "~output_file holds the header and the two picks";
  EXPECT_EQ(rows[1].rfind("1,1,0.0200,0.0000,1.0000,1,", 0), 0u) << rows[1];
  EXPECT_EQ(rows[2].rfind("1,2,0.6200,0.4000,1.0000,1,", 0), 0u) << rows[2];

  std_srvs::Trigger reset;
  ASSERT_TRUE(ros::service::waitForService("geoyolo/measurement/reset", ros::Duration(5.0)));
  const size_t before = marker_msgs;
  ASSERT_TRUE(ros::service::call("geoyolo/measurement/reset", reset));
  EXPECT_TRUE(reset.response.success);
  waitFor([&] { return marker_msgs > before; }, 2.0);
  ASSERT_EQ(markers.markers.size(), 1u) << "after a reset only the DELETEALL marker is left";
  EXPECT_EQ(markers.markers[0].action, visualization_msgs::Marker::DELETEALL);

  // The next click is P1 again, 0.3 m off the plane: kept as clicked.
  click_pub.publish(click("map", 0.5, 0.5, 1.3));
  waitFor([&] { return picked.size() >= 3; }, 5.0);
  ASSERT_EQ(picked.size(), 3u);
  EXPECT_NEAR(picked[2].point.z, 1.3, 1e-6);
  waitFor([&] { return csvRows(csv_path).size() >= 4; }, 2.0);  // rewritten just after publishing
  rows = csvRows(csv_path);
  ASSERT_EQ(rows.size(), 4u) << "the reset measurement stays in the file";
  EXPECT_EQ(rows[3].rfind("2,1,0.5000,0.5000,1.3000,0,", 0), 0u) << rows[3];
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_measure_node");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
