// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/keyframe_msg.h"

#include <cmath>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/map/keyframe.h"
#include "geoyolo_slam/map/map_point.h"
#include "geoyolo_slam/ros/bag_frame_source.h"

namespace geoyolo::ros_io {

geometry_msgs::Pose toPoseMsg(const Eigen::Isometry3d& T) {
  geometry_msgs::Pose p;
  const Eigen::Quaterniond q(T.rotation());
  p.position.x = T.translation().x();
  p.position.y = T.translation().y();
  p.position.z = T.translation().z();
  p.orientation.x = q.x();
  p.orientation.y = q.y();
  p.orientation.z = q.z();
  p.orientation.w = q.w();
  return p;
}

Eigen::Isometry3d fromPoseMsg(const geometry_msgs::Pose& p) {
  Eigen::Quaterniond q(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z);
  const Eigen::Vector3d t(p.position.x, p.position.y, p.position.z);
  if (!t.allFinite() || !q.coeffs().allFinite() || q.norm() < 1e-9) throw Error("pose is not finite or has a zero quaternion");
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = t;
  return T;
}

geoyolo_slam::Keyframe toKeyframeMsg(const map::KeyFrame& kf, const Eigen::Isometry3d& T_wc, const cv::Mat& bgr,
                                     const cv::Mat& depth_m, const cv::Mat& labels,
                                     const std::vector<map::TrackedObject>& objects, const std_msgs::Header& header) {
  geoyolo_slam::Keyframe m;
  m.header = header;
  m.id = kf.id();
  m.pose = toPoseMsg(T_wc);
  m.rgb = toImageMsg(bgr, "bgr8", header.stamp, header.frame_id);
  m.depth = toImageMsg(depth_m, "32FC1", header.stamp, header.frame_id);
  if (!labels.empty()) m.labels = toImageMsg(labels, "16UC1", header.stamp, header.frame_id);
  for (const map::TrackedObject& o : objects) {
    geoyolo_slam::ObjectState s;
    s.label = o.label;
    s.track_id = o.track_id;
    s.class_name = o.class_name;
    s.group = o.group;
    s.state = static_cast<uint8_t>(o.state);
    s.outlier_ratio = static_cast<float>(o.outlier_ratio);
    s.box = {o.box.x, o.box.y, o.box.width, o.box.height};
    m.objects.push_back(s);
  }
  const map::FeatureSet& f = kf.features();
  const size_t n = f.size();
  m.keypoints.resize(4 * n);
  m.depths.resize(n);
  m.map_point_ids.resize(n);
  for (size_t i = 0; i < n; ++i) {
    m.keypoints[4 * i] = f.points[i].x;
    m.keypoints[4 * i + 1] = f.points[i].y;
    m.keypoints[4 * i + 2] = static_cast<float>(f.keypoints[i].octave);
    m.keypoints[4 * i + 3] = f.keypoints[i].angle;
    m.depths[i] = f.depth[i];
    const map::MapPointPtr& mp = kf.mapPoint(i);
    m.map_point_ids[i] = mp ? static_cast<int64_t>(mp->id()) : -1;
  }
  if (n > 0 && f.descriptors.isContinuous()) m.descriptors.assign(f.descriptors.data, f.descriptors.data + 32 * n);
  return m;
}

std::vector<map::TrackedObject> objectsFromMsg(const geoyolo_slam::Keyframe& msg) {
  std::vector<map::TrackedObject> out;
  for (const auto& s : msg.objects) {
    map::TrackedObject o;
    o.label = s.label;
    o.track_id = s.track_id;
    o.class_name = s.class_name;
    o.group = s.group;
    o.state = s.state <= 2 ? static_cast<map::MotionState>(s.state) : map::MotionState::kUnknown;
    o.outlier_ratio = s.outlier_ratio;
    o.box = cv::Rect(s.box[0], s.box[1], s.box[2], s.box[3]);
    out.push_back(o);
  }
  return out;
}

geoyolo_slam::MapUpdate toMapUpdateMsg(const map::Map& map, const map::KeyFrame* newest, const std_msgs::Header& header) {
  geoyolo_slam::MapUpdate m;
  m.header = header;
  for (const map::KeyFramePtr& kf : map.allKeyFrames()) {
    m.keyframe_ids.push_back(kf->id());
    m.keyframe_poses.push_back(toPoseMsg(kf->poseThroughTree().inverse()));
    if (kf->isBad()) m.removed_keyframe_ids.push_back(kf->id());
  }
  if (newest) {
    for (const map::MapPointPtr& mp : newest->mapPoints()) {
      if (!mp || mp->isBad()) continue;
      m.point_ids.push_back(mp->id());
      const Eigen::Vector3d& p = mp->position();
      m.point_positions.insert(m.point_positions.end(), {float(p.x()), float(p.y()), float(p.z())});
      m.moving_probabilities.push_back(static_cast<float>(mp->movingProbability()));
    }
  }
  return m;
}

std::map<uint64_t, Eigen::Isometry3d> posesFromMapUpdate(const geoyolo_slam::MapUpdate& msg) {
  if (msg.keyframe_ids.size() != msg.keyframe_poses.size())
    throw Error("map update: " + std::to_string(msg.keyframe_ids.size()) + " keyframe ids but " +
                std::to_string(msg.keyframe_poses.size()) + " poses");
  std::map<uint64_t, Eigen::Isometry3d> out;
  for (size_t i = 0; i < msg.keyframe_ids.size(); ++i) out[msg.keyframe_ids[i]] = fromPoseMsg(msg.keyframe_poses[i]);
  return out;
}

}  // namespace geoyolo::ros_io
