// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/measure_ros.h"

#include <tf2_eigen/tf2_eigen.h>
#include <visualization_msgs/MarkerArray.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/atomic_file.h"
#include "geoyolo_slam/ros/map_msgs.h"

namespace geoyolo::ros_io {
namespace {

double snapRadiusParam(const ros::NodeHandle& pnh) {
  double r = 0.05;
  pnh.param("snap_radius_m", r, 0.05);
  return r;  // PointPicker refuses a bad value with a message naming it
}

geometry_msgs::Point pointMsg(const Eigen::Vector3d& p) {
  geometry_msgs::Point m;
  m.x = p.x(), m.y = p.y(), m.z = p.z();
  return m;
}

}  // namespace

MeasureRos::MeasureRos(ros::NodeHandle nh, ros::NodeHandle pnh)
    : nh_(nh), pnh_(pnh), picker_(snapRadiusParam(pnh)), tf_listener_(tf_buffer_) {
  pnh_.param<std::string>("map_frame", map_frame_, "map");
  pnh_.param<std::string>("output_file", output_file_, "");
  pnh_.param("tf_timeout_s", tf_timeout_s_, 0.2);
  pnh_.param("marker_size_m", marker_size_m_, 0.06);
  if (!(marker_size_m_ > 0)) throw Error("~marker_size_m must be positive");
  if (!(tf_timeout_s_ >= 0)) throw Error("~tf_timeout_s must be >= 0");
  if (!output_file_.empty()) {  // fails now, not at the first pick
    const std::filesystem::path dir = std::filesystem::path(output_file_).parent_path();
    if (!dir.empty()) io::ensureDirectory(dir.string());
    if (std::filesystem::exists(output_file_)) {  // an earlier session's measurements stay
      std::ifstream in(output_file_);
      const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      try {
        picker_.keepEarlier(text);
      } catch (const std::exception& e) {
        throw Error("~output_file " + output_file_ + " exists and is not kept: " + e.what() +
                    "; move it away or choose another file");
      }
    }
    io::writeFileAtomically(output_file_, picker_.csv());
  }
  picked_pub_ = nh_.advertise<geometry_msgs::PointStamped>("geoyolo/measurement/picked", 10);
  markers_pub_ = nh_.advertise<visualization_msgs::MarkerArray>("geoyolo/measurement/markers", 1, true);
  cloud_sub_ = nh_.subscribe("geoyolo/static_cloud", 1, &MeasureRos::onCloud, this);
  source_sub_ = nh_.subscribe("geoyolo/static_cloud_source", 1, &MeasureRos::onSource, this);
  click_sub_ = nh_.subscribe("clicked_point", 10, &MeasureRos::onClick, this);
  reset_srv_ = nh_.advertiseService("geoyolo/measurement/reset", &MeasureRos::onReset, this);
  ROS_INFO("geoyolo measure: click points with rviz's Publish Point tool (%s); picks snap to the static cloud "
           "within %.3f m",
           click_sub_.getTopic().c_str(), snapRadiusParam(pnh_));
}

bool MeasureRos::toMap(const std::string& frame, const ros::Time& stamp, Eigen::Isometry3d& T_map_frame,
                       const char* what) {
  if (frame.empty() || frame == map_frame_) {
    T_map_frame.setIdentity();
    return true;
  }
  try {
    T_map_frame = tf2::transformToEigen(
        tf_buffer_.lookupTransform(map_frame_, frame, stamp, ros::Duration(tf_timeout_s_)).transform);
    return true;
  } catch (const tf2::TransformException& e) {
    ROS_WARN("geoyolo measure: %s in frame '%s' ignored: no transform to '%s': %s", what, frame.c_str(),
             map_frame_.c_str(), e.what());
    return false;
  }
}

void MeasureRos::onCloud(const sensor_msgs::PointCloud2ConstPtr& msg) {
  Eigen::Isometry3d T;
  if (!toMap(msg->header.frame_id, msg->header.stamp, T, "cloud")) return;
  dense::Cloud cloud;
  try {
    cloud = cloudFromMsg(*msg, cloud_sub_.getTopic());
  } catch (const std::exception& e) {
    ROS_WARN("geoyolo measure: cloud ignored: %s", e.what());
    return;
  }
  if (!T.matrix().isIdentity()) {
    for (auto& p : cloud.points) {
      const Eigen::Vector3d q = T * Eigen::Vector3d(p.x, p.y, p.z);
      p.x = static_cast<float>(q.x()), p.y = static_cast<float>(q.y()), p.z = static_cast<float>(q.z());
    }
  }
  picker_.setCloud(cloud);
  ROS_DEBUG("geoyolo measure: picking on %zu points", picker_.cloudSize());
}

void MeasureRos::onSource(const std_msgs::StringConstPtr& msg) {
  if (msg->data.empty()) {
    picker_.setFullResolution(nullptr);
    return;
  }
  try {
    const auto t0 = ros::WallTime::now();
    auto lod = std::make_shared<io::CloudLod>(io::CloudLod::openOrBuild(msg->data));
    picker_.setFullResolution(lod);
    ROS_INFO("geoyolo measure: picks snap to the full resolution of %s (%llu points, %zu tiles; %.0f ms to open)",
             msg->data.c_str(), static_cast<unsigned long long>(lod->points()), lod->tiles(),
             (ros::WallTime::now() - t0).toSec() * 1e3);
  } catch (const std::exception& e) {
    picker_.setFullResolution(nullptr);
    ROS_WARN("geoyolo measure: picks snap to the displayed cloud: %s", e.what());
  }
}

void MeasureRos::onClick(const geometry_msgs::PointStampedConstPtr& msg) {
  // The viewer that named the large cloud is gone (a live run now): its file no longer is the map shown.
  if (picker_.fullResolution() && source_sub_.getNumPublishers() == 0) picker_.setFullResolution(nullptr);
  Eigen::Isometry3d T;
  if (!toMap(msg->header.frame_id, msg->header.stamp, T, "click")) return;
  const Eigen::Vector3d clicked = T * Eigen::Vector3d(msg->point.x, msg->point.y, msg->point.z);
  dense::Pick p;
  try {
    p = picker_.pick(clicked);
  } catch (const std::exception& e) {
    ROS_WARN("geoyolo measure: %s", e.what());
    return;
  }
  char where[160];
  if (p.snapped)
    std::snprintf(where, sizeof(where), "on the static cloud%s, %.3f m from the click, rgb %u %u %u", picker_.fullResolution() ? " (full resolution)" : "",
                  p.snap_distance_m, p.r, p.g, p.b);
  else if (picker_.cloudSize() == 0)
    std::snprintf(where, sizeof(where), "no static cloud yet: the click as it is");
  else
    std::snprintf(where, sizeof(where), "no cloud point within the snap radius: the click as it is");
  char distances[160] = "";
  if (p.index == 2)
    std::snprintf(distances, sizeof(distances), "; |P1 P2| = %.3f m", p.to_previous_m);
  else if (p.index > 2)
    std::snprintf(distances, sizeof(distances), "; |P%d P%d| = %.3f m, path %.3f m, |P1 P%d| = %.3f m", p.index - 1,
                  p.index, p.to_previous_m, p.path_length_m, p.index, p.to_first_m);
  ROS_INFO("geoyolo measure: P%d = (%.3f, %.3f, %.3f) m in %s (%s)%s", p.index, p.point.x(), p.point.y(), p.point.z(),
           map_frame_.c_str(), where, distances);
  geometry_msgs::PointStamped out;
  out.header.stamp = msg->header.stamp;
  out.header.frame_id = map_frame_;
  out.point = pointMsg(p.point);
  picked_pub_.publish(out);
  publishMarkers();
  try {
    if (!output_file_.empty()) io::writeFileAtomically(output_file_, picker_.csv());
  } catch (const std::exception& e) {
    ROS_WARN("geoyolo measure: %s", e.what());
  }
}

bool MeasureRos::onReset(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  const size_t n = picker_.picks().size();
  const int finished = picker_.measurement();
  picker_.reset();
  publishMarkers();
  res.success = true;
  res.message = n ? "measurement " + std::to_string(finished) + " (" + std::to_string(n) +
                        " picks) finished; the next click starts measurement " + std::to_string(picker_.measurement())
                  : "no picks yet: nothing to reset";
  ROS_INFO("geoyolo measure: %s", res.message.c_str());
  return true;
}

void MeasureRos::publishMarkers() {
  visualization_msgs::MarkerArray arr;
  visualization_msgs::Marker clear;
  clear.action = visualization_msgs::Marker::DELETEALL;
  arr.markers.push_back(clear);
  const auto& picks = picker_.picks();
  auto base = [&](int id, int type) {
    visualization_msgs::Marker m;
    m.header.frame_id = map_frame_;
    m.header.stamp = ros::Time::now();
    m.ns = "geoyolo_measurement";
    m.id = id;
    m.type = type;
    m.action = visualization_msgs::Marker::ADD;
    m.pose.orientation.w = 1.0;
    return m;
  };
  if (!picks.empty()) {
    visualization_msgs::Marker spheres = base(0, visualization_msgs::Marker::SPHERE_LIST);
    spheres.scale.x = spheres.scale.y = spheres.scale.z = marker_size_m_;
    for (const dense::Pick& p : picks) {
      spheres.points.push_back(pointMsg(p.point));
      std_msgs::ColorRGBA c;  // green: on the map; orange: a click off the cloud
      c.r = p.snapped ? 0.1f : 1.0f, c.g = p.snapped ? 0.9f : 0.55f, c.b = 0.1f, c.a = 1.0f;
      spheres.colors.push_back(c);
    }
    arr.markers.push_back(spheres);
  }
  if (picks.size() >= 2) {
    visualization_msgs::Marker line = base(1, visualization_msgs::Marker::LINE_STRIP);
    line.scale.x = 0.25 * marker_size_m_;
    line.color.r = line.color.g = 1.0f, line.color.b = 0.2f, line.color.a = 1.0f;
    for (const dense::Pick& p : picks) line.points.push_back(pointMsg(p.point));
    arr.markers.push_back(line);
  }
  for (size_t i = 0; i < picks.size(); ++i) {
    visualization_msgs::Marker text = base(static_cast<int>(2 + i), visualization_msgs::Marker::TEXT_VIEW_FACING);
    text.scale.z = 2.0 * marker_size_m_;  // letter height
    text.color.r = text.color.g = text.color.b = text.color.a = 1.0f;
    char s[96];
    if (i == 0) {
      text.pose.position = pointMsg(picks[i].point + Eigen::Vector3d(0, 0, 2.0 * marker_size_m_));
      std::snprintf(s, sizeof(s), "P1 (%.2f, %.2f, %.2f)", picks[i].point.x(), picks[i].point.y(), picks[i].point.z());
    } else {
      const Eigen::Vector3d middle = 0.5 * (picks[i].point + picks[i - 1].point);
      text.pose.position = pointMsg(middle + Eigen::Vector3d(0, 0, 2.0 * marker_size_m_));
      std::snprintf(s, sizeof(s), "%.3f m", picks[i].to_previous_m);
    }
    text.text = s;
    arr.markers.push_back(text);
  }
  markers_pub_.publish(arr);
}

void MeasureRos::writeOutputs() {
  if (output_file_.empty()) return;
  io::writeFileAtomically(output_file_, picker_.csv());
  std::fprintf(stderr, "geoyolo measure: %zu picks written to %s\n", picker_.picks().size(), output_file_.c_str());
}

}  // namespace geoyolo::ros_io
