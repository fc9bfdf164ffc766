// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/mapping/map_file.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <sstream>

#include "geoyolo_slam/common/binary_io.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/atomic_file.h"

namespace geoyolo::mapping {
namespace {

using binary::put;

constexpr char kMagic[8] = {'G', 'Y', 'M', 'A', 'P', '\0', '\0', '\n'};
constexpr size_t kDescriptorBytes = 32;

void putPose(std::string& out, const Eigen::Isometry3d& T) {
  const Eigen::Matrix<double, 3, 4> m = T.matrix().topRows<3>();
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 3; ++r) put(out, m(r, c));
}

Eigen::Isometry3d getPose(binary::Reader& in) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 3; ++r) T.matrix()(r, c) = in.get<double>();
  return T;
}

void putVector3(std::string& out, const Eigen::Vector3d& v) {
  for (int k = 0; k < 3; ++k) put(out, v[k]);
}

Eigen::Vector3d getVector3(binary::Reader& in) {
  Eigen::Vector3d v;
  for (int k = 0; k < 3; ++k) v[k] = in.get<double>();
  return v;
}

void putString(std::string& out, const std::string& s) {
  put(out, static_cast<uint64_t>(s.size()));
  out += s;
}

std::string getString(binary::Reader& in) {
  std::string s(in.count(1), '\0');
  in.bytes(reinterpret_cast<uint8_t*>(s.data()), s.size());
  return s;
}

