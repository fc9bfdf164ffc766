// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/io/camera_config.h"

#include <filesystem>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/common/yaml_read.h"

namespace geoyolo::io {

using camera::CameraConfig;

CameraConfig loadCameraConfig(const std::string& yaml_path) {
  const yaml::ConfigFile file = yaml::loadConfigFile(yaml_path);
  yaml::Section cam(file, "camera");
  if (!cam.present()) throw Error(yaml_path + ": missing section 'camera'");
  const std::string& where = cam.where();

  CameraConfig c;
  c.name = std::filesystem::path(yaml_path).stem();
  cam.read("name", c.name);
  c.width = cam.required<int>("width");
  c.height = cam.required<int>("height");
  c.fx = cam.required<double>("fx");
  c.fy = cam.required<double>("fy");
  c.cx = cam.required<double>("cx");
  c.cy = cam.required<double>("cy");
  cam.read("fps", c.fps);
  if (cam.has("distortion")) {
    const auto d = cam.required<std::vector<double>>("distortion");
    if (d.size() != 4 && d.size() != 5) {
      throw Error(where + ": 'distortion' needs 4 or 5 values (k1 k2 p1 p2 [k3])");
    }
    for (size_t i = 0; i < d.size(); ++i) c.distortion[i] = d[i];
  }
  cam.finish();
  camera::checkIntrinsics(c, where);
  if (!(c.fps > 0)) throw Error(where + ": fps must be positive");

  yaml::Section depth(file, "depth");
  std::string encoding = "16UC1";
  depth.read("encoding", encoding);
  try {
    c.depth.encoding = camera::parseDepthEncoding(encoding);
  } catch (const Error& e) {
    throw Error(depth.where() + ": " + e.what());
  }
  depth.read("factor", c.depth.factor);
  depth.read("max_depth_m", c.depth.max_depth_m);
  depth.finish();
  if (!(c.depth.factor > 0)) throw Error(depth.where() + ": 'factor' must be positive");
  if (c.depth.max_depth_m < 0) throw Error(depth.where() + ": 'max_depth_m' must be >= 0");

  yaml::Section dataset(file, "dataset");
  dataset.read("max_association_dt_s", c.max_association_dt_s);
  dataset.read("groundtruth_frame", c.groundtruth_frame);
  dataset.finish();
  if (c.groundtruth_frame != "camera" && c.groundtruth_frame != "bonn_marker") {
    throw Error(dataset.where() + ": 'groundtruth_frame' must be camera or bonn_marker");
  }
  if (!(c.max_association_dt_s > 0)) {
    throw Error(dataset.where() + ": 'max_association_dt_s' must be positive");
  }
  return c;
}

}  // namespace geoyolo::io
