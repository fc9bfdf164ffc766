// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/mapping_ros.h"

#include <geoyolo_slam/GetMapSnapshot.h>
#include <geoyolo_slam/MapUpdate.h>
#include <sensor_msgs/PointCloud2.h>

#include <filesystem>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/atomic_file.h"
#include "geoyolo_slam/ros/camera_info.h"
#include "geoyolo_slam/ros/keyframe_msg.h"
#include "geoyolo_slam/ros/loop_msgs.h"

namespace geoyolo::ros_io {

MappingRos::MappingRos(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {
  std::string config_path;
  if (!pnh_.getParam("config", config_path)) throw Error("parameter ~config (camera/SLAM YAML) is not set");
  config_ = system::loadSlamConfig(config_path);
  config_.camera = resolveCamera(nh_, "camera/rgb/camera_info", config_.camera, cameraInfoWait(pnh_), "local mapping");
  pnh_.param<std::string>("map_frame", map_frame_, "map");
  pnh_.param<std::string>("output_dir", output_dir_, "");
  // Checked now, not after the last frame: a run must not end with nowhere to write.
  if (!output_dir_.empty()) io::ensureWritableDirectory(output_dir_);
  pnh_.param("map_points_period_s", map_points_period_s_, 1.0);
  camera_ = std::make_unique<camera::PinholeCamera>(config_.camera);
  server_ = std::make_unique<mapping::MappingServer>(*camera_, config_.orb, config_.mapping, &timing_);
  if (!config_.vocabulary.empty() && config_.loop.enabled) {
    server_->enableLoopDetection(std::make_shared<const place::Vocabulary>(place::Vocabulary::load(config_.vocabulary)),
                                 config_.loop);
  } else if (!config_.vocabulary_note.empty()) {
    ROS_WARN("geoyolo local mapping: no loop detection: %s", config_.vocabulary_note.c_str());
  }
  loop_pub_ = nh_.advertise<geoyolo_slam::LoopEvent>("geoyolo/loops", 10, true);
  loop_marker_pub_ = nh_.advertise<visualization_msgs::Marker>("geoyolo/loop_markers", 1, true);
  update_pub_ = nh_.advertise<geoyolo_slam::MapUpdate>("geoyolo/map_update", 100);
  points_pub_ = nh_.advertise<sensor_msgs::PointCloud2>("geoyolo/map_points", 1, true);
  // Keyframes are never dropped: a lost one would leave the replicas apart.
  keyframe_sub_ = nh_.subscribe("geoyolo/tracking/keyframe", 1000, &MappingRos::onKeyframe, this,
                                ros::TransportHints().tcpNoDelay());
  ROS_INFO("geoyolo: local mapping ready (%s), keyframes from %s", config_path.c_str(),
           keyframe_sub_.getTopic().c_str());
}

MappingRos::~MappingRos() {
  try {
    writeOutputs();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo local mapping: could not write outputs: %s\n", e.what());
  }
}

bool MappingRos::resynchronise(const std::string& reason) {
  const std::string service = ros::names::resolve("geoyolo/tracking/map_snapshot");
  geoyolo_slam::GetMapSnapshot call;
  call.request.reason = reason;
  const ros::WallTime t0 = ros::WallTime::now();
  if (!ros::service::waitForService(service, ros::Duration(2.0)) || !ros::service::call(service, call)) {
    ROS_ERROR_THROTTLE(5.0, "geoyolo local mapping: %s, and the tracking node does not answer on %s: keyframes are "
                       "refused until it does", reason.c_str(), service.c_str());
    return false;
  }
  try {
    ScopedTimer t(&timing_, "mapping.load_snapshot");
    server_->load(snapshotFromMsg(call.response.snapshot));
  } catch (const std::exception& e) {
    ROS_ERROR("geoyolo local mapping: tracking's map could not be loaded: %s", e.what());
    return false;
  }
  snapshot_newest_ = server_->lastKeyFrame();
  ROS_WARN("geoyolo local mapping: %s: loaded tracking's map (%zu keyframes, %zu points, %.1f MB) in %.0f ms; "
           "answering from keyframe %lu on", reason.c_str(), call.response.snapshot.keyframes.size(),
           call.response.snapshot.sync_point_ids.size(),
           ros::serialization::serializationLength(call.response.snapshot) / 1e6,
           (ros::WallTime::now() - t0).toSec() * 1e3, static_cast<unsigned long>(snapshot_newest_ + 1));
  return true;
}

void MappingRos::onKeyframe(const geoyolo_slam::KeyframeConstPtr& msg) {
  std::lock_guard<std::mutex> guard(mutex_);
  mapping::MapUpdatePacket update;
  try {
    const mapping::KeyFramePacket packet = packetFromMsg(*msg);
    if (packet.id <= snapshot_newest_) {
      ++skipped_;  // already in the map loaded from tracking
      return;
    }
    if (!server_->follows(packet.id)) {
      const std::string why = "keyframe " + std::to_string(packet.id) + " after " +
                              (server_->lastKeyFrame() ? "keyframe " + std::to_string(server_->lastKeyFrame())
                                                       : std::string("none (started mid-run)"));
      if (!resynchronise(why)) throw Error(why + ", and no map from tracking");
      if (packet.id <= snapshot_newest_) {
        ++skipped_;
        return;
      }
    }
    ScopedTimer t(&timing_, "mapping.keyframe_message");
    update = server_->process(packet);
  } catch (const std::exception& e) {
    if (++refused_ <= 5) ROS_ERROR("geoyolo local mapping: keyframe %lu refused: %s", static_cast<unsigned long>(msg->id), e.what());
    return;
  }
  std_msgs::Header header;
  header.stamp = msg->header.stamp;
  header.frame_id = map_frame_;
  geoyolo_slam::MapUpdate out = toMapUpdateMsg(update, header);
  {
    map::Map& map = server_->map();
    std::lock_guard<std::mutex> lock(map.mutex());
    addRemovedAndNewestPoints(map, map.keyframeById(update.keyframe_id).get(), out);
  }
  update_pub_.publish(out);
  for (const mapping::LoopEvent& loop : server_->takeLoops()) {
    {
      std::lock_guard<std::mutex> lock(server_->map().mutex());
      loops_.push_back(toLoopMsg(loop, server_->map(), map_frame_, config_.loop.correct));
    }
    ROS_INFO("geoyolo local mapping: loop: keyframe %lu sees keyframe %lu (%d inliers, %.3f m)%s; map update %.1f MB",
             static_cast<unsigned long>(loop.keyframe_id), static_cast<unsigned long>(loop.candidate_id),
             loop.inliers, loop.correctionMetres(), config_.loop.correct ? ", corrected" : "",
             ros::serialization::serializationLength(out) / 1e6);
    loop_pub_.publish(loops_.back());
    loop_marker_pub_.publish(loopMarker(loops_, map_frame_));
  }
  if (points_pub_.getNumSubscribers() > 0 && (header.stamp - last_points_pub_).toSec() >= map_points_period_s_) {
    sensor_msgs::PointCloud2 cloud;
    {
      std::lock_guard<std::mutex> lock(server_->map().mutex());
      cloud = mapPointsCloud(server_->map(), header);
    }
    points_pub_.publish(cloud);
    last_points_pub_ = header.stamp;
  }
}

void MappingRos::writeOutputs() {
  if (outputs_written_) return;
  outputs_written_ = true;
  if (output_dir_.empty()) return;
  std::lock_guard<std::mutex> guard(mutex_);
  server_->waitForGlobalBa();  // its timing row
  io::ensureDirectory(output_dir_);
  const std::string path = (std::filesystem::path(output_dir_) / "mapping_timing.csv").string();
  io::writeFileAtomically(path, timing_.csv());
  std::fprintf(stderr, "geoyolo local mapping: %zu keyframes processed (%zu refused; %zu loads of tracking's map, %zu "
               "keyframes already in them skipped); %s written\n", server_->keyframes(), refused_, server_->loads(),
               skipped_, path.c_str());
}

}  // namespace geoyolo::ros_io
