// SPDX-License-Identifier: GPL-3.0-or-later
// rostest: plays a synthetic sequence to the SLAM node in lockstep and checks
// the published trajectory (ATE bound) and the stamps of pose and path.
#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/PoseStamped.h>
#include <ros/network.h>
#include <xmlrpcpp/XmlRpc.h>
#include <csignal>
#include <gtest/gtest.h>
#include <unistd.h>
#include <nav_msgs/Path.h>
#include <ros/ros.h>
#include <std_srvs/Trigger.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/Header.h>

#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <opencv2/imgproc.hpp>
#include <limits>
#include <array>
#include <map>
#include <set>

#include "geoyolo_slam/eval/trajectory_eval.h"
#include "geoyolo_slam/io/trajectory_io.h"
#include "geoyolo_slam/mapping/map_file.h"
#include <geoyolo_slam/SaveMap.h>
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/ros/sensor_conversions.h"
#include "geoyolo_slam/ros/camera_info.h"
#include "geoyolo_slam/ros/masks_msg.h"
#include <geoyolo_slam/DenseKeyframe.h>
#include <geoyolo_slam/Keyframe.h>
#include <geoyolo_slam/MapUpdate.h>
#include <geoyolo_slam/ObjectMasks.h>
#include <sensor_msgs/PointCloud2.h>
#include "geoyolo_slam/synth/renderer.h"
#include "geoyolo_slam/synth/scene.h"

using namespace geoyolo;

namespace {

// The frame id of the malformed packet the test sends local mapping itself.
const char* const kOwnBadPacket = "geoyolo_test_bad_packet";

// The pid of a node of this graph, asked through its XML-RPC API (a pkill by
// name could hit a node of another rostest running beside this one).
int nodePid(const std::string& node) {
  XmlRpc::XmlRpcValue args, result, payload;
  args[0] = ros::this_node::getName();
  args[1] = node;
  if (!ros::master::execute("lookupNode", args, result, payload, true)) return -1;
  std::string host;
  uint32_t port = 0;
  if (!ros::network::splitURI(static_cast<std::string>(payload), host, port)) return -1;
  XmlRpc::XmlRpcClient client(host.c_str(), static_cast<int>(port), "/");
  XmlRpc::XmlRpcValue a, r;
  a[0] = ros::this_node::getName();
  if (!client.execute("getPid", a, r) || r.getType() != XmlRpc::XmlRpcValue::TypeArray || r.size() < 3) return -1;
  return static_cast<int>(r[2]);
}

}  // namespace


