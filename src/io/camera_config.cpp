// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/io/camera_config.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::io {

bool CameraConfig::hasDistortion() const {
  for (double d : distortion) {
    if (d != 0.0) return true;
  }
  return false;
}

DepthEncoding parseDepthEncoding(const std::string& text) {
  if (text == "16UC1" || text == "mono16") return DepthEncoding::kUInt16Scaled;
  if (text == "32FC1") return DepthEncoding::kFloat32Metres;
  throw Error("unknown depth encoding '" + text + "' (expected 16UC1 or 32FC1)");
}

std::string toString(DepthEncoding encoding) {
  return encoding == DepthEncoding::kUInt16Scaled ? "16UC1" : "32FC1";
}

namespace {

template <typename T>
T required(const YAML::Node& section, const std::string& key, const std::string& where) {
  const YAML::Node node = section[key];
  if (!node) throw Error(where + ": missing key '" + key + "'");
  try {
    return node.as<T>();
  } catch (const YAML::Exception&) {
    throw Error(where + ": key '" + key + "' has the wrong type");
  }
}

template <typename T>
T optional(const YAML::Node& section, const std::string& key, T fallback,
           const std::string& where) {
  if (!section || !section[key]) return fallback;
  return required<T>(section, key, where);
}

}  // namespace

CameraConfig loadCameraConfig(const std::string& yaml_path) {
  if (!std::filesystem::is_regular_file(yaml_path)) {
    throw Error("config file not found: " + yaml_path);
  }
  YAML::Node root;
  try {
    root = YAML::LoadFile(yaml_path);
  } catch (const YAML::Exception& e) {
    throw Error(yaml_path + ": invalid YAML: " + e.what());
  }
  const YAML::Node cam = root["camera"];
  if (!cam) throw Error(yaml_path + ": missing section 'camera'");
  const std::string where = yaml_path + " camera";

  CameraConfig c;
  c.name = optional<std::string>(cam, "name", std::filesystem::path(yaml_path).stem(), where);
  c.width = required<int>(cam, "width", where);
  c.height = required<int>(cam, "height", where);
  c.fx = required<double>(cam, "fx", where);
  c.fy = required<double>(cam, "fy", where);
  c.cx = required<double>(cam, "cx", where);
  c.cy = required<double>(cam, "cy", where);
  c.fps = optional<double>(cam, "fps", 30.0, where);
  if (cam["distortion"]) {
    const auto d = required<std::vector<double>>(cam, "distortion", where);
    if (d.size() != 4 && d.size() != 5) {
      throw Error(where + ": 'distortion' needs 4 or 5 values (k1 k2 p1 p2 [k3])");
    }
    for (size_t i = 0; i < d.size(); ++i) c.distortion[i] = d[i];
  }
  if (c.width <= 0 || c.height <= 0) throw Error(where + ": width and height must be positive");
  if (!(c.fx > 0 && c.fy > 0)) throw Error(where + ": fx and fy must be positive");
  if (!(c.fps > 0)) throw Error(where + ": fps must be positive");

  const YAML::Node depth = root["depth"];
  const std::string dwhere = yaml_path + " depth";
  c.depth.encoding =
      parseDepthEncoding(optional<std::string>(depth, "encoding", "16UC1", dwhere));
  c.depth.factor = optional<double>(depth, "factor", 5000.0, dwhere);
  c.depth.max_depth_m = optional<double>(depth, "max_depth_m", 0.0, dwhere);
  if (!(c.depth.factor > 0)) throw Error(dwhere + ": 'factor' must be positive");
  if (c.depth.max_depth_m < 0) throw Error(dwhere + ": 'max_depth_m' must be >= 0");

  const YAML::Node dataset = root["dataset"];
  const std::string swhere = yaml_path + " dataset";
  c.max_association_dt_s = optional<double>(dataset, "max_association_dt_s", 0.02, swhere);
  c.groundtruth_frame = optional<std::string>(dataset, "groundtruth_frame", "camera", swhere);
  if (c.groundtruth_frame != "camera" && c.groundtruth_frame != "bonn_marker") {
    throw Error(swhere + ": 'groundtruth_frame' must be camera or bonn_marker");
  }
  if (!(c.max_association_dt_s > 0)) {
    throw Error(swhere + ": 'max_association_dt_s' must be positive");
  }
  return c;
}

}  // namespace geoyolo::io
