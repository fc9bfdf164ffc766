// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/dense_ros.h"

#include <octomap/OcTree.h>
#include <sensor_msgs/PointCloud2.h>
#include <visualization_msgs/Marker.h>

#include <fstream>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/dense/dense_config.h"
#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/ros/camera_info.h"
#include "geoyolo_slam/ros/keyframe_msg.h"
#include "geoyolo_slam/ros/map_msgs.h"

namespace geoyolo::ros_io {

DenseRos::DenseRos(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {
  std::string config_path;
  if (!pnh_.getParam("config", config_path)) throw Error("parameter ~config (camera + dense YAML) is not set");
  const camera::CameraConfig camera = resolveCamera(nh_, "camera/rgb/camera_info", io::loadCameraConfig(config_path),
                                                cameraInfoWait(pnh_), "dense");
  mapper_ = std::make_unique<dense::DenseMapper>(dense::intrinsicsOf(camera), dense::loadDenseParams(config_path));
  pnh_.param<std::string>("map_frame", map_frame_, "map");
  pnh_.param<std::string>("output_dir", output_dir_, "");
  // ~load_map / ~save_map: the tracking node's map file; the static cloud
  // lives beside it (dense::staticCloudBeside).
  std::string load_map;
  pnh_.param<std::string>("load_map", load_map, "");
  pnh_.param<std::string>("save_map", save_map_, "");
  if (!load_map.empty()) {
    const std::string cloud = dense::staticCloudBeside(load_map);
    if (std::ifstream(cloud).good()) {
      const size_t n = mapper_->loadStaticCloud(*dense::loadCloud(cloud));  // a bad file throws: the node does not start
      ROS_INFO("geoyolo dense: %zu points of the static cloud saved with the map (%s)", n, cloud.c_str());
      dirty_ = true;  // published at the first tick
    } else {
      ROS_WARN("geoyolo dense: no static cloud beside the map (%s): the dense map starts empty", cloud.c_str());
    }
  }
  double period = 2.0;
  pnh_.param("publish_period_s", period, 2.0);
  if (!(period > 0)) throw Error("~publish_period_s must be positive");
  cloud_pub_ = nh_.advertise<sensor_msgs::PointCloud2>("geoyolo/static_cloud", 1, true);
  voxels_pub_ = nh_.advertise<visualization_msgs::Marker>("geoyolo/occupied_voxels", 1, true);
  keyframe_sub_ = nh_.subscribe("geoyolo/keyframe", 100, &DenseRos::onKeyframe, this);
  update_sub_ = nh_.subscribe("geoyolo/map_update", 20, &DenseRos::onMapUpdate, this);
  timer_ = nh_.createTimer(ros::Duration(period), &DenseRos::onTimer, this);
  ros::AdvertiseServiceOptions save = ros::AdvertiseServiceOptions::create<std_srvs::Trigger>(
      "geoyolo/dense_mapping/save", [this](std_srvs::Trigger::Request& q, std_srvs::Trigger::Response& r) {
        return onSave(q, r);
      }, ros::VoidConstPtr(), &save_queue_);
  save_srv_ = nh_.advertiseService(save);
  save_spinner_ = std::make_unique<ros::AsyncSpinner>(1, &save_queue_);
  save_spinner_->start();
}

bool DenseRos::onSave(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (output_dir_.empty()) {
    res.success = false;
    res.message = "~output_dir is not set: nowhere to save";
    return true;
  }
  try {
    mapper_->save(output_dir_);
    res.success = true;
    res.message = std::to_string(mapper_->cloud()->size()) + " points of " + std::to_string(mapper_->keyframes()) +
                  " keyframes saved to " + output_dir_ + " (static_cloud.ply, static_cloud.pcd, static_map.bt)";
    ROS_INFO("geoyolo dense: %s", res.message.c_str());
  } catch (const std::exception& e) {
    res.success = false;  // the map in memory is untouched
    res.message = e.what();
    ROS_WARN("geoyolo dense: save failed: %s", e.what());
  }
  return true;
}

DenseRos::~DenseRos() {
  try {
    writeOutputs();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo dense: could not write outputs: %s\n", e.what());
  }
}

void DenseRos::onKeyframe(const geoyolo_slam::DenseKeyframeConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++received_;
  dense::DenseKeyFrameInput in;
  try {
    in.id = msg->id;
    in.stamp = msg->header.stamp.toSec();
    in.T_wc = fromPoseMsg(msg->pose);
    KeyframeImages images = keyframeImagesOf(*msg);
    in.bgr = std::move(images.bgr);
    in.depth_m = std::move(images.depth_m);
    in.labels = std::move(images.labels);
    in.objects = objectsFromMsg(msg->objects);
  } catch (const std::exception& e) {
    ++rejected_;
    ROS_WARN("geoyolo dense: keyframe %lu ignored: %s", static_cast<unsigned long>(msg->id), e.what());
    return;
  }
  const dense::KeyFrameReport rep = mapper_->addKeyFrame(in);
  if (!rep.accepted) {
    ++rejected_;
    ROS_WARN("geoyolo dense: %s", rep.message.c_str());
    return;
  }
  dirty_ = true;
  ROS_DEBUG("geoyolo dense: keyframe %lu: %zu removed px (%zu warped, %zu interpolated), %zu points, %.1f + %.1f ms",
            static_cast<unsigned long>(msg->id), rep.removed_pixels, rep.warped, rep.interpolated, rep.points,
            rep.restore_ms, rep.fuse_ms);
}

void DenseRos::onMapUpdate(const geoyolo_slam::MapUpdateConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  try {
    const dense::PoseUpdateReport rep = mapper_->updatePoses(posesFromMapUpdate(*msg));
    // Keyframes the mapper has not received yet are normal (the update can
    // overtake its keyframe); only report them in debug output.
    if (!rep.unknown_ids.empty())
      ROS_DEBUG("geoyolo dense: map update names %zu unknown keyframes", rep.unknown_ids.size());
    dirty_ |= rep.updated > 0;
  } catch (const std::exception& e) {
    ROS_WARN_THROTTLE(5.0, "geoyolo dense: map update ignored: %s", e.what());
  }
}

void DenseRos::onTimer(const ros::TimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!dirty_) return;
  dirty_ = false;
  if (cloud_pub_.getNumSubscribers() > 0) cloud_pub_.publish(cloudToMsg(*mapper_->cloud(), map_frame_, ros::Time::now()));
  if (voxels_pub_.getNumSubscribers() > 0) {
    const octomap::OcTree* tree = mapper_->octree();
    if (tree) voxels_pub_.publish(occupiedVoxelsMarker(*tree, map_frame_, ros::Time::now()));
  }
}

void DenseRos::writeOutputs() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (outputs_written_ || !mapper_) return;
  outputs_written_ = true;
  if (!save_map_.empty()) {
    const std::string cloud = dense::staticCloudBeside(save_map_);
    dense::saveCloud(*mapper_->cloud(), cloud);
    std::fprintf(stderr, "geoyolo dense: the static cloud saved beside the map: %s\n", cloud.c_str());
  }
  if (output_dir_.empty()) return;
  mapper_->save(output_dir_);
  std::fprintf(stderr, "geoyolo dense: %zu keyframes received (%zu rejected), %zu points saved to %s\n", received_,
               rejected_, mapper_->cloud()->size(), output_dir_.c_str());
}

}  // namespace geoyolo::ros_io