TEST(RosGraph, LockstepSyntheticTrajectory) {
  ros::NodeHandle nh, pnh("~");
  std::string scenario;
  int frames = 150;
  double max_ate = 0.02;
  pnh.param<std::string>("scenario", scenario, "sitting_xyz");
  pnh.param("frames", frames, 150);
  pnh.param("max_ate_m", max_ate, 0.02);
  bool publish_masks = false;
  pnh.param("publish_masks", publish_masks, false);
  auto masks_pub = nh.advertise<geoyolo_slam::ObjectMasks>("geoyolo/masks", 10);
  // keyframe_masks: the SLAM node's real-time mode (~masks:=keyframes). This
  // node plays the detection node in ~keyframes_only mode: it answers each
  // image on geoyolo/keyframe_image with that frame's ground-truth masks.
  bool keyframe_masks = false;
  pnh.param("keyframe_masks", keyframe_masks, false);
  std::map<double, detection::Segmentation> recent_masks;
  size_t keyframe_images = 0;
  auto kf_image_sub = nh.subscribe<sensor_msgs::Image>("geoyolo/keyframe_image", 10, [&](const sensor_msgs::ImageConstPtr& im) {
    ++keyframe_images;
    const auto it = recent_masks.find(im->header.stamp.toSec());
    ASSERT_NE(it, recent_masks.end()) << "keyframe image with an unknown stamp " << std::fixed
                                      << im->header.stamp.toSec() << " (known: " << recent_masks.size() << ", from "
                                      << (recent_masks.empty() ? 0.0 : recent_masks.begin()->first) << ")";
    masks_pub.publish(ros_io::toMasksMsg(it->second, im->header));
  });
  // With dense mapping in the graph: keyframes carry motion states, map
  // updates carry poses, and a static cloud comes out.
  bool check_dense = false;
  pnh.param("check_dense", check_dense, false);
  std::vector<double> keyframe_stamps;
  std::map<uint16_t, std::array<int, 3>> states;  // label -> unknown, static, moving (keyframes)
  size_t updates = 0, cloud_points = 0;
  // The dense map's keyframes (their own message: images, pose, objects).
  auto kf_sub = nh.subscribe<geoyolo_slam::DenseKeyframe>(
      "geoyolo/keyframe", 100, [&](const geoyolo_slam::DenseKeyframeConstPtr& k) {
        keyframe_stamps.push_back(k->header.stamp.toSec());
        EXPECT_EQ(k->rgb.encoding, "bgr8");
        EXPECT_EQ(k->depth.encoding, "32FC1");
        EXPECT_EQ(k->rgb.width * k->rgb.height, k->depth.width * k->depth.height);
        for (const auto& o : k->objects) ++states[o.label][o.state];
      });
  auto update_sub = nh.subscribe<geoyolo_slam::MapUpdate>("geoyolo/map_update", 100, [&](const geoyolo_slam::MapUpdateConstPtr& u) {
    EXPECT_EQ(u->keyframe_ids.size(), u->keyframe_poses.size());
    EXPECT_EQ(u->point_positions.size(), 3 * u->point_ids.size());
    EXPECT_EQ(u->moving_probabilities.size(), u->point_ids.size());
    ++updates;
  });
  // With tracking and local mapping as two nodes: every keyframe tracking
  // sends is answered by one map update naming it.
  bool check_map_updates = false;
  pnh.param("check_map_updates", check_map_updates, false);
  std::set<uint64_t> sent_keyframes, answered_keyframes;
  size_t replica_points = 0;
  auto tracking_kf_sub = nh.subscribe<geoyolo_slam::Keyframe>(
      "geoyolo/tracking/keyframe", 1000, [&](const geoyolo_slam::KeyframeConstPtr& k) {
        if (k->header.frame_id == kOwnBadPacket) return;  // the test's own malformed packet (below)
        sent_keyframes.insert(k->id);
        EXPECT_EQ(k->descriptors.size(), 32 * k->depths.size());
        EXPECT_EQ(k->keypoints.size(), 4 * k->depths.size());
        EXPECT_EQ(k->map_point_ids.size(), k->depths.size());
        EXPECT_EQ(k->new_point_positions.size(), 3 * k->new_point_ids.size());
        EXPECT_EQ(k->status_flags.size(), k->status_point_ids.size());
      });
  auto replica_update_sub = nh.subscribe<geoyolo_slam::MapUpdate>(
      "geoyolo/map_update", 1000, [&](const geoyolo_slam::MapUpdateConstPtr& u) {
        EXPECT_NE(u->processed_keyframe_id, 0u) << "an update names the keyframe it answers";
        answered_keyframes.insert(u->processed_keyframe_id);
        EXPECT_EQ(u->sync_point_descriptors.size(), 32 * u->sync_point_ids.size());
        replica_points += u->sync_point_ids.size();
      });
  // kill_local_mapping_at >= 0: the local_mapping node hangs at that frame
  // (SIGSTOP) and is SIGKILLed once the loss is reported (the launch file
  // respawns it). The run must complete, the tracking
  // node must report the loss on /diagnostics, and the new node must carry
  // on from tracking's map.
  int kill_at = -1;
  pnh.param("kill_local_mapping_at", kill_at, -1);
  int worst_level = 0, dense_worst_level = -1, detection_worst_level = -1;
  std::string last_health, dense_health, detection_health;
  // stop_detection_at >= 0: this node, playing the detection node, stops
  // answering and unsubscribes from the keyframe images at that frame (as
  // a detection node that dies): tracking goes on and reports it.
  int stop_detection_at = -1;
  pnh.param("stop_detection_at", stop_detection_at, -1);
  auto diag_sub = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 50, [&](const diagnostic_msgs::DiagnosticArrayConstPtr& d) {
        for (const auto& st : d->status) {
          if (st.name.find("dense feed") != std::string::npos) {
            dense_worst_level = std::max(dense_worst_level, static_cast<int>(st.level));
            dense_health = st.message;
          }
          if (st.name.find("detection feed") != std::string::npos) {
            detection_worst_level = std::max(detection_worst_level, static_cast<int>(st.level));
            detection_health = st.message;
          }
          if (st.name.find("local mapping") == std::string::npos) continue;
          worst_level = std::max(worst_level, static_cast<int>(st.level));
          last_health = st.message;
        }
      });
  uint64_t answered_before_kill = 0;
  int hung_pid = -1;
  // kill_dense_at >= 0: the dense mapping node is SIGKILLed at that frame
  // (the launch file respawns it); the new node must be re-fed by the
  // tracking node and end with every keyframe of the run.
  int kill_dense_at = -1;
  pnh.param("kill_dense_at", kill_dense_at, -1);
  auto cloud_sub = nh.subscribe<sensor_msgs::PointCloud2>("geoyolo/static_cloud", 2, [&](const sensor_msgs::PointCloud2ConstPtr& c) {
    EXPECT_EQ(c->header.frame_id, "map");
    cloud_points = static_cast<size_t>(c->width) * c->height;
  });

  auto rgb_pub = nh.advertise<sensor_msgs::Image>("camera/rgb/image_color", 2);
  auto depth_pub = nh.advertise<sensor_msgs::Image>("camera/depth/image", 2);
  // The renderer's intrinsics, latched, as the player sends them: the nodes
  // take them at start (here they agree with config/synthetic.yaml).
  auto info_pub = nh.advertise<sensor_msgs::CameraInfo>("camera/rgb/camera_info", 1, true);
  {
    const camera::Intrinsics k{};
    sensor_msgs::CameraInfo info;
    info.header.frame_id = "camera";
    info.width = static_cast<uint32_t>(k.width), info.height = static_cast<uint32_t>(k.height);
    info.distortion_model = "plumb_bob";
    info.D.assign(5, 0.0);
    info.K = {k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1};
    info.R = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    info.P = {k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1, 0};
    info_pub.publish(info);
  }
  io::Trajectory poses;
  nav_msgs::Path last_path;
  double acked = -1;
  std::string last_state;
  auto pose_sub = nh.subscribe<geometry_msgs::PoseStamped>("geoyolo/pose", 1000, [&](const geometry_msgs::PoseStampedConstPtr& p) {
    EXPECT_EQ(p->header.frame_id, "map");
    io::StampedPose s;
    s.stamp = p->header.stamp.toSec();
    s.pose.translation() = Eigen::Vector3d(p->pose.position.x, p->pose.position.y, p->pose.position.z);
    s.pose.linear() = Eigen::Quaterniond(p->pose.orientation.w, p->pose.orientation.x, p->pose.orientation.y,
                                         p->pose.orientation.z).normalized().toRotationMatrix();
    poses.push_back(s);
  });
  auto path_sub = nh.subscribe<nav_msgs::Path>("geoyolo/path", 10, [&](const nav_msgs::PathConstPtr& p) { last_path = *p; });
  auto ack_sub = nh.subscribe<std_msgs::Header>("geoyolo/tracked", 10, [&](const std_msgs::HeaderConstPtr& h) {
    acked = h->stamp.toSec();
    last_state = h->frame_id;
  });
  const ros::WallTime wait_until = ros::WallTime::now() + ros::WallDuration(30.0);
  while ((rgb_pub.getNumSubscribers() == 0 || depth_pub.getNumSubscribers() == 0 || pose_sub.getNumPublishers() == 0 ||
          ack_sub.getNumPublishers() == 0 || ((publish_masks || keyframe_masks) && masks_pub.getNumSubscribers() == 0) ||
          (keyframe_masks && kf_image_sub.getNumPublishers() == 0) ||
          (check_dense && (cloud_sub.getNumPublishers() == 0 || kf_sub.getNumPublishers() == 0)) ||
          (check_map_updates && (tracking_kf_sub.getNumPublishers() == 0 || replica_update_sub.getNumPublishers() == 0))) &&
         ros::WallTime::now() < wait_until) {
    ros::spinOnce();
    ros::WallDuration(0.05).sleep();
  }
  ASSERT_GT(rgb_pub.getNumSubscribers(), 0u) << "SLAM node did not subscribe";
  if (check_map_updates) {
    // Bad input first: a keyframe whose arrays disagree must be refused with
    // an error while local mapping goes on serving tracking's keyframes.
    auto bad_pub = nh.advertise<geoyolo_slam::Keyframe>("geoyolo/tracking/keyframe", 1);
    const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(10.0);
    while (bad_pub.getNumSubscribers() < 2 && ros::WallTime::now() < until) ros::WallDuration(0.05).sleep();
    geoyolo_slam::Keyframe bad;
    bad.header.frame_id = kOwnBadPacket;
    bad.id = 1;
    bad.pose.orientation.w = 1.0;
    bad.depths.assign(10, 1.0f);
    bad.keypoints.assign(40, 1.0f);
    bad.map_point_ids.assign(10, -1);
    bad.descriptors.assign(7, 0);  // 7 bytes for 10 keypoints
    bad_pub.publish(bad);
    ros::WallDuration(0.5).sleep();
    sent_keyframes.clear();  // the test's own message is no keyframe of tracking's
  }

  // live_rate_hz > 0: the live graph. Frames go out at that rate whatever
  // the SLAM does (rendered beforehand), never waiting for its answer: the
  // node drops what it cannot take, as with a camera.
  double live_rate_hz = 0, min_tracked_share = 1.0;
  pnh.param("live_rate_hz", live_rate_hz, 0.0);
  pnh.param("min_tracked_share", min_tracked_share, 1.0);
  const bool live = live_rate_hz > 0;
  synth::SceneContent content;
  synth::CameraMotion motion;
  synth::parseScenario(scenario, content, motion);
  const synth::SyntheticScene scene(content, motion, 1);
  std::vector<synth::RenderedView> views;
  if (live) {
    views.resize(static_cast<size_t>(frames));
    cv::parallel_for_(cv::Range(0, frames), [&](const cv::Range& r) {
      for (int i = r.start; i < r.end; ++i)
        views[static_cast<size_t>(i)] =
            synth::renderView(scene.boxesAt(i / 30.0), scene.cameraPose(i / 30.0), camera::Intrinsics{});
    });
  }
  io::Trajectory gt;
  std::set<double> image_stamps;
  const ros::WallTime play_start = ros::WallTime::now();
  for (int i = 0; i < frames; ++i) {
    const double t = i / 30.0;
    const ros::Time stamp(1700000000.0 + t);
    const synth::RenderedView v = live ? views[static_cast<size_t>(i)]
                                       : synth::renderView(scene.boxesAt(t), scene.cameraPose(t), camera::Intrinsics{});
    cv::Mat bgr, depth;
    synth::applySensorModel(v, synth::SensorModel{}, 1, static_cast<uint32_t>(i), bgr, depth);
    depth.setTo(std::numeric_limits<float>::quiet_NaN(), depth == 0);
    gt.push_back({stamp.toSec(), scene.cameraPose(t)});
    image_stamps.insert(stamp.toSec());
    if (publish_masks || keyframe_masks) {  // ground-truth masks, as the detection node would send them
      detection::Segmentation seg;
      seg.labels = v.labels;
      for (const auto& info : scene.instances()) {
        const cv::Mat m = v.labels == info.id;
        const int area = cv::countNonZero(m);
        if (!area) continue;
        detection::Instance in;
        in.id = info.id;
        in.class_id = info.coco_class_id;
        in.class_name = info.class_name;
        in.score = 1.0f;
        in.box = cv::boundingRect(m);
        in.area = static_cast<uint32_t>(area);
        in.group = info.group == "prior_dynamic" ? detection::ClassGroup::kPriorDynamic
                   : info.group == "movable"     ? detection::ClassGroup::kMovable
                                                 : detection::ClassGroup::kStatic;
        seg.instances.push_back(in);
      }
      std_msgs::Header h;
      h.stamp = stamp;
      h.frame_id = "camera";
      if (publish_masks) masks_pub.publish(ros_io::toMasksMsg(seg, h));
      recent_masks[stamp.toSec()] = std::move(seg);
      // Live, tracking may run seconds behind the frames sent: keep every frame's masks.
      while (!live && recent_masks.size() > 60) recent_masks.erase(recent_masks.begin());
    }
    if (live) {  // the frame's due time at the rate, spinning (keyframe images are answered) until then
      const ros::WallTime due = play_start + ros::WallDuration(i / live_rate_hz);
      do {  // at least once: a late frame still answers the keyframe images that came
        ros::spinOnce();
        ros::WallDuration(0.001).sleep();
      } while (ros::WallTime::now() < due);
    }
    if (i == kill_at) {
      // Hung first (SIGSTOP): alive but silent, so that a keyframe surely
      // waits unanswered whatever the machine's speed; killed once tracking
      // has reported the loss. (Killed at once, a loaded machine made no
      // keyframe before the respawn, and nothing was lost.)
      ros::spinOnce();
      answered_before_kill = answered_keyframes.empty() ? 0 : *answered_keyframes.rbegin();
      hung_pid = nodePid("/geoyolo_local_mapping");
      ASSERT_GT(hung_pid, 0) << "no pid for /geoyolo_local_mapping";
      ASSERT_EQ(::kill(hung_pid, SIGSTOP), 0);
      std::printf("local mapping (pid %d) stopped at frame %d, keyframe %lu answered last\n", hung_pid, i,
                  static_cast<unsigned long>(answered_before_kill));
    }
    if (hung_pid > 0 && (worst_level == diagnostic_msgs::DiagnosticStatus::ERROR || i + 1 == frames)) {
      ASSERT_EQ(::kill(hung_pid, SIGKILL), 0);
      std::printf("local mapping (pid %d) killed at frame %d, after %s\n", hung_pid, i,
                  worst_level == diagnostic_msgs::DiagnosticStatus::ERROR ? "the loss was reported" : "the last frame");
      hung_pid = -1;
    }
    if (i == stop_detection_at) {
      kf_image_sub.shutdown();
      std::printf("detection (this node) stopped at frame %d, after %zu keyframe images\n", i, keyframe_images);
    }
    if (i == kill_dense_at) {
      const int pid = nodePid("/geoyolo_dense_mapping");
      ASSERT_GT(pid, 0) << "no pid for /geoyolo_dense_mapping";
      ASSERT_EQ(::kill(pid, SIGKILL), 0);
      std::printf("dense mapping (pid %d) killed at frame %d, after %zu keyframes\n", pid, i, keyframe_stamps.size());
    }
    rgb_pub.publish(ros_io::toImageMsg(bgr, "bgr8", stamp, "camera"));
    depth_pub.publish(ros_io::toImageMsg(depth, "32FC1", stamp, "camera"));
    if (live) continue;
    const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(20.0);
    while (acked < stamp.toSec() - 1e-6 && ros::WallTime::now() < deadline) {
      ros::spinOnce();
      ros::WallDuration(0.001).sleep();
    }
    ASSERT_GE(acked, stamp.toSec() - 1e-6) << "no acknowledgement for frame " << i;
  }
  const ros::WallTime drain = ros::WallTime::now() + ros::WallDuration(check_dense ? 6.0 : 1.0);
  while (ros::WallTime::now() < drain && (!check_dense || cloud_points == 0 || ros::WallTime::now() < drain - ros::WallDuration(4.0))) {
    ros::spinOnce();
    ros::WallDuration(0.01).sleep();
  }
  EXPECT_EQ(last_state, "ok");
  if (live) {
    std::printf("ROS graph, live at %.0f Hz: %zu of %d frames tracked (bound %.0f %%)\n", live_rate_hz, poses.size(),
                frames, 100 * min_tracked_share);
    ASSERT_GE(poses.size(), static_cast<size_t>(min_tracked_share * frames)) << "frames not tracked";
  } else {
    ASSERT_GE(poses.size(), static_cast<size_t>(frames - 2)) << "frames not tracked";
  }
  for (const auto& p : poses) EXPECT_EQ(image_stamps.count(p.stamp), 1u) << "pose stamp " << p.stamp << " is no image stamp";
  ASSERT_FALSE(last_path.poses.empty());
  EXPECT_EQ(last_path.header.frame_id, "map");
  if (!live) EXPECT_NEAR(last_path.poses.back().header.stamp.toSec(), gt.back().stamp, 1e-6);
  const auto result = eval::evaluateTrajectory(gt, poses, {});
  std::printf("ROS graph, %s, %s, %d frames: ATE RMSE %.4f m (bound %.3f)\n", live ? "live" : "lockstep",
              scenario.c_str(), frames, result.ate.rmse, max_ate);
  EXPECT_LT(result.ate.rmse, max_ate);
  // "The run has ended" (~finish on the SLAM / tracking node): the outputs
  // of shutdown, written now, with every frame posed again against the final
  // map. Their trajectory is scored too (the figure the runner reports).
  std::string finish_node, finish_dir;
  if (pnh.getParam("finish_node", finish_node) && !finish_node.empty()) {
    const std::string finish_service = finish_node + "/finish";
    ASSERT_TRUE(nh.getParam(finish_node + "/output_dir", finish_dir)) << finish_node << " has no ~output_dir";
    double max_final_ate = max_ate;
    pnh.param("max_final_ate_m", max_final_ate, max_ate);
    std_srvs::Trigger finish;
    ASSERT_TRUE(ros::service::waitForService(finish_service, ros::Duration(5.0))) << finish_service;
    ASSERT_TRUE(ros::service::call(finish_service, finish));
    ASSERT_TRUE(finish.response.success) << finish.response.message;
    std::printf("finish: %s\n", finish.response.message.c_str());
    EXPECT_NE(finish.response.message.find(finish_dir), std::string::npos) << finish.response.message;
    const io::Trajectory final_traj = io::readTumTrajectory(finish_dir + "/trajectory.txt");
    // Every tracked frame is in it (the node may have taken a frame or two
    // whose pose had not reached this node before the drain ended).
    EXPECT_GE(final_traj.size(), poses.size());
    for (const auto& p : final_traj) {  // to the file's microseconds
      const auto near = image_stamps.lower_bound(p.stamp - 1e-5);
      EXPECT_TRUE(near != image_stamps.end() && *near < p.stamp + 1e-5) << "trajectory stamp " << p.stamp;
    }
    const auto final_result = eval::evaluateTrajectory(gt, final_traj, {});
    std::printf("ROS graph, %s, %s, %d frames: final trajectory (after ~finish) ATE RMSE %.4f m (bound %.3f), "
                "published poses %.4f m\n", live ? "live" : "lockstep", scenario.c_str(), frames,
                final_result.ate.rmse, max_final_ate, result.ate.rmse);
    EXPECT_LT(final_result.ate.rmse, max_final_ate);
    // Once only: a second call says the run has ended and writes nothing.
    const auto written = std::filesystem::last_write_time(finish_dir + "/trajectory.txt");
    ros::WallDuration(0.05).sleep();
    std_srvs::Trigger again;
    ASSERT_TRUE(ros::service::call(finish_service, again));
    EXPECT_FALSE(again.response.success);
    EXPECT_NE(again.response.message.find("already ended"), std::string::npos) << again.response.message;
    EXPECT_TRUE(std::filesystem::last_write_time(finish_dir + "/trajectory.txt") == written);
    if (!HasFailure()) std::filesystem::remove_all(finish_dir);  // kept to look at when the test fails
  }
  // A node with nowhere to write refuses ~finish (its run is not ended).
  std::string refusing_node;
  if (pnh.getParam("finish_refused_node", refusing_node) && !refusing_node.empty()) {
    std_srvs::Trigger finish;
    ASSERT_TRUE(ros::service::waitForService(refusing_node + "/finish", ros::Duration(5.0)));
    ASSERT_TRUE(ros::service::call(refusing_node + "/finish", finish));
    EXPECT_FALSE(finish.response.success);
    EXPECT_NE(finish.response.message.find("nothing to write"), std::string::npos) << finish.response.message;
    std::printf("finish refused: %s\n", finish.response.message.c_str());
  }
  // "Save the map now" on the SLAM / tracking node: a file that loads, with
  // the keyframes the graph made.
  std::string save_map_service;
  if (pnh.getParam("save_map_service", save_map_service) && !save_map_service.empty()) {
    const std::string path = std::filesystem::temp_directory_path() / ("geoyolo_ros_map_" + std::to_string(::getpid()) + ".gymap");
    geoyolo_slam::SaveMap save;
    save.request.path = path;
    ASSERT_TRUE(ros::service::waitForService(save_map_service, ros::Duration(5.0))) << save_map_service;
    ASSERT_TRUE(ros::service::call(save_map_service, save));
    ASSERT_TRUE(save.response.success) << save.response.message;
    std::printf("save_map: %s\n", save.response.message.c_str());
    const mapping::MapFile file = mapping::loadMapFile(path);
    EXPECT_EQ(file.bytes, save.response.bytes);
    EXPECT_GE(file.snapshot.keyframes.size(), 4u);
    EXPECT_EQ(file.snapshot.points.size(), save.response.points);
    EXPECT_GT(file.snapshot.points.size(), 500u);
    geoyolo_slam::SaveMap nowhere;
    nowhere.request.path = "/proc/no/such/dir/map.gymap";
    ASSERT_TRUE(ros::service::call(save_map_service, nowhere));
    EXPECT_FALSE(nowhere.response.success);
    EXPECT_NE(nowhere.response.message.find("/proc/no/such/dir"), std::string::npos) << nowhere.response.message;
    std::filesystem::remove(path);
  }
  if (check_map_updates) {
    std::printf("tracking sent %zu keyframes, local mapping answered %zu (%zu point states)\n", sent_keyframes.size(),
                answered_keyframes.size(), replica_points);
    EXPECT_GE(sent_keyframes.size(), 4u);
    if (kill_at < 0) EXPECT_EQ(answered_keyframes, sent_keyframes);
    EXPECT_GT(replica_points, 1000u);
  }
  if (stop_detection_at >= 0) {
    const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(3.0);
    while (ros::WallTime::now() < until && detection_worst_level < diagnostic_msgs::DiagnosticStatus::ERROR) {
      ros::spinOnce();
      ros::WallDuration(0.05).sleep();
    }
    std::printf("detection feed health: worst level %d, last '%s'\n", detection_worst_level, detection_health.c_str());
    EXPECT_EQ(detection_worst_level, diagnostic_msgs::DiagnosticStatus::ERROR) << "the detection node's death was reported";
    EXPECT_NE(detection_health.find("gone; a subscriber left 1 time(s), 0 came back"), std::string::npos)
        << detection_health;
  }
  if (kill_at >= 0) {
    const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(3.0);
    while (ros::WallTime::now() < until && last_health.find("resynchronised") == std::string::npos) {
      ros::spinOnce();
      ros::WallDuration(0.05).sleep();
    }
    const uint64_t newest = answered_keyframes.empty() ? 0 : *answered_keyframes.rbegin();
    std::printf("after the kill: worst health level %d, last '%s'; newest keyframe answered %lu\n", worst_level,
                last_health.c_str(), static_cast<unsigned long>(newest));
    EXPECT_EQ(worst_level, diagnostic_msgs::DiagnosticStatus::ERROR) << "the loss was reported";
    EXPECT_NE(last_health.find("lost 1 time"), std::string::npos) << last_health;
    EXPECT_NE(last_health.find("resynchronised from tracking's map 1 time"), std::string::npos) << last_health;
    EXPECT_GT(newest, answered_before_kill + 1) << "the respawned node answered keyframes";
  }
  if (!check_dense) return;
  ASSERT_GE(keyframe_stamps.size(), 3u);
  if (keyframe_masks) {
    std::printf("keyframe images sent for segmentation: %zu\n", keyframe_images);
    EXPECT_GE(keyframe_images, keyframe_stamps.size());
  }
  for (double st : keyframe_stamps) EXPECT_EQ(image_stamps.count(st), 1u) << "keyframe stamp " << st;
  EXPECT_GE(updates, keyframe_stamps.size() - 1);
  // Motion states on the keyframe topic: the walking person moves, the
  // seated person does not (decided keyframes only).
  const auto& walking = states[synth::SyntheticScene::kWalkingPerson];
  const auto& seated = states[synth::SyntheticScene::kSeatedPerson];
  std::printf("keyframes %zu; walking person unknown/static/moving %d/%d/%d; seated person %d/%d/%d; cloud %zu points\n",
              keyframe_stamps.size(), walking[0], walking[1], walking[2], seated[0], seated[1], seated[2], cloud_points);
  EXPECT_GE(walking[2], 2);
  EXPECT_GE(walking[2], 4 * walking[1]);
  EXPECT_GE(seated[1], 2);
  EXPECT_GE(seated[1], (keyframe_masks ? 3 : 4) * seated[2]);
  EXPECT_GT(cloud_points, 10000u);

  // Saving mid-run (the operator's "save now"): the same files as at
  // shutdown, with the cloud the node publishes.
  std::string save_dir;
  if (!pnh.getParam("dense_output_dir", save_dir) || save_dir.empty()) return;
  std::filesystem::remove_all(save_dir);
  std_srvs::Trigger save;
  ASSERT_TRUE(ros::service::waitForService("geoyolo/dense_mapping/save", ros::Duration(5.0)));
  ASSERT_TRUE(ros::service::call("geoyolo/dense_mapping/save", save));
  EXPECT_TRUE(save.response.success) << save.response.message;
  std::printf("save: %s\n", save.response.message.c_str());
  if (kill_dense_at >= 0) {
    // "<points> points of <keyframes> keyframes saved to ...", from the respawned node.
    const size_t of = save.response.message.find(" points of ");
    ASSERT_NE(of, std::string::npos) << save.response.message;
    const size_t fused = std::stoul(save.response.message.substr(of + 11));
    EXPECT_EQ(fused, keyframe_stamps.size()) << "the respawned dense node lacks keyframes made before it started";
    std::printf("dense feed health: worst level %d, last '%s'\n", dense_worst_level, dense_health.c_str());
    EXPECT_EQ(dense_worst_level, diagnostic_msgs::DiagnosticStatus::ERROR) << "the dense node's death was reported";
    EXPECT_NE(dense_health.find("1 came back and were re-sent"), std::string::npos) << dense_health;
  }
  for (const char* f : {"static_cloud.ply", "static_cloud.pcd", "static_map.bt"})
    EXPECT_GT(std::filesystem::file_size(save_dir + "/" + f), 1000u) << f;
  std::ifstream ply(save_dir + "/static_cloud.ply");
  size_t vertices = 0;
  for (std::string l; std::getline(ply, l) && l != "end_header";)
    if (l.rfind("element vertex ", 0) == 0) vertices = std::stoul(l.substr(15));
  EXPECT_EQ(vertices, cloud_points) << "the saved cloud is the published one";
}

