// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/keyframe_msg.h"

#include <sensor_msgs/point_cloud2_iterator.h>

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <cmath>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/map/keyframe.h"
#include "geoyolo_slam/map/map_point.h"
#include "geoyolo_slam/ros/sensor_conversions.h"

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

namespace {

std::vector<geoyolo_slam::ObjectState> objectStates(const std::vector<map::TrackedObject>& objects) {
  std::vector<geoyolo_slam::ObjectState> out;
  out.reserve(objects.size());
  for (const map::TrackedObject& o : objects) {
    geoyolo_slam::ObjectState s;
    s.label = o.label;
    s.track_id = o.track_id;
    s.class_name = o.class_name;
    s.group = o.group;
    s.state = static_cast<uint8_t>(o.state);
    s.outlier_ratio = static_cast<float>(o.outlier_ratio);
    s.box = {o.box.x, o.box.y, o.box.width, o.box.height};
    out.push_back(s);
  }
  return out;
}

// Keypoints (undistorted u, v, octave, angle; raw x, y), depths, descriptors.
void fillFeatures(const features::FeatureSet& f, geoyolo_slam::Keyframe& m) {
  const size_t n = f.size();
  m.keypoints.resize(4 * n);
  m.raw_keypoints.resize(2 * n);
  m.depths = f.depth;
  m.descriptors.resize(32 * n);
  for (size_t i = 0; i < n; ++i) {
    m.keypoints[4 * i] = f.points[i].x;
    m.keypoints[4 * i + 1] = f.points[i].y;
    m.keypoints[4 * i + 2] = static_cast<float>(f.keypoints[i].octave);
    m.keypoints[4 * i + 3] = f.keypoints[i].angle;
    m.raw_keypoints[2 * i] = f.keypoints[i].pt.x;
    m.raw_keypoints[2 * i + 1] = f.keypoints[i].pt.y;
    std::copy(f.descriptor(i), f.descriptor(i) + 32, m.descriptors.begin() + static_cast<long>(32 * i));
  }
}

}  // namespace

geoyolo_slam::DenseKeyframe toDenseKeyframeMsg(uint64_t id, const Eigen::Isometry3d& T_wc,
                                               const std::vector<map::TrackedObject>& objects,
                                               const std_msgs::Header& header) {
  geoyolo_slam::DenseKeyframe m;
  m.header = header;
  m.id = id;
  m.pose = toPoseMsg(T_wc);
  m.objects = objectStates(objects);
  return m;
}

namespace {

void compress(sensor_msgs::CompressedImage& out, const std_msgs::Header& header, const char* format, const char* ext,
              const cv::Mat& im, const std::vector<int>& params) {
  out.header = header;
  out.format = format;
  if (!cv::imencode(ext, im, out.data, params)) throw Error(std::string("keyframe image: cannot encode ") + format);
}

cv::Mat decompress(const sensor_msgs::CompressedImage& c, const char* format, int flags) {
  if (c.format != format) throw Error("keyframe image: format '" + c.format + "', expected '" + format + "'");
  cv::Mat im = cv::imdecode(c.data, flags);
  if (im.empty()) throw Error(std::string("keyframe image: the ") + format + " data does not decode");
  return im;
}

}  // namespace

sensor_msgs::CompressedImage jpegOf(const cv::Mat& bgr, const std_msgs::Header& header) {
  sensor_msgs::CompressedImage out;
  compress(out, header, "jpeg", ".jpg", bgr, {cv::IMWRITE_JPEG_QUALITY, 90});
  return out;
}

cv::Mat bgrOfJpeg(const sensor_msgs::CompressedImage& msg) { return decompress(msg, "jpeg", cv::IMREAD_COLOR); }

