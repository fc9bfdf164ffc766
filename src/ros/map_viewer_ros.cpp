// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/map_viewer_ros.h"

#include <nav_msgs/Path.h>
#include <octomap/OcTree.h>
#include <std_msgs/String.h>

#include <chrono>
#include <filesystem>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/io/cloud_lod.h"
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
  pnh_.param("large_cloud_mb", large_cloud_mb_, 256.0);
  pnh_.param("preview_points", preview_points_, 200'000);
  pnh_.param("max_display_points", max_display_points_, 4'000'000);
  if (!(large_cloud_mb_ >= 0) || preview_points_ < 1000 || max_display_points_ < preview_points_) {
    throw Error("~large_cloud_mb must be >= 0, ~preview_points >= 1000 and ~max_display_points >= ~preview_points");
  }
  source_pub_ = nh_.advertise<std_msgs::String>("geoyolo/static_cloud_source", 1, true);
  cloud_pub_ = nh_.advertise<sensor_msgs::PointCloud2>("geoyolo/static_cloud", 1, true);
  voxels_pub_ = nh_.advertise<visualization_msgs::Marker>("geoyolo/occupied_voxels", 1, true);
  path_pub_ = nh_.advertise<nav_msgs::Path>("geoyolo/path", 1, true);
  load();
  reload_srv_ = nh_.advertiseService("geoyolo/map_viewer/reload", &MapViewerRos::onReload, this);
}

namespace {

dense::Cloud toCloud(const std::vector<io::CloudPoint>& pts) {
  dense::Cloud c;
  c.resize(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    pcl::PointXYZRGB& q = c.points[i];
    q.x = pts[i].x, q.y = pts[i].y, q.z = pts[i].z;
    q.r = pts[i].r, q.g = pts[i].g, q.b = pts[i].b;
  }
  return c;
}

double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

MapViewerRos::~MapViewerRos() { stopRefining(); }

void MapViewerRos::stopRefining() {
  stop_ = true;
  if (refine_.joinable()) refine_.join();
  stop_ = false;
}

bool MapViewerRos::loadLarge(const ros::Time& stamp) {
  if (!fs::is_regular_file(cloud_path_) || fs::file_size(cloud_path_) <= large_cloud_mb_ * 1e6) return false;
  const auto t0 = std::chrono::steady_clock::now();
  io::CloudReader reader(cloud_path_);
  if (!reader.binary()) return false;  // ASCII: no fixed records to seek; read whole
  const std::vector<io::CloudPoint> preview = reader.sample(static_cast<size_t>(preview_points_));
  cloud_pub_.publish(cloudToMsg(toCloud(preview), map_frame_, stamp));
  ROS_INFO("geoyolo map viewer: %s: %.1f GB, %llu points: a preview of %zu points shown after %.0f ms; refining",
           cloud_path_.c_str(), fs::file_size(cloud_path_) / 1e9, static_cast<unsigned long long>(reader.points()),
           preview.size(), msSince(t0));
  refine_ = std::thread([this, t0, stamp] {
    try {
      double reported = 0;
      io::CloudLod lod = io::CloudLod::openOrBuild(cloud_path_, {}, [&](double f) {
        if (stop_ || !ros::ok()) throw Error("stopped");
        if (f >= reported + 0.1) {
          reported = f;
          ROS_INFO("geoyolo map viewer: building the level-of-detail cache: %.0f %%", 100 * f);
        }
      });
      ROS_INFO("geoyolo map viewer: level-of-detail cache %s %s after %.1f s", lod.path().c_str(),
               lod.builtNow() ? "built" : "reused", msSince(t0) / 1e3);
      for (size_t k = 0; k < lod.levels() && !stop_ && ros::ok(); ++k) {
        if (lod.levelPoints(k) > static_cast<uint64_t>(max_display_points_)) break;
        cloud_pub_.publish(cloudToMsg(toCloud(lod.readLevel(k)), map_frame_, stamp));
        ROS_INFO("geoyolo map viewer: level %zu: %llu points (voxel %.3f m) shown after %.1f s", k,
                 static_cast<unsigned long long>(lod.levelPoints(k)), lod.levelVoxel(k), msSince(t0) / 1e3);
      }
      std_msgs::String source;
      source.data = cloud_path_;
      source_pub_.publish(source);
      ROS_INFO("geoyolo map viewer: picks answer from all %llu points (%zu tiles), %.1f s after opening",
               static_cast<unsigned long long>(lod.points()), lod.tiles(), msSince(t0) / 1e3);
    } catch (const std::exception& e) {
      if (!stop_ && ros::ok()) ROS_ERROR("geoyolo map viewer: refining %s failed: %s", cloud_path_.c_str(), e.what());
    }
  });
  return true;
}

void MapViewerRos::load() {
  stopRefining();
  const ros::Time now = ros::Time::now();
  if (!loadLarge(now)) {
    const auto t0 = std::chrono::steady_clock::now();
    const dense::Cloud::Ptr cloud = dense::loadCloud(cloud_path_);
    cloud_pub_.publish(cloudToMsg(*cloud, map_frame_, now));
    std_msgs::String none;  // picks snap to the cloud shown
    source_pub_.publish(none);
    ROS_INFO("geoyolo map viewer: %s: %zu points (%.0f ms to load and publish)", cloud_path_.c_str(), cloud->size(),
             msSince(t0));
  }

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
