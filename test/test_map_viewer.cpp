// SPDX-License-Identifier: GPL-3.0-or-later
// rostest of the map viewer node: a run's output folder is shown as the live
// nodes show it (latched cloud, OctoMap voxels, trajectory), the measure node
// picks on it, and missing or corrupt files end the node with a message.
#include <geometry_msgs/PointStamped.h>
#include <gtest/gtest.h>
#include <nav_msgs/Path.h>
#include <octomap/OcTree.h>
#include <ros/ros.h>
#include <sensor_msgs/PointCloud2.h>
#include <signal.h>
#include <std_srvs/Trigger.h>
#include <sys/wait.h>
#include <unistd.h>
#include <visualization_msgs/Marker.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include <std_msgs/String.h>

#include <random>

#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/io/cloud_stream.h"
#include "geoyolo_slam/io/trajectory_io.h"
#include "test_support.h"
#include "ros_test_support.h"

using namespace geoyolo;

namespace {

/// Starts one of the package's nodes with `args` (rosrun style), its output
/// into `log`.
pid_t startNode(const std::string& type, const std::vector<std::string>& args, const std::string& log) {
  const std::string bin = std::string(GEOYOLO_BIN_DIR) + "/" + type;
  const pid_t pid = fork();
  if (pid == 0) {
    FILE* f = std::fopen(log.c_str(), "w");
    if (f) dup2(fileno(f), STDOUT_FILENO), dup2(fileno(f), STDERR_FILENO);
    std::vector<char*> argv{const_cast<char*>(bin.c_str())};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(bin.c_str(), argv.data());
    _exit(127);
  }
  return pid;
}

pid_t startViewer(const std::vector<std::string>& args, const std::string& log) {
  return startNode("map_viewer_node", args, log);
}

/// Exit code of `pid` once it ends within `seconds`; -1 if it did not end.
int exitCode(pid_t pid, double seconds) {
  const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(seconds);
  int status = 0;
  while (ros::WallTime::now() < until) {
    if (waitpid(pid, &status, WNOHANG) == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128;
    ros::WallDuration(0.02).sleep();
  }
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  return -1;
}

}  // namespace

TEST(MapViewer, ShowsARunsOutputsAndTheMeasureNodePicksOnThem) {
  const std::string dir = test::makeTempDir("viewer");
  dense::Cloud cloud;  // a 2 x 1 m wall at y = 3
  for (int i = 0; i < 100; ++i) {
    for (int j = 0; j < 50; ++j) {
      pcl::PointXYZRGB p;
      p.x = 0.02f * i, p.y = 3.0f, p.z = 0.02f * j;
      p.r = 200, p.g = 100, p.b = 50;
      cloud.push_back(p);
    }
  }
  dense::saveCloud(cloud, dir + "/static_cloud.ply");
  octomap::OcTree tree(0.1);
  for (int i = 0; i < 20; ++i) tree.updateNode(octomap::point3d(0.1f * i + 0.05f, 3.05f, 0.55f), true);
  ASSERT_TRUE(tree.writeBinary(dir + "/static_map.bt"));
  io::Trajectory traj;
  for (int k = 0; k < 30; ++k) {
    io::StampedPose p;
    p.stamp = 100.0 + k / 30.0;
    p.pose.translation() = Eigen::Vector3d(0.01 * k, 0, 1.2);
    traj.push_back(p);
  }
  io::writeTumTrajectory(dir + "/trajectory.txt", traj);

  ros::NodeHandle nh;
  size_t cloud_points = 0, voxels = 0, poses = 0;
  std::string cloud_frame;
  auto cloud_sub = nh.subscribe<sensor_msgs::PointCloud2>("geoyolo/static_cloud", 1,
                                                          [&](const sensor_msgs::PointCloud2ConstPtr& m) {
                                                            cloud_points = m->width * m->height;
                                                            cloud_frame = m->header.frame_id;
                                                          });
  auto voxel_sub = nh.subscribe<visualization_msgs::Marker>(
      "geoyolo/occupied_voxels", 1, [&](const visualization_msgs::MarkerConstPtr& m) { voxels = m->points.size(); });
  auto path_sub = nh.subscribe<nav_msgs::Path>("geoyolo/path", 1,
                                               [&](const nav_msgs::PathConstPtr& m) { poses = m->poses.size(); });
  std::vector<geometry_msgs::PointStamped> picked;
  auto picked_sub = nh.subscribe<geometry_msgs::PointStamped>(
      "geoyolo/measurement/picked", 10, [&](const geometry_msgs::PointStampedConstPtr& m) { picked.push_back(*m); });

  const pid_t viewer = startViewer({"__name:=viewer_good", "_dir:=" + dir}, dir + "/viewer.log");
  test::waitFor([&] { return cloud_points > 0 && voxels > 0 && poses > 0; }, 20.0);
  EXPECT_EQ(cloud_points, cloud.size());
  EXPECT_EQ(cloud_frame, "map");
  EXPECT_EQ(voxels, 20u);
  EXPECT_EQ(poses, traj.size());

  // The measure node has the latched cloud too: a click 3 cm in front of
  // the wall snaps onto it.
  auto click_pub = nh.advertise<geometry_msgs::PointStamped>("clicked_point", 10);
  test::waitFor([&] { return click_pub.getNumSubscribers() > 0; }, 10.0);
  ros::WallDuration(0.5).sleep();
  geometry_msgs::PointStamped c;
  c.header.frame_id = "map";
  c.point.x = 0.5, c.point.y = 2.97, c.point.z = 0.5;
  click_pub.publish(c);
  test::waitFor([&] { return !picked.empty(); }, 5.0);
  ASSERT_EQ(picked.size(), 1u);
  EXPECT_NEAR(picked[0].point.y, 3.0, 1e-6);
  EXPECT_NEAR(picked[0].point.x, 0.5, 1e-6);

  kill(viewer, SIGINT);
  EXPECT_EQ(exitCode(viewer, 10.0), 0) << test::readText(dir + "/viewer.log");
}

TEST(MapViewer, ALargeCloudShowsAPreviewAtOnceAndPicksAnswerFromItsFullResolution) {
  const std::string dir = test::makeTempDir("viewer_large");
  // 300 000 points on a 6 x 2.5 m wall at y = 3 (a "large" cloud for a
  // ~large_cloud_mb of 1): the preview has one point in 60 of them.
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<io::CloudPoint> pts(300'000);
  for (io::CloudPoint& p : pts) p.x = 6 * u(rng), p.y = 3.f, p.z = 2.5f * u(rng), p.r = 90;
  {
    io::CloudWriter w(dir + "/site.ply", pts.size());
    w.write(pts.data(), pts.size());
    w.finish();
  }
  ros::NodeHandle nh;
  std::vector<size_t> shown;
  std::string source;
  auto cloud_sub = nh.subscribe<sensor_msgs::PointCloud2>(
      "geoyolo/static_cloud", 5, [&](const sensor_msgs::PointCloud2ConstPtr& m) { shown.push_back(m->width * m->height); });
  auto source_sub = nh.subscribe<std_msgs::String>("geoyolo/static_cloud_source", 1,
                                                   [&](const std_msgs::StringConstPtr& m) { source = m->data; });
  std::vector<geometry_msgs::PointStamped> picked;
  auto picked_sub = nh.subscribe<geometry_msgs::PointStamped>(
      "geoyolo/measurement/picked", 10, [&](const geometry_msgs::PointStampedConstPtr& m) { picked.push_back(*m); });
  const pid_t viewer = startViewer({"__name:=viewer_large", "_cloud:=" + dir + "/site.ply", "_large_cloud_mb:=1",
                                    "_preview_points:=5000", "_max_display_points:=100000"},
                                   dir + "/viewer.log");
  test::waitFor([&] { return !source.empty(); }, 60.0);
  ASSERT_EQ(source, dir + "/site.ply") << test::readText(dir + "/viewer.log");
  ASSERT_FALSE(shown.empty());
  EXPECT_LE(shown.front(), 5000u) << "the first cloud shown is the preview";
  EXPECT_GE(shown.front(), 4000u);
  EXPECT_TRUE(std::filesystem::exists(dir + "/site.ply.lod"));

  // A click 1 cm in front of the wall: the pick is the nearest of all the
  // points, not of the 5000 shown.
  auto click_pub = nh.advertise<geometry_msgs::PointStamped>("clicked_point", 10);
  test::waitFor([&] { return click_pub.getNumSubscribers() > 0; }, 10.0);
  ros::WallDuration(1.0).sleep();  // the measure node opens the cache on the source message
  geometry_msgs::PointStamped c;
  c.header.frame_id = "map";
  c.point.x = 2.345, c.point.y = 2.99, c.point.z = 1.234;
  click_pub.publish(c);
  test::waitFor([&] { return !picked.empty(); }, 5.0);
  ASSERT_EQ(picked.size(), 1u);
  double best = 1e9;
  io::CloudPoint nearest;
  for (const io::CloudPoint& p : pts) {
    const double d = std::hypot(p.x - c.point.x, p.y - c.point.y, p.z - c.point.z);
    if (d < best) best = d, nearest = p;
  }
  EXPECT_NEAR(picked[0].point.x, nearest.x, 1e-6);
  EXPECT_NEAR(picked[0].point.z, nearest.z, 1e-6);
  EXPECT_NEAR(picked[0].point.y, 3.0, 1e-6);
  kill(viewer, SIGINT);
  EXPECT_EQ(exitCode(viewer, 10.0), 0) << test::readText(dir + "/viewer.log");
  EXPECT_NE(test::readText(dir + "/viewer.log").find("picks answer from all 300000 points"), std::string::npos)
      << test::readText(dir + "/viewer.log");  // read once the node ended: its log is flushed then
}

TEST(MapViewer, MissingOrCorruptFilesEndTheNodeWithAMessage) {
  const std::string dir = test::makeTempDir("viewer_bad");
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  test::writeText(dir + "/broken.ply", "ply\nformat ascii 1.0\nelement vertex 10\nproperty float x\nend_header\n1\n");
  test::writeText(dir + "/static_cloud.pcd", "not a cloud");
  std::vector<Case> cases = {
      {{"_cloud:=" + dir + "/nothing_here.ply"}, "no such file"},
      {{"_dir:=" + dir + "/no_such_folder"}, "is not a folder"},
      {{}, "set ~dir"},
      {{"_cloud:=" + dir + "/broken.ply"}, "broken.ply"},
      {{"_dir:=" + dir}, "static_cloud.pcd"},
  };
  dense::Cloud one;
  one.push_back(pcl::PointXYZRGB());
  const std::string good = dir + "/good.ply";
  dense::saveCloud(one, good);
  test::writeText(dir + "/bad.bt", "# Octomap OcTree binary file\nnonsense");
  cases.push_back({{"_cloud:=" + good, "_octomap:=" + dir + "/bad.bt"}, "not a binary OctoMap"});
  cases.push_back({{"_cloud:=" + good, "_trajectory:=" + dir + "/no_traj.txt"}, "no_traj.txt"});
  int k = 0;
  for (const Case& c : cases) {
    std::vector<std::string> args = c.args;
    args.insert(args.begin(), "__name:=viewer_bad_" + std::to_string(k));
    const std::string log = dir + "/bad_" + std::to_string(k++) + ".log";
    const int code = exitCode(startViewer(args, log), 20.0);
    const std::string out = test::readText(log);
    EXPECT_EQ(code, 1) << c.message << ":\n" << out;
    EXPECT_NE(out.find(c.message), std::string::npos) << out;
  }
}

// dense_save.test: a dense mapping node whose output folder cannot be
// created, and one without ~output_dir. Saving says why it cannot, and the
// node goes on answering.
TEST(DenseSave, AnUnwritableOrMissingOutputFolderIsReportedAndTheNodeSurvives) {
  for (int k = 0; k < 2; ++k) {
    std_srvs::Trigger t;
    ASSERT_TRUE(ros::service::waitForService("geoyolo/dense_mapping/save", ros::Duration(10.0)));
    ASSERT_TRUE(ros::service::call("geoyolo/dense_mapping/save", t)) << "the node must still answer (call " << k << ")";
    EXPECT_FALSE(t.response.success);
    EXPECT_NE(t.response.message.find("/dev/null/geoyolo"), std::string::npos) << t.response.message;
  }
  std_srvs::Trigger t;
  ASSERT_TRUE(ros::service::waitForService("no_output/geoyolo/dense_mapping/save", ros::Duration(10.0)));
  ASSERT_TRUE(ros::service::call("no_output/geoyolo/dense_mapping/save", t));
  EXPECT_FALSE(t.response.success);
  EXPECT_EQ(t.response.message, "~output_dir is not set: nowhere to save");
}

// SIGTERM (kill, timeout, roslaunch's escalation) and SIGHUP (a closed
// terminal) end a node as Ctrl-C does: it writes its outputs and exits 0.
TEST(DenseSave, TermAndHupEndTheNodeAsCtrlCDoes) {
  const std::string dir = test::makeTempDir("dense_signals");
  for (const int sig : {SIGTERM, SIGHUP}) {
    const std::string ns = "sig" + std::to_string(sig), out = dir + "/" + ns;
    const pid_t pid = startNode("dense_mapping_node",
                                {"__name:=dense", "__ns:=" + ns, "_config:=" + test::configPath("synthetic.yaml"),
                                 "_output_dir:=" + out},
                                dir + "/" + ns + ".log");
    ASSERT_TRUE(ros::service::waitForService(ns + "/geoyolo/dense_mapping/save", ros::Duration(20.0)));
    kill(pid, sig);
    const std::string log = dir + "/" + ns + ".log";
    EXPECT_EQ(exitCode(pid, 20.0), 0) << "signal " << sig << ": " << test::readText(log);
    EXPECT_NE(test::readText(log).find("geoyolo dense: 0 keyframes received"), std::string::npos) << test::readText(log);
  }
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_map_viewer");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