// The intrinsics a node starts with: a camera_info replaces the config's
// (each node calls resolveCamera when it starts); none in time, an
// uncalibrated one or ~camera_info_wait_s 0 keep the config's; one that
// cannot be a camera's is refused.
TEST(RosGraph, CameraInfoReplacesTheConfigsIntrinsics) {
  ros::NodeHandle nh;
  camera::CameraConfig config;
  config.fx = 525, config.fy = 525, config.cx = 319.5, config.cy = 239.5;
  const std::string ns = "/geoyolo_test_camera_info_" + std::to_string(::getpid());
  auto publishInfo = [&](const std::string& topic, double fx, double cx) {
    auto pub = nh.advertise<sensor_msgs::CameraInfo>(topic, 1, true);
    sensor_msgs::CameraInfo info;
    info.width = 640, info.height = 480;
    info.K = {fx, 0, cx, 0, fx, 250.0, 0, 0, 1};
    info.D.assign(5, 0.0);
    pub.publish(info);
    return pub;
  };
  const auto good = publishInfo(ns + "/good", 600.0, 330.0);
  const camera::CameraConfig got = ros_io::resolveCamera(nh, ns + "/good", config, 10.0, "test");
  EXPECT_EQ(got.fx, 600.0);
  EXPECT_EQ(got.fy, 600.0);
  EXPECT_EQ(got.cx, 330.0);
  EXPECT_EQ(got.cy, 250.0);
  const ros::WallTime t0 = ros::WallTime::now();
  const camera::CameraConfig none = ros_io::resolveCamera(nh, ns + "/nobody", config, 0.5, "test");
  EXPECT_EQ(none.fx, 525.0);
  EXPECT_GE((ros::WallTime::now() - t0).toSec(), 0.45) << "it waited for one";
  EXPECT_EQ(ros_io::resolveCamera(nh, ns + "/good", config, 0.0, "test").fx, 525.0) << "wait 0: not read";
  const auto uncalibrated = publishInfo(ns + "/uncalibrated", 0.0, 0.0);
  EXPECT_EQ(ros_io::resolveCamera(nh, ns + "/uncalibrated", config, 10.0, "test").fx, 525.0);
  const auto bad = publishInfo(ns + "/bad", 600.0, 99999.0);
  EXPECT_THROW(ros_io::resolveCamera(nh, ns + "/bad", config, 10.0, "test"), Error);
}

// Bad input at start: a node without its configuration ends with exit code
// 1 and says which parameter is missing.
TEST(RosGraph, NodesWithoutConfigurationSayWhyAndExit) {
  const std::string dir = std::filesystem::canonical("/proc/self/exe").parent_path().string();
  for (const char* node : {"local_mapping_node", "slam_node", "dense_mapping_node"}) {
    // One file per test process: several rostests run this test at once.
    const std::string log =
        "/tmp/geoyolo_bad_config_" + std::string(node) + "_" + std::to_string(::getpid()) + ".log";
    const std::string cmd = "timeout 30 " + dir + "/" + node + " __name:=bad_" + node + " > " + log + " 2>&1";
    const int status = std::system(cmd.c_str());
    ASSERT_TRUE(WIFEXITED(status)) << node;
    EXPECT_EQ(WEXITSTATUS(status), 1) << node;
    std::ifstream in(log);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("parameter ~config"), std::string::npos) << node << " printed: " << text;
    std::remove(log.c_str());
  }
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_ros_graph");
  return RUN_ALL_TESTS();
}
