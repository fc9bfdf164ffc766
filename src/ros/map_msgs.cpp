// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/map_msgs.h"

#include <octomap/OcTree.h>
#include <sensor_msgs/point_cloud2_iterator.h>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::ros_io {

sensor_msgs::PointCloud2 cloudToMsg(const dense::Cloud& cloud, const std::string& frame, const ros::Time& stamp) {
  sensor_msgs::PointCloud2 msg;
  msg.header.stamp = stamp;
  msg.header.frame_id = frame;
  sensor_msgs::PointCloud2Modifier mod(msg);
  mod.setPointCloud2FieldsByString(2, "xyz", "rgb");
  mod.resize(cloud.size());
  sensor_msgs::PointCloud2Iterator<float> x(msg, "x"), y(msg, "y"), z(msg, "z");
  sensor_msgs::PointCloud2Iterator<uint8_t> rgb(msg, "rgb");
  for (const auto& p : cloud.points) {
    *x = p.x, *y = p.y, *z = p.z;
    rgb[0] = p.b, rgb[1] = p.g, rgb[2] = p.r;
    ++x, ++y, ++z, ++rgb;
  }
  return msg;
}

dense::Cloud cloudFromMsg(const sensor_msgs::PointCloud2& msg, const std::string& what) {
  int rgb_offset = -1;
  int xyz = 0;
  for (const auto& f : msg.fields) {
    if ((f.name == "x" || f.name == "y" || f.name == "z") && f.datatype == sensor_msgs::PointField::FLOAT32 &&
        f.offset + 4 <= msg.point_step)
      ++xyz;
    // rgb is packed as 0x00RRGGBB in a float's bytes (little endian: b, g, r).
    if (f.name == "rgb" && f.offset + 3 <= msg.point_step) rgb_offset = static_cast<int>(f.offset);
  }
  if (xyz != 3) throw Error(what + ": no float32 x, y, z fields");
  const size_t n = static_cast<size_t>(msg.width) * msg.height;
  if (msg.data.size() < n * msg.point_step)
    throw Error(what + ": " + std::to_string(msg.data.size()) + " bytes for " + std::to_string(n) + " points of " +
                std::to_string(msg.point_step));
  dense::Cloud cloud;
  cloud.reserve(n);
  sensor_msgs::PointCloud2ConstIterator<float> x(msg, "x"), y(msg, "y"), z(msg, "z");
  for (size_t i = 0; i < n; ++i, ++x, ++y, ++z) {
    pcl::PointXYZRGB p;
    p.x = *x, p.y = *y, p.z = *z;
    if (rgb_offset >= 0) {
      const uint8_t* c = &msg.data[i * msg.point_step + rgb_offset];
      p.b = c[0], p.g = c[1], p.r = c[2];
    }
    cloud.push_back(p);
  }
  return cloud;
}

visualization_msgs::Marker occupiedVoxelsMarker(const octomap::OcTree& tree, const std::string& frame,
                                                const ros::Time& stamp) {
  visualization_msgs::Marker m;
  m.header.stamp = stamp;
  m.header.frame_id = frame;
  m.ns = "occupied";
  m.type = visualization_msgs::Marker::CUBE_LIST;
  m.pose.orientation.w = 1.0;
  m.scale.x = m.scale.y = m.scale.z = tree.getResolution();
  m.color.r = 0.2f, m.color.g = 0.6f, m.color.b = 1.0f, m.color.a = 0.8f;
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    if (!tree.isNodeOccupied(*it)) continue;
    geometry_msgs::Point p;
    p.x = it.getX(), p.y = it.getY(), p.z = it.getZ();
    m.points.push_back(p);
  }
  return m;
}

}  // namespace geoyolo::ros_io