template <class T>
void putArray(std::string& out, const std::vector<T>& v) {
  put(out, static_cast<uint64_t>(v.size()));
  if (!v.empty()) out.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

template <class T>
std::vector<T> getArray(binary::Reader& in) {
  std::vector<T> v(in.count(sizeof(T)));
  if (!v.empty()) in.bytes(reinterpret_cast<uint8_t*>(v.data()), v.size() * sizeof(T));
  return v;
}

void putHeader(std::string& out, const MapFileHeader& h) {
  put(out, h.width);
  put(out, h.height);
  for (double v : {h.fx, h.fy, h.cx, h.cy}) put(out, v);
  for (double v : h.distortion) put(out, v);
  put(out, h.orb_levels);
  put(out, h.orb_scale_factor);
  put(out, h.vocabulary_checksum);
  put(out, h.saved_at);
}

MapFileHeader getHeader(binary::Reader& in) {
  MapFileHeader h;
  h.width = in.get<int32_t>();
  h.height = in.get<int32_t>();
  h.fx = in.get<double>();
  h.fy = in.get<double>();
  h.cx = in.get<double>();
  h.cy = in.get<double>();
  for (double& v : h.distortion) v = in.get<double>();
  h.orb_levels = in.get<int32_t>();
  h.orb_scale_factor = in.get<double>();
  h.vocabulary_checksum = in.get<uint64_t>();
  h.saved_at = in.get<double>();
  return h;
}

void putFeatures(std::string& out, const features::FeatureSet& f) {
  const size_t n = f.keypoints.size();
  put(out, static_cast<uint64_t>(n));
  for (const cv::KeyPoint& k : f.keypoints) {
    for (float v : {k.pt.x, k.pt.y, k.size, k.angle, k.response}) put(out, v);
    put(out, static_cast<int32_t>(k.octave));
  }
  putArray(out, f.points);
  for (size_t i = 0; i < n; ++i) out.append(reinterpret_cast<const char*>(f.descriptor(i)), kDescriptorBytes);
  putArray(out, f.depth);
  putArray(out, f.instance);
  putArray(out, f.boundary);
  putArray(out, f.excluded);
}

features::FeatureSet getFeatures(binary::Reader& in) {
  features::FeatureSet f;
  const size_t n = in.count(5 * sizeof(float) + sizeof(int32_t));
  f.keypoints.resize(n);
  for (cv::KeyPoint& k : f.keypoints) {
    k.pt.x = in.get<float>();
    k.pt.y = in.get<float>();
    k.size = in.get<float>();
    k.angle = in.get<float>();
    k.response = in.get<float>();
    k.octave = in.get<int32_t>();
  }
  f.points = getArray<cv::Point2f>(in);
  in.need(n * kDescriptorBytes);  // n fit as keypoints (count), so this does not overflow
  f.descriptors.create(static_cast<int>(n), static_cast<int>(kDescriptorBytes), CV_8U);
  for (size_t i = 0; i < n; ++i) in.bytes(f.descriptors.ptr<uint8_t>(static_cast<int>(i)), kDescriptorBytes);
  f.depth = getArray<float>(in);
  f.instance = getArray<uint16_t>(in);
  f.boundary = getArray<uint16_t>(in);
  f.excluded = getArray<uint8_t>(in);
  return f;
}

void putObject(std::string& out, const map::TrackedObject& o) {
  put(out, o.label);
  put(out, static_cast<int32_t>(o.track_id));
  putString(out, o.class_name);
  put(out, o.group);
  for (int v : {o.box.x, o.box.y, o.box.width, o.box.height}) put(out, static_cast<int32_t>(v));
  put(out, static_cast<uint8_t>(o.state));
  put(out, o.outlier_ratio);
  put(out, o.frame_id);
  put(out, o.velocity.x);
  put(out, o.velocity.y);
}

map::TrackedObject getObject(binary::Reader& in) {
  map::TrackedObject o;
  o.label = in.get<uint16_t>();
  o.track_id = in.get<int32_t>();
  o.class_name = getString(in);
  o.group = in.get<uint8_t>();
  o.box.x = in.get<int32_t>();
  o.box.y = in.get<int32_t>();
  o.box.width = in.get<int32_t>();
  o.box.height = in.get<int32_t>();
  const uint8_t state = in.get<uint8_t>();
  if (state > static_cast<uint8_t>(map::MotionState::kMoving)) throw Error("bad object motion state " + std::to_string(state));
  o.state = static_cast<map::MotionState>(state);
  o.outlier_ratio = in.get<double>();
  o.frame_id = in.get<uint64_t>();
  o.velocity.x = in.get<float>();
  o.velocity.y = in.get<float>();
  return o;
}

std::string payloadOf(const MapFileHeader& header, const MapSnapshot& snap) {
  std::string out;
  putHeader(out, header);
  put(out, static_cast<uint64_t>(snap.keyframes.size()));
  for (size_t k = 0; k < snap.keyframes.size(); ++k) {
    const KeyFramePacket& p = snap.keyframes[k];
    put(out, p.id);
    put(out, p.frame_id);
    put(out, p.stamp);
    putPose(out, p.T_cw);
    put(out, static_cast<uint8_t>(p.anchor));
    putFeatures(out, p.features);
    putArray(out, p.point_ids);
    put(out, static_cast<uint64_t>(p.objects.size()));
    for (const map::TrackedObject& o : p.objects) putObject(out, o);
    const MapSnapshot::Graph& g = snap.graph.at(k);
    put(out, g.parent);
    put(out, static_cast<uint8_t>(g.culled));
    putPose(out, g.T_cp);
    put(out, static_cast<uint64_t>(g.connections.size()));
    for (const auto& [id, w] : g.connections) {
      put(out, id);
      put(out, static_cast<int32_t>(w));
    }
  }
  put(out, static_cast<uint64_t>(snap.points.size()));
  for (size_t k = 0; k < snap.points.size(); ++k) {
    const PointState& s = snap.points[k];
    put(out, s.id);
    put(out, s.reference_kf);
    putVector3(out, s.position);
    putVector3(out, s.normal);
    put(out, s.min_distance);
    put(out, s.max_distance);
    out.append(reinterpret_cast<const char*>(s.descriptor.data()), kDescriptorBytes);
    const PointStatus& st = snap.statuses.at(k);
    put(out, static_cast<int32_t>(st.visible));
    put(out, static_cast<int32_t>(st.found));
    put(out, st.moving_probability);
    put(out, st.flags);
    put(out, snap.first_keyframes.at(k));
  }
  return out;
}

MapSnapshot snapshotOf(binary::Reader& in) {
  MapSnapshot snap;
  // The smallest keyframe and point records bound the counts.
  const size_t nk = in.count(8 + 8 + 8 + 96 + 1);
  snap.keyframes.resize(nk);
  snap.graph.resize(nk);
  for (size_t k = 0; k < nk; ++k) {
    KeyFramePacket& p = snap.keyframes[k];
    p.id = in.get<uint64_t>();
    p.frame_id = in.get<uint64_t>();
    p.stamp = in.get<double>();
    p.T_cw = getPose(in);
    p.anchor = in.get<uint8_t>() != 0;
    p.features = getFeatures(in);
    p.point_ids = getArray<int64_t>(in);
    const size_t no = in.count(40);
    p.objects.reserve(no);
    for (size_t o = 0; o < no; ++o) p.objects.push_back(getObject(in));
    MapSnapshot::Graph& g = snap.graph[k];
    g.parent = in.get<uint64_t>();
    g.culled = in.get<uint8_t>() != 0;
    g.T_cp = getPose(in);
    const size_t nc = in.count(12);
    g.connections.reserve(nc);
    for (size_t c = 0; c < nc; ++c) {
      const uint64_t id = in.get<uint64_t>();
      g.connections.emplace_back(id, in.get<int32_t>());
    }
  }
  const size_t np = in.count(8 + 8 + 48 + 8 + kDescriptorBytes + 8 + 8 + 1 + 8);
  snap.points.resize(np);
  snap.statuses.resize(np);
  snap.first_keyframes.resize(np);
  for (size_t k = 0; k < np; ++k) {
    PointState& s = snap.points[k];
    s.id = in.get<uint64_t>();
    s.reference_kf = in.get<uint64_t>();
    s.position = getVector3(in);
    s.normal = getVector3(in);
    s.min_distance = in.get<float>();
    s.max_distance = in.get<float>();
    in.bytes(s.descriptor.data(), kDescriptorBytes);
    PointStatus& st = snap.statuses[k];
    st.id = s.id;
    st.visible = in.get<int32_t>();
    st.found = in.get<int32_t>();
    st.moving_probability = in.get<double>();
    st.flags = in.get<uint8_t>();
    snap.first_keyframes[k] = in.get<uint64_t>();
  }
  return snap;
}

bool near(double a, double b) { return std::abs(a - b) <= 1e-6 * std::max(1.0, std::abs(b)); }

}  // namespace

