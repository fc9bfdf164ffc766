// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/map_viewer_ros.h"

#include <nav_msgs/Path.h>
#include <octomap/OcTree.h>

#include <chrono>
#include <filesystem>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/io/trajectory_io.h"
#include "geoyolo_slam/ros/keyframe_msg.h"
#include "geoyolo_slam/ros/map_msgs.h"

namespace geoyolo::ros_io {

namespace fs = std::filesystem;

MapViewerRos::MapViewerRos(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {
  pnh_.param<std::string>("map_frame", map_frame_, "map");
  pnh_.param<std::string>("camera_frame", camera_frame_, "camera");
  std::string dir;
  pnh_.param<std::string>("dir", dir, "");
  if (!dir.empty()) {
    if (!fs::is_directory(dir)) throw Error("~dir " + dir + " is not a folder");
    cloud_path_ = (fs::path(dir) / "static_cloud.ply").string();
    if (!fs::exists(cloud_path_) && fs::exists(fs::path(dir) / "static_cloud.pcd"))
      cloud_path_ = (fs::path(dir) / "static_cloud.pcd").string();
    octomap_path_ = (fs::path(dir) / "static_map.bt").string();
    trajectory_path_ = (fs::path(dir) / "trajectory.txt").string();
  }
  std::string s;
  if (pnh_.getParam("cloud", s) && !s.empty()) cloud_path_ = s;
  if (pnh_.getParam("octomap", s) && !s.empty()) octomap_path_ = s, octomap_required_ = true;
  if (pnh_.getParam("trajectory", s) && !s.empty()) trajectory_path_ = s, trajectory_required_ = true;
  if (cloud_path_.empty()) throw Error("set ~dir (a run's output folder) or ~cloud (a .ply / .pcd file)");
  cloud_pub_ = nh_.advertise<sensor_msgs::PointCloud2>("geoyolo/static_cloud", 1, true);
  voxels_pub_ = nh_.advertise<visualization_msgs::Marker>("geoyolo/occupied_voxels", 1, true);
  path_pub_ = nh_.advertise<nav_msgs::Path>("geoyolo/path", 1, true);
  load();
  reload_srv_ = nh_.advertiseService("geoyolo/map_viewer/reload", &MapViewerRos::onReload, this);
}

void MapViewerRos::load() {
  const auto t0 = std::chrono::steady_clock::now();
  const dense::Cloud::Ptr cloud = dense::loadCloud(cloud_path_);
  const ros::Time now = ros::Time::now();
  cloud_pub_.publish(cloudToMsg(*cloud, map_frame_, now));
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  ROS_INFO("geoyolo map viewer: %s: %zu points (%.0f ms to load and publish)", cloud_path_.c_str(), cloud->size(), ms);

  if (!octomap_path_.empty() && (octomap_required_ || fs::exists(octomap_path_))) {
    octomap::OcTree tree(0.05);  // the file carries its own resolution
    if (!fs::is_regular_file(octomap_path_) || !tree.readBinary(octomap_path_))
      throw Error("cannot read " + octomap_path_ + ": not a binary OctoMap (.bt)");
    const visualization_msgs::Marker m = occupiedVoxelsMarker(tree, map_frame_, now);
    voxels_pub_.publish(m);
    ROS_INFO("geoyolo map viewer: %s: %zu occupied voxels of %.3f m", octomap_path_.c_str(), m.points.size(),
             tree.getResolution());
  }
  if (!trajectory_path_.empty() && (trajectory_required_ || fs::exists(trajectory_path_))) {
    const io::Trajectory traj = io::readTumTrajectory(trajectory_path_);
    nav_msgs::Path path;
    path.header.stamp = now;
    path.header.frame_id = map_frame_;
    for (const io::StampedPose& p : traj) {
      geometry_msgs::PoseStamped ps;
      ps.header.stamp = ros::Time(p.stamp);
      ps.header.frame_id = map_frame_;
      ps.pose = toPoseMsg(p.pose);
      path.poses.push_back(ps);
    }
    path_pub_.publish(path);
    if (!traj.empty()) {  // the camera where the run ended: rviz's frames exist, its TF display shows it
      geometry_msgs::TransformStamped t;
      t.header.stamp = now;
      t.header.frame_id = map_frame_;
      t.child_frame_id = camera_frame_;
      const geometry_msgs::Pose p = toPoseMsg(traj.back().pose);
      t.transform.translation.x = p.position.x, t.transform.translation.y = p.position.y;
      t.transform.translation.z = p.position.z;
      t.transform.rotation = p.orientation;
      tf_broadcaster_.sendTransform(t);
    }
    ROS_INFO("geoyolo map viewer: %s: %zu poses", trajectory_path_.c_str(), traj.size());
  }
}

bool MapViewerRos::onReload(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  try {
    load();
    res.success = true;
    res.message = "reloaded " + cloud_path_;
  } catch (const std::exception& e) {
    res.success = false;  // what was published before stays latched
    res.message = e.what();
    ROS_WARN("geoyolo map viewer: reload failed: %s", e.what());
  }
  return true;
}

}  // namespace geoyolo::ros_io