void setKeyframeImages(geoyolo_slam::DenseKeyframe& m, const cv::Mat& bgr, const cv::Mat& depth_m, const cv::Mat& labels,
                       bool compressed) {
  const std_msgs::Header& header = m.header;
  if (compressed) {
    m.rgb_compressed = jpegOf(bgr, header);
    cv::Mat mm;
    depth_m.convertTo(mm, CV_16U, 1000.0);  // saturates beyond 65.5 m; NaN and 0 give 0
    compress(m.depth_compressed, header, "png 16UC1 mm", ".png", mm, {cv::IMWRITE_PNG_COMPRESSION, 1});
    if (!labels.empty()) compress(m.labels_compressed, header, "png 16UC1", ".png", labels, {cv::IMWRITE_PNG_COMPRESSION, 1});
  } else {
    m.rgb = toImageMsg(bgr, "bgr8", header.stamp, header.frame_id);
    m.depth = toImageMsg(depth_m, "32FC1", header.stamp, header.frame_id);
    if (!labels.empty()) m.labels = toImageMsg(labels, "16UC1", header.stamp, header.frame_id);
  }
}

KeyframeImages keyframeImagesOf(const geoyolo_slam::DenseKeyframe& msg) {
  KeyframeImages out;
  if (!msg.rgb_compressed.data.empty()) {
    out.bgr = bgrOfJpeg(msg.rgb_compressed);
    const cv::Mat mm = decompress(msg.depth_compressed, "png 16UC1 mm", cv::IMREAD_UNCHANGED);
    if (mm.type() != CV_16U) throw Error("keyframe image: compressed depth is not 16-bit");
    mm.convertTo(out.depth_m, CV_32F, 1e-3);
    if (!msg.labels_compressed.data.empty()) {
      out.labels = decompress(msg.labels_compressed, "png 16UC1", cv::IMREAD_UNCHANGED);
      if (out.labels.type() != CV_16U) throw Error("keyframe image: compressed labels are not 16-bit");
    }
  } else {
    const auto& rgb = msg.rgb;
    out.bgr = colourToBgr(rgb.encoding, static_cast<int>(rgb.width), static_cast<int>(rgb.height), rgb.step,
                          rgb.data.data(), "geoyolo/keyframe rgb");
    const auto& d = msg.depth;
    out.depth_m = depthToMetres(d.encoding, static_cast<int>(d.width), static_cast<int>(d.height), d.step,
                                d.data.data(), "geoyolo/keyframe depth");
    if (msg.labels.width > 0) {
      const auto& l = msg.labels;
      if (l.encoding != "16UC1" || l.step < 2 * l.width || l.data.size() < l.step * l.height)
        throw Error("labels must be 16UC1, not " + l.encoding);
      out.labels = cv::Mat(static_cast<int>(l.height), static_cast<int>(l.width), CV_16UC1,
                           const_cast<uint8_t*>(l.data.data()), l.step).clone();
    }
  }
  if (out.depth_m.size() != out.bgr.size() || (!out.labels.empty() && out.labels.size() != out.bgr.size())) {
    throw Error("keyframe images of different sizes");
  }
  return out;
}