MapFileHeader mapFileHeader(const camera::CameraConfig& camera, const features::ScaleInfo& scales,
                            uint64_t vocabulary_checksum) {
  MapFileHeader h;
  h.width = camera.width;
  h.height = camera.height;
  h.fx = camera.fx;
  h.fy = camera.fy;
  h.cx = camera.cx;
  h.cy = camera.cy;
  h.distortion = camera.distortion;
  h.orb_levels = scales.levels;
  h.orb_scale_factor = scales.scale_factor;
  h.vocabulary_checksum = vocabulary_checksum;
  h.saved_at = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  return h;
}

size_t saveMapFile(const std::string& path, const MapFileHeader& header, const MapSnapshot& snapshot) {
  const std::string file = binary::framed(kMagic, kMapFileVersion, payloadOf(header, snapshot));
  io::writeFileAtomically(path, file);
  return file.size();
}

MapFile loadMapFile(const std::string& path) {
  const std::string body =
      binary::readFramed(path, kMagic, kMapFileVersion, "map", "`scripts/geoyolo run ... --save-map FILE`");
  MapFile m;
  m.bytes = body.size() + sizeof(kMagic) + sizeof(uint32_t) + 2 * sizeof(uint64_t);
  binary::Reader in(body, 0, path + ": map file");
  try {
    m.header = getHeader(in);
    m.snapshot = snapshotOf(in);
  } catch (const Error& e) {
    const std::string what = e.what();
    throw Error(what.rfind(path, 0) == 0 ? what : path + ": " + what);
  }
  if (in.left() != 0) throw Error(path + ": map file has " + std::to_string(in.left()) + " bytes after its points");
  return m;
}

std::string checkMapFileCompatible(const MapFileHeader& saved, const MapFileHeader& current, const std::string& path) {
  auto describe = [](const MapFileHeader& h) {
    std::ostringstream s;
    s << h.width << "x" << h.height << " fx " << h.fx << " fy " << h.fy << " cx " << h.cx << " cy " << h.cy
      << " distortion";
    for (double d : h.distortion) s << " " << d;
    return s.str();
  };
  bool same_camera = saved.width == current.width && saved.height == current.height && near(saved.fx, current.fx) &&
                     near(saved.fy, current.fy) && near(saved.cx, current.cx) && near(saved.cy, current.cy);
  for (size_t k = 0; k < saved.distortion.size(); ++k) same_camera = same_camera && near(saved.distortion[k], current.distortion[k]);
  if (!same_camera)
    throw Error(path + ": the map was saved with another camera (" + describe(saved) + ") than this run's (" +
                describe(current) + ")");
  if (saved.orb_levels != current.orb_levels || !near(saved.orb_scale_factor, current.orb_scale_factor))
    throw Error(path + ": the map was saved with an ORB pyramid of " + std::to_string(saved.orb_levels) +
                " levels, scale " + std::to_string(saved.orb_scale_factor) + "; this run uses " +
                std::to_string(current.orb_levels) + " levels, scale " + std::to_string(current.orb_scale_factor));
  if (saved.vocabulary_checksum != current.vocabulary_checksum) {
    if (current.vocabulary_checksum == 0) return "this run has no vocabulary: relocalization in the saved map tries its newest keyframes only";
    return "the map was saved with another vocabulary; its keyframe database is rebuilt with this run's";
  }
  return "";
}

}  // namespace geoyolo::mapping
