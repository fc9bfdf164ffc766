// SPDX-License-Identifier: GPL-3.0-or-later
// player_node: plays a TUM/Bonn folder or a TUM-layout bag as camera topics,
// in real time or in lockstep with the SLAM (next frame only once the last
// one is acknowledged on /geoyolo/tracked), and reports /geoyolo/run_state.
#include <diagnostic_msgs/DiagnosticArray.h>
#include <geoyolo_slam/RunState.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/Header.h>

#include <atomic>
#include <boost/make_shared.hpp>
#include <filesystem>
#include <map>
#include <memory>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/frame_source.h"
#include "geoyolo_slam/ros/bag_frame_source.h"
#include "geoyolo_slam/ros/sensor_conversions.h"
#include "geoyolo_slam/ros/node_main.h"
#include "geoyolo_slam/system/slam_config.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "geoyolo_player");
  geoyolo::ros_io::shutDownOnTermAndHup();
  ros::NodeHandle nh, pnh("~");
  std::string dataset, config_path, frame_id;
  bool lockstep = true, shutdown_on_complete = true;
  double rate = 1.0, ack_timeout_s = 10.0, wait_subscribers_s = 10.0;
  int max_frames = -1;
  pnh.param<std::string>("dataset", dataset, "");
  pnh.param<std::string>("config", config_path, "");
  pnh.param<std::string>("frame_id", frame_id, "camera");
  pnh.param("lockstep", lockstep, true);
  pnh.param("rate", rate, 1.0);
  pnh.param("ack_timeout_s", ack_timeout_s, 10.0);
  pnh.param("wait_for_subscribers_s", wait_subscribers_s, 30.0);
  pnh.param("max_frames", max_frames, -1);
  pnh.param("shutdown_on_complete", shutdown_on_complete, true);
  bool wait_for_detection = false;
  pnh.param("wait_for_detection", wait_for_detection, false);
  // Real time: decode the whole recording before playing it, as a camera
  // delivers raw frames. Decoding JPEG / PNG while playing took half a core
  // of this 2-core machine beside the SLAM (Bonn frames, 30 Hz).
  bool preload = true;
  int preload_max_mb = 4096;
  pnh.param("preload", preload, true);
  pnh.param("preload_max_mb", preload_max_mb, 4096);

  auto rgb_pub = nh.advertise<sensor_msgs::Image>("camera/rgb/image_color", 2);
  auto depth_pub = nh.advertise<sensor_msgs::Image>("camera/depth/image", 2);
  // Latched: the nodes read the intrinsics from it when they start, before
  // the first frame (ros_io::resolveCamera).
  auto info_pub = nh.advertise<sensor_msgs::CameraInfo>("camera/rgb/camera_info", 2, true);
  auto state_pub = nh.advertise<geoyolo_slam::RunState>("geoyolo/run_state", 10, true);
  std::atomic<double> acked{-1.0};
  // The detection node is up once the masks topic is advertised (behind a
  // link relay, its own topic: the relay advertises with the first masks).
  std::string detection_topic;
  pnh.param<std::string>("detection_topic", detection_topic, "geoyolo/masks");
  const std::string masks_topic = ros::names::resolve(detection_topic);
  auto detectionUp = [&] {
    ros::master::V_TopicInfo topics;
    if (!ros::master::getTopics(topics)) return false;
    for (const auto& t : topics) {
      if (t.name == masks_topic) return true;
    }
    return false;
  };
  // The graph's health on /diagnostics (the tracking node reports local
  // mapping there): what went wrong during the run goes into run_state.
  std::map<std::string, std::pair<bool, std::string>> health;  // status -> (ever not OK, latest message)
  auto diag_sub = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 20, [&](const diagnostic_msgs::DiagnosticArrayConstPtr& d) {
        for (const auto& st : d->status) {
          if (st.hardware_id != "geoyolo") continue;
          auto& h = health[st.name];
          h.first = h.first || st.level != diagnostic_msgs::DiagnosticStatus::OK;
          h.second = st.message;
        }
      });
  auto healthText = [&] {
    std::string text;
    for (const auto& [name, h] : health) {
      if (h.first) text += (text.empty() ? "" : "; ") + name + ": " + h.second;
    }
    return text;
  };
  auto ack_sub = nh.subscribe<std_msgs::Header>("geoyolo/tracked", 10,
                                                [&](const std_msgs::HeaderConstPtr& h) { acked = h->stamp.toSec(); });
  geoyolo_slam::RunState state;
  state.dataset = dataset;
  auto report = [&](uint8_t s, uint32_t done, uint32_t total, const std::string& msg) {
    state.header.stamp = ros::Time::now();
    state.state = s;
    state.frames_done = done;
    state.frames_total = total;
    state.message = msg;
    state_pub.publish(state);
  };
  try {
    if (dataset.empty()) throw geoyolo::Error("parameter ~dataset (TUM/Bonn folder or .bag) is not set");
    if (config_path.empty()) throw geoyolo::Error("parameter ~config (camera YAML) is not set");
    if (!(rate > 0)) throw geoyolo::Error("parameter ~rate must be positive");
    auto config = geoyolo::system::loadSlamConfig(config_path);
    const auto source = geoyolo::ros_io::openFrameSource(dataset, config.camera);
    // A bag's own camera_info describes its images: it is what the nodes get.
    if (const geoyolo::camera::RecordedCamera* recorded = source->recordedCamera()) {
      const std::string warning = geoyolo::camera::adoptRecordedCamera(config.camera, *recorded);
      if (!warning.empty()) ROS_WARN("geoyolo player: %s", warning.c_str());
    }
    info_pub.publish(geoyolo::ros_io::cameraInfoMsg(config.camera, ros::Time::now(), frame_id));
    const size_t total = max_frames >= 0 ? std::min(source->size(), static_cast<size_t>(max_frames)) : source->size();
    struct Prepared {
      double stamp = 0;
      sensor_msgs::ImagePtr rgb, depth;
    };
    auto prepare = [&](size_t i) {
      const geoyolo::io::RgbdFrame f = source->load(i);
      const ros::Time stamp(f.stamp);
      cv::Mat depth = f.depth_m.clone();
      depth.setTo(std::numeric_limits<float>::quiet_NaN(), f.depth_m == 0);
      Prepared p;
      p.stamp = f.stamp;
      p.rgb = boost::make_shared<sensor_msgs::Image>(geoyolo::ros_io::toImageMsg(f.bgr, "bgr8", stamp, frame_id));
      p.depth = boost::make_shared<sensor_msgs::Image>(geoyolo::ros_io::toImageMsg(depth, "32FC1", stamp, frame_id));
      return p;
    };
    std::vector<Prepared> preloaded;
    if (preload && !lockstep && total > 0) {
      const ros::WallTime t0 = ros::WallTime::now();
      Prepared first = prepare(0);
      const double mb = static_cast<double>(first.rgb->data.size() + first.depth->data.size()) * total / 1e6;
      if (mb <= preload_max_mb) {
        preloaded.reserve(total);
        preloaded.push_back(std::move(first));
        for (size_t i = 1; i < total && ros::ok(); ++i) preloaded.push_back(prepare(i));
        ROS_INFO("geoyolo player: %zu frames decoded before playing (%.0f MB, %.1f s)", preloaded.size(), mb,
                 (ros::WallTime::now() - t0).toSec());
      } else {
        ROS_WARN("geoyolo player: %zu frames would take %.0f MB, over ~preload_max_mb (%d): decoding while playing, "
                 "beside the SLAM", total, mb, preload_max_mb);
      }
    }
    // Give the SLAM time to subscribe so that the first frames are not lost.
    const ros::WallTime wait_until = ros::WallTime::now() + ros::WallDuration(wait_subscribers_s);
    const uint32_t rgb_subscribers = wait_for_detection ? 2 : 1;  // the SLAM, and the detection node
    while (ros::ok() && (rgb_pub.getNumSubscribers() < rgb_subscribers || depth_pub.getNumSubscribers() == 0 ||
                         (lockstep && ack_sub.getNumPublishers() == 0) ||
                         (wait_for_detection && !detectionUp())) &&
           ros::WallTime::now() < wait_until) {
      ros::WallDuration(0.05).sleep();
    }
    ROS_INFO("geoyolo player: %zu frames from %s (%s)", total, dataset.c_str(), lockstep ? "lockstep" : "real time");
    report(geoyolo_slam::RunState::STARTED, 0, static_cast<uint32_t>(total), "");
    const ros::WallTime start = ros::WallTime::now();
    const double first_stamp = total ? (preloaded.empty() ? source->load(0).stamp : preloaded[0].stamp) : 0.0;
    size_t timeouts = 0;
    for (size_t i = 0; i < total && ros::ok(); ++i) {
      Prepared next;
      if (i < preloaded.size()) {
        next = std::move(preloaded[i]);  // published once: its memory goes with it
      } else {
        next = prepare(i);
      }
      if (!lockstep) {  // real time: keep the dataset's frame timing
        const ros::WallTime due = start + ros::WallDuration((next.stamp - first_stamp) / rate);
        const ros::WallDuration left = due - ros::WallTime::now();
        if (left.toSec() > 0) left.sleep();
      }
      const ros::Time stamp(next.stamp);
      rgb_pub.publish(next.rgb);
      depth_pub.publish(next.depth);
      info_pub.publish(geoyolo::ros_io::cameraInfoMsg(config.camera, stamp, frame_id));
      next = Prepared{};
      if (lockstep) {
        const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(ack_timeout_s);
        while (ros::ok() && acked.load() < stamp.toSec() - 1e-6 && ros::WallTime::now() < deadline) {
          ros::spinOnce();
          ros::WallDuration(0.001).sleep();
        }
        if (acked.load() < stamp.toSec() - 1e-6 && ++timeouts <= 5) {
          ROS_WARN("geoyolo player: no acknowledgement for frame %zu within %.1f s", i, ack_timeout_s);
        }
      } else {
        ros::spinOnce();
      }
      if ((i + 1) % 30 == 0 || i + 1 == total) {
        report(geoyolo_slam::RunState::PROGRESS, static_cast<uint32_t>(i + 1), static_cast<uint32_t>(total), healthText());
      }
    }
    // The last health reports (the tracking node sends one a second).
    const double health_wait_s = diag_sub.getNumPublishers() > 0 ? 1.2 : 0.0;
    for (const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(health_wait_s); ros::WallTime::now() < until;) {
      ros::spinOnce();
      ros::WallDuration(0.02).sleep();
    }
    const std::string problems = healthText();
    report(geoyolo_slam::RunState::COMPLETED, static_cast<uint32_t>(total), static_cast<uint32_t>(total), problems);
    if (problems.empty()) {
      ROS_INFO("geoyolo player: completed %zu frames", total);
    } else {
      ROS_WARN("geoyolo player: completed %zu frames; %s", total, problems.c_str());
    }
    ros::WallDuration(0.5).sleep();  // let the last messages go out
  } catch (const std::exception& e) {
    ROS_FATAL("geoyolo player: %s", e.what());
    report(geoyolo_slam::RunState::FAILED, 0, 0, e.what());
    ros::WallDuration(0.3).sleep();
    return 1;
  }
  if (shutdown_on_complete) ros::shutdown();
  return 0;
}
