// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/dense/dense_config.h"

#include "geoyolo_slam/common/yaml_read.h"

namespace geoyolo::dense {

DenseParams loadDenseParams(const std::string& yaml_path) {
  DenseParams p;
  YAML::Node root;
  try {
    root = YAML::LoadFile(yaml_path);
  } catch (const YAML::Exception& e) {
    throw Error("cannot read " + yaml_path + ": " + e.what());
  }
  const std::string w = yaml_path + " dense";
  const YAML::Node d = root["dense"];
  using yaml::read;
  read(d, "remove_moving", p.remove_moving, w);
  read(d, "restore", p.restore, w);
  read(d, "drop_undecided_prior_dynamic", p.drop_undecided_prior_dynamic, w);
  read(d, "mask_dilation_px", p.mask_dilation_px, w);
  read(d, "source_keyframes", p.source_keyframes, w);
  read(d, "max_image_keyframes", p.max_image_keyframes, w);
  read(d, "pixel_step", p.pixel_step, w);
  read(d, "voxel_m", p.voxel_m, w);
  read(d, "sor_k", p.sor_k, w);
  read(d, "sor_std", p.sor_std, w);
  read(d, "octomap", p.octomap, w);
  read(d, "octomap_resolution_m", p.octomap_resolution_m, w);
  read(d, "carve_cloud", p.carve_cloud, w);
  RestorationParams& r = p.restoration;
  read(d, "multi_view_fill", r.multi_view, w);
  read(d, "interpolate", r.interpolate, w);
  read(d, "lambda_colour", r.lambda_colour, w);
  read(d, "lambda_depth", r.lambda_depth, w);
  read(d, "max_search_px", r.max_search_px, w);
  read(d, "min_depth_m", r.min_depth_m, w);
  read(d, "max_depth_m", r.max_depth_m, w);
  yaml::requirePositive(p.voxel_m, "voxel_m", w);
  yaml::requirePositive(p.octomap_resolution_m, "octomap_resolution_m", w);
  yaml::requirePositive(p.pixel_step, "pixel_step", w);
  yaml::requirePositive(r.max_depth_m, "max_depth_m", w);
  if (r.lambda_colour < 0 || r.lambda_depth < 0) throw Error(w + ": lambda_colour and lambda_depth must be >= 0");
  if (p.max_image_keyframes < p.source_keyframes)
    throw Error(w + ": 'max_image_keyframes' must be at least 'source_keyframes'");
  return p;
}

Intrinsics intrinsicsOf(const io::CameraConfig& c) {
  Intrinsics k;
  k.width = c.width, k.height = c.height, k.fx = c.fx, k.fy = c.fy, k.cx = c.cx, k.cy = c.cy;
  return k;
}

DenseKeyFrameInput keyFrameInput(const tracking::TrackingResult& r, double stamp, const cv::Mat& bgr,
                                 const cv::Mat& depth_m, const cv::Mat& labels) {
  DenseKeyFrameInput in;
  in.id = r.keyframe_id;
  in.stamp = stamp;
  in.T_wc = r.T_wc;
  in.bgr = bgr;
  in.depth_m = depth_m;
  in.labels = labels;
  in.objects = r.objects;
  return in;
}

}  // namespace geoyolo::dense
