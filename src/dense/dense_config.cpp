// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/dense/dense_config.h"

#include "geoyolo_slam/common/yaml_read.h"

namespace geoyolo::dense {

DenseParams loadDenseParams(const std::string& yaml_path) {
  DenseParams p;
  const yaml::ConfigFile file = yaml::loadConfigFile(yaml_path);
  yaml::Section d(file, "dense");
  const std::string& w = d.where();
  d.read("remove_moving", p.remove_moving);
  d.read("restore", p.restore);
  d.read("drop_undecided_prior_dynamic", p.drop_undecided_prior_dynamic);
  d.read("mask_dilation_px", p.mask_dilation_px, 0, 100);
  d.read("source_keyframes", p.source_keyframes, 0, 1000);
  d.read("max_image_keyframes", p.max_image_keyframes, 1, 100000);
  d.read("max_cloud_keyframes", p.max_cloud_keyframes, 0, 1000000);
  d.read("pixel_step", p.pixel_step, 1, 64);
  d.read("voxel_m", p.voxel_m, 0.001, 10.0);
  d.read("sor_k", p.sor_k, 0, 1000);
  d.read("sor_std", p.sor_std, 0.0, 100.0);
  d.read("octomap", p.octomap);
  d.read("octomap_resolution_m", p.octomap_resolution_m, 0.005, 10.0);
  d.read("carve_cloud", p.carve_cloud);
  RestorationParams& r = p.restoration;
  d.read("multi_view_fill", r.multi_view);
  d.read("interpolate", r.interpolate);
  d.read("lambda_colour", r.lambda_colour, 0.0, 1e6);
  d.read("lambda_depth", r.lambda_depth, 0.0, 1e6);
  d.read("max_search_px", r.max_search_px, 1, 10000);
  d.read("min_depth_m", r.min_depth_m, 0.0, 100.0);
  d.read("max_depth_m", r.max_depth_m, 0.01, 100.0);
  d.finish();
  if (r.min_depth_m >= r.max_depth_m) throw Error(w + ": 'min_depth_m' must be below 'max_depth_m'");
  if (p.max_image_keyframes < p.source_keyframes)
    throw Error(w + ": 'max_image_keyframes' must be at least 'source_keyframes'");
  if (p.max_cloud_keyframes > 0 && p.max_cloud_keyframes < p.max_image_keyframes)
    throw Error(w + ": 'max_cloud_keyframes' must be 0 (no limit) or at least 'max_image_keyframes'");
  return p;
}

camera::Intrinsics intrinsicsOf(const camera::CameraConfig& c) {
  camera::Intrinsics k;
  k.width = c.width, k.height = c.height, k.fx = c.fx, k.fy = c.fy, k.cx = c.cx, k.cy = c.cy;
  return k;
}

}  // namespace geoyolo::dense