std::vector<map::TrackedObject> objectsFromMsg(const std::vector<geoyolo_slam::ObjectState>& states) {
  std::vector<map::TrackedObject> out;
  for (const auto& s : states) {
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
  if (newest) m.processed_keyframe_id = newest->id();
  for (const map::KeyFramePtr& kf : map.allKeyFrames()) {
    m.keyframe_ids.push_back(kf->id());
    m.keyframe_poses.push_back(toPoseMsg(kf->poseThroughTree().inverse()));
  }
  addRemovedAndNewestPoints(map, newest, m);
  return m;
}

void addRemovedAndNewestPoints(const map::Map& map, const map::KeyFrame* newest, geoyolo_slam::MapUpdate& m) {
  for (const map::KeyFramePtr& kf : map.allKeyFrames()) {
    if (kf->isBad()) m.removed_keyframe_ids.push_back(kf->id());
  }
  if (!newest) return;
  for (const map::MapPointPtr& mp : newest->mapPoints()) {
    if (!mp || mp->isBad()) continue;
    m.point_ids.push_back(mp->id());
    const Eigen::Vector3d& p = mp->position();
    m.point_positions.insert(m.point_positions.end(), {float(p.x()), float(p.y()), float(p.z())});
    m.moving_probabilities.push_back(static_cast<float>(mp->movingProbability()));
  }
}

std::map<uint64_t, Eigen::Isometry3d> posesFromMapUpdate(const geoyolo_slam::MapUpdate& msg) {
  if (msg.keyframe_ids.size() != msg.keyframe_poses.size())
    throw Error("map update: " + std::to_string(msg.keyframe_ids.size()) + " keyframe ids but " +
                std::to_string(msg.keyframe_poses.size()) + " poses");
  std::map<uint64_t, Eigen::Isometry3d> out;
  for (size_t i = 0; i < msg.keyframe_ids.size(); ++i) out[msg.keyframe_ids[i]] = fromPoseMsg(msg.keyframe_poses[i]);
  return out;
}

namespace {

void requireLength(size_t got, size_t want, const char* field, const char* msg) {
  if (got != want) {
    throw Error(std::string(msg) + ": " + field + " has " + std::to_string(got) + " entries, expected " +
                std::to_string(want));
  }
}

}  // namespace

geoyolo_slam::Keyframe toKeyframeMsg(const mapping::KeyFramePacket& p, const std_msgs::Header& header) {
  geoyolo_slam::Keyframe m;
  m.header = header;
  m.id = p.id;
  m.frame_index = p.frame_id;
  m.pose = toPoseMsg(p.T_cw.inverse());
  m.anchor = p.anchor;
  fillFeatures(p.features, m);
  m.instances = p.features.instance;
  m.excluded = p.features.excluded;
  m.map_point_ids = p.point_ids;
  for (const mapping::NewPoint& np : p.new_points) {
    m.new_point_ids.push_back(np.id);
    m.new_point_features.push_back(np.feature);
    m.new_point_positions.insert(m.new_point_positions.end(), {np.position.x(), np.position.y(), np.position.z()});
  }
  for (const mapping::PointStatus& st : p.statuses) {
    m.status_point_ids.push_back(st.id);
    m.status_visible.push_back(st.visible);
    m.status_found.push_back(st.found);
    m.status_moving_probabilities.push_back(st.moving_probability);
    m.status_flags.push_back(st.flags);
  }
  m.objects = objectStates(p.objects);
  return m;
}

mapping::KeyFramePacket packetFromMsg(const geoyolo_slam::Keyframe& m) {
  const char* what = "keyframe message";
  mapping::KeyFramePacket p;
  p.id = m.id;
  p.frame_id = m.frame_index;
  p.stamp = m.header.stamp.toSec();
  p.anchor = m.anchor != 0;
  p.T_cw = fromPoseMsg(m.pose).inverse();
  const size_t n = m.depths.size();
  requireLength(m.keypoints.size(), 4 * n, "keypoints", what);
  requireLength(m.descriptors.size(), 32 * n, "descriptors", what);
  requireLength(m.map_point_ids.size(), n, "map_point_ids", what);
  if (!m.raw_keypoints.empty()) requireLength(m.raw_keypoints.size(), 2 * n, "raw_keypoints", what);
  if (!m.instances.empty()) requireLength(m.instances.size(), n, "instances", what);
  if (!m.excluded.empty()) requireLength(m.excluded.size(), n, "excluded", what);
  requireLength(m.new_point_features.size(), m.new_point_ids.size(), "new_point_features", what);
  requireLength(m.new_point_positions.size(), 3 * m.new_point_ids.size(), "new_point_positions", what);
  const size_t ns = m.status_point_ids.size();
  requireLength(m.status_visible.size(), ns, "status_visible", what);
  requireLength(m.status_found.size(), ns, "status_found", what);
  requireLength(m.status_moving_probabilities.size(), ns, "status_moving_probabilities", what);
  requireLength(m.status_flags.size(), ns, "status_flags", what);
  features::FeatureSet& f = p.features;
  f.keypoints.resize(n);
  f.points.resize(n);
  for (size_t i = 0; i < n; ++i) {
    f.points[i] = {m.keypoints[4 * i], m.keypoints[4 * i + 1]};
    cv::KeyPoint& k = f.keypoints[i];
    k.pt = m.raw_keypoints.empty() ? f.points[i] : cv::Point2f(m.raw_keypoints[2 * i], m.raw_keypoints[2 * i + 1]);
    k.octave = static_cast<int>(m.keypoints[4 * i + 2]);
    k.angle = m.keypoints[4 * i + 3];
    if (k.octave < 0 || k.octave > 31) throw Error(std::string(what) + ": keypoint " + std::to_string(i) + " has octave " + std::to_string(k.octave));
  }
  f.descriptors.create(static_cast<int>(n), 32, CV_8U);
  if (n > 0) std::copy(m.descriptors.begin(), m.descriptors.end(), f.descriptors.ptr<uint8_t>());
  f.depth = m.depths;
  f.instance = m.instances.empty() ? std::vector<uint16_t>(n, 0) : m.instances;
  f.excluded = m.excluded.empty() ? std::vector<uint8_t>(n, 0) : m.excluded;
  p.point_ids = m.map_point_ids;
  for (size_t k = 0; k < m.new_point_ids.size(); ++k) {
    p.new_points.push_back({m.new_point_ids[k], m.new_point_features[k],
                            Eigen::Vector3d(m.new_point_positions[3 * k], m.new_point_positions[3 * k + 1],
                                            m.new_point_positions[3 * k + 2])});
  }
  for (size_t k = 0; k < ns; ++k) {
    p.statuses.push_back({m.status_point_ids[k], m.status_visible[k], m.status_found[k],
                          m.status_moving_probabilities[k], m.status_flags[k]});
  }
  p.objects = objectsFromMsg(m.objects);
  return p;
}

namespace {

// The sync_point_* arrays, in MapUpdate and MapSnapshot alike.
template <typename Msg>
void fillPointStates(const std::vector<mapping::PointState>& points, Msg& m) {
  for (const mapping::PointState& s : points) {
    m.sync_point_ids.push_back(s.id);
    m.sync_point_reference_ids.push_back(s.reference_kf);
    m.sync_point_positions.insert(m.sync_point_positions.end(), {s.position.x(), s.position.y(), s.position.z()});
    m.sync_point_normals.insert(m.sync_point_normals.end(), {s.normal.x(), s.normal.y(), s.normal.z()});
    m.sync_point_distances.insert(m.sync_point_distances.end(), {s.min_distance, s.max_distance});
    m.sync_point_descriptors.insert(m.sync_point_descriptors.end(), s.descriptor.begin(), s.descriptor.end());
  }
}

template <typename Msg>
std::vector<mapping::PointState> pointStatesFrom(const Msg& m, const char* what) {
  const size_t np = m.sync_point_ids.size();
  requireLength(m.sync_point_reference_ids.size(), np, "sync_point_reference_ids", what);
  requireLength(m.sync_point_positions.size(), 3 * np, "sync_point_positions", what);
  requireLength(m.sync_point_normals.size(), 3 * np, "sync_point_normals", what);
  requireLength(m.sync_point_distances.size(), 2 * np, "sync_point_distances", what);
  requireLength(m.sync_point_descriptors.size(), 32 * np, "sync_point_descriptors", what);
  std::vector<mapping::PointState> out;
  out.reserve(np);
  for (size_t k = 0; k < np; ++k) {
    mapping::PointState s;
    s.id = m.sync_point_ids[k];
    s.reference_kf = m.sync_point_reference_ids[k];
    s.position = {m.sync_point_positions[3 * k], m.sync_point_positions[3 * k + 1], m.sync_point_positions[3 * k + 2]};
    s.normal = {m.sync_point_normals[3 * k], m.sync_point_normals[3 * k + 1], m.sync_point_normals[3 * k + 2]};
    s.min_distance = m.sync_point_distances[2 * k];
    s.max_distance = m.sync_point_distances[2 * k + 1];
    std::copy(m.sync_point_descriptors.begin() + static_cast<long>(32 * k),
              m.sync_point_descriptors.begin() + static_cast<long>(32 * k + 32), s.descriptor.begin());
    out.push_back(s);
  }
  return out;
}

}  // namespace

geoyolo_slam::MapUpdate toMapUpdateMsg(const mapping::MapUpdatePacket& u, const std_msgs::Header& header) {
  geoyolo_slam::MapUpdate m;
  m.header = header;
  m.processed_keyframe_id = u.keyframe_id;
  for (const auto& [id, T_cw] : u.poses) {
    m.keyframe_ids.push_back(id);
    m.keyframe_poses.push_back(toPoseMsg(T_cw.inverse()));
  }
  m.culled_keyframe_ids = u.culled_keyframes;
  for (const mapping::KeyFrameState& k : u.keyframes) {
    m.sync_keyframe_ids.push_back(k.id);
    m.sync_feature_counts.push_back(static_cast<uint32_t>(k.point_ids.size()));
    m.sync_associations.insert(m.sync_associations.end(), k.point_ids.begin(), k.point_ids.end());
  }
  fillPointStates(u.points, m);
  for (const mapping::ErasedPoint& e : u.erased_points) {
    m.erased_point_ids.push_back(e.id);
    m.erased_point_replacements.push_back(e.replacement);
    m.erased_point_visible.push_back(e.visible);
    m.erased_point_found.push_back(e.found);
  }
  for (const auto& [id, w] : u.connections) {
    m.connection_keyframe_ids.push_back(id);
    m.connection_weights.push_back(w);
  }
  m.whole_map = u.whole_map;
  return m;
}

mapping::MapUpdatePacket updateFromMsg(const geoyolo_slam::MapUpdate& m) {
  const char* what = "map update message";
  mapping::MapUpdatePacket u;
  u.keyframe_id = m.processed_keyframe_id;
  u.whole_map = m.whole_map;
  for (const auto& [id, T_wc] : posesFromMapUpdate(m)) u.poses.emplace_back(id, T_wc.inverse());
  u.culled_keyframes = m.culled_keyframe_ids;
  requireLength(m.sync_feature_counts.size(), m.sync_keyframe_ids.size(), "sync_feature_counts", what);
  size_t total = 0;
  for (uint32_t c : m.sync_feature_counts) total += c;
  requireLength(m.sync_associations.size(), total, "sync_associations", what);
  size_t at = 0;
  for (size_t k = 0; k < m.sync_keyframe_ids.size(); ++k) {
    mapping::KeyFrameState s;
    s.id = m.sync_keyframe_ids[k];
    s.point_ids.assign(m.sync_associations.begin() + static_cast<long>(at),
                       m.sync_associations.begin() + static_cast<long>(at + m.sync_feature_counts[k]));
    at += m.sync_feature_counts[k];
    u.keyframes.push_back(std::move(s));
  }
  u.points = pointStatesFrom(m, what);
  const size_t ne = m.erased_point_ids.size();
  requireLength(m.erased_point_replacements.size(), ne, "erased_point_replacements", what);
  requireLength(m.erased_point_visible.size(), ne, "erased_point_visible", what);
  requireLength(m.erased_point_found.size(), ne, "erased_point_found", what);
  for (size_t k = 0; k < ne; ++k) {
    u.erased_points.push_back({m.erased_point_ids[k], m.erased_point_replacements[k], m.erased_point_visible[k],
                               m.erased_point_found[k]});
  }
  requireLength(m.connection_weights.size(), m.connection_keyframe_ids.size(), "connection_weights", what);
  for (size_t k = 0; k < m.connection_keyframe_ids.size(); ++k) {
    u.connections.emplace_back(m.connection_keyframe_ids[k], m.connection_weights[k]);
  }
  return u;
}

geoyolo_slam::MapSnapshot toSnapshotMsg(const mapping::MapSnapshot& snap, const std_msgs::Header& header) {
  geoyolo_slam::MapSnapshot m;
  m.header = header;
  m.keyframes.reserve(snap.keyframes.size());
  for (size_t k = 0; k < snap.keyframes.size(); ++k) {
    const mapping::KeyFramePacket& p = snap.keyframes[k];
    std_msgs::Header h = header;
    h.stamp.fromSec(p.stamp);
    m.keyframes.push_back(toKeyframeMsg(p, h));
    const mapping::MapSnapshot::Graph& g = snap.graph.at(k);
    m.parent_ids.push_back(g.parent);
    m.culled.push_back(g.culled ? 1 : 0);
    m.to_parent.push_back(toPoseMsg(g.T_cp));
    m.connection_counts.push_back(static_cast<uint32_t>(g.connections.size()));
    for (const auto& [id, w] : g.connections) {
      m.connection_keyframe_ids.push_back(id);
      m.connection_weights.push_back(w);
    }
  }
  fillPointStates(snap.points, m);
  m.point_first_keyframe_ids = snap.first_keyframes;
  for (const mapping::PointStatus& st : snap.statuses) {
    m.status_visible.push_back(st.visible);
    m.status_found.push_back(st.found);
    m.status_moving_probabilities.push_back(st.moving_probability);
    m.status_flags.push_back(st.flags);
  }
  return m;
}

mapping::MapSnapshot snapshotFromMsg(const geoyolo_slam::MapSnapshot& m) {
  const char* what = "map snapshot message";
  mapping::MapSnapshot snap;
  const size_t nk = m.keyframes.size();
  requireLength(m.parent_ids.size(), nk, "parent_ids", what);
  requireLength(m.culled.size(), nk, "culled", what);
  requireLength(m.to_parent.size(), nk, "to_parent", what);
  requireLength(m.connection_counts.size(), nk, "connection_counts", what);
  size_t edges = 0;
  for (uint32_t c : m.connection_counts) edges += c;
  requireLength(m.connection_keyframe_ids.size(), edges, "connection_keyframe_ids", what);
  requireLength(m.connection_weights.size(), edges, "connection_weights", what);
  size_t at = 0;
  for (size_t k = 0; k < nk; ++k) {
    snap.keyframes.push_back(packetFromMsg(m.keyframes[k]));
    mapping::MapSnapshot::Graph g;
    g.parent = m.parent_ids[k];
    g.culled = m.culled[k] != 0;
    g.T_cp = fromPoseMsg(m.to_parent[k]);
    for (uint32_t e = 0; e < m.connection_counts[k]; ++e, ++at) {
      g.connections.emplace_back(m.connection_keyframe_ids[at], m.connection_weights[at]);
    }
    snap.graph.push_back(std::move(g));
  }
  snap.points = pointStatesFrom(m, what);
  const size_t np = snap.points.size();
  requireLength(m.point_first_keyframe_ids.size(), np, "point_first_keyframe_ids", what);
  requireLength(m.status_visible.size(), np, "status_visible", what);
  requireLength(m.status_found.size(), np, "status_found", what);
  requireLength(m.status_moving_probabilities.size(), np, "status_moving_probabilities", what);
  requireLength(m.status_flags.size(), np, "status_flags", what);
  snap.first_keyframes = m.point_first_keyframe_ids;
  for (size_t k = 0; k < np; ++k) {
    snap.statuses.push_back({snap.points[k].id, m.status_visible[k], m.status_found[k],
                             m.status_moving_probabilities[k], m.status_flags[k]});
  }
  return snap;
}

sensor_msgs::PointCloud2 mapPointsCloud(const map::Map& map, const std_msgs::Header& header) {
  sensor_msgs::PointCloud2 cloud;
  cloud.header = header;
  sensor_msgs::PointCloud2Modifier mod(cloud);
  mod.setPointCloud2Fields(5, "x", 1, sensor_msgs::PointField::FLOAT32, "y", 1, sensor_msgs::PointField::FLOAT32, "z",
                           1, sensor_msgs::PointField::FLOAT32, "observations", 1, sensor_msgs::PointField::FLOAT32,
                           "moving_probability", 1, sensor_msgs::PointField::FLOAT32);
  const auto& points = map.mapPoints();
  mod.resize(points.size());
  sensor_msgs::PointCloud2Iterator<float> x(cloud, "x"), y(cloud, "y"), z(cloud, "z"), obs(cloud, "observations"),
      prob(cloud, "moving_probability");
  for (const auto& mp : points) {
    *x = static_cast<float>(mp->position().x());
    *y = static_cast<float>(mp->position().y());
    *z = static_cast<float>(mp->position().z());
    *obs = static_cast<float>(mp->numObservations());
    *prob = static_cast<float>(mp->movingProbability());
    ++x, ++y, ++z, ++obs, ++prob;
  }
  return cloud;
}

}  // namespace geoyolo::ros_io
