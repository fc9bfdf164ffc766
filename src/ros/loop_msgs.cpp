// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/loop_msgs.h"

namespace geoyolo::ros_io {

namespace {
geometry_msgs::Point point(const Eigen::Vector3d& p) {
  geometry_msgs::Point out;
  out.x = p.x(), out.y = p.y(), out.z = p.z();
  return out;
}
}  // namespace

geoyolo_slam::LoopEvent toLoopMsg(const mapping::LoopEvent& loop, const map::Map& map, const std::string& frame_id,
                                  bool corrected) {
  geoyolo_slam::LoopEvent m;
  m.header.stamp = ros::Time(loop.keyframe_stamp);
  m.header.frame_id = frame_id;
  m.keyframe_id = loop.keyframe_id;
  m.candidate_id = loop.candidate_id;
  m.candidate_stamp = ros::Time(loop.candidate_stamp);
  m.score = loop.score;
  m.inliers = loop.inliers;
  const Eigen::Isometry3d T_wc = loop.T_cw_loop.inverse();
  m.camera_pose.position = point(T_wc.translation());
  const Eigen::Quaterniond q(T_wc.rotation());
  m.camera_pose.orientation.x = q.x(), m.camera_pose.orientation.y = q.y();
  m.camera_pose.orientation.z = q.z(), m.camera_pose.orientation.w = q.w();
  m.camera_before = point(loop.T_cw_before.inverse().translation());
  if (const map::KeyFramePtr c = map.keyframeById(loop.candidate_id)) m.candidate_camera = point(c->cameraCenter());
  m.correction_m = loop.correctionMetres();
  m.corrected = corrected;
  return m;
}

visualization_msgs::Marker loopMarker(const std::vector<geoyolo_slam::LoopEvent>& loops, const std::string& frame_id) {
  visualization_msgs::Marker m;
  m.header.frame_id = frame_id;
  m.header.stamp = loops.empty() ? ros::Time() : loops.back().header.stamp;
  m.ns = "geoyolo_loops";
  m.id = 0;
  m.type = visualization_msgs::Marker::LINE_LIST;
  m.action = visualization_msgs::Marker::ADD;
  m.pose.orientation.w = 1.0;
  m.scale.x = 0.02;  // line width, metres
  m.color.r = 1.0f, m.color.g = 0.3f, m.color.b = 0.0f, m.color.a = 1.0f;
  for (const auto& l : loops) {
    m.points.push_back(l.camera_before);
    m.points.push_back(l.candidate_camera);
  }
  return m;
}

}  // namespace geoyolo::ros_io
