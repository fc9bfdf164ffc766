// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/system/slam_config.h"

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/common/yaml_read.h"

namespace geoyolo::system {

using yaml::read;
using yaml::requirePositive;

SlamConfig loadSlamConfig(const std::string& path) {
  SlamConfig c;
  c.camera = io::loadCameraConfig(path);  // validates the file and the camera sections
  const YAML::Node root = YAML::LoadFile(path);

  const std::string wo = path + " orb";
  const YAML::Node orb = root["orb"];
  read(orb, "n_features", c.orb.n_features, wo);
  read(orb, "scale_factor", c.orb.scale_factor, wo);
  read(orb, "n_levels", c.orb.n_levels, wo);
  read(orb, "fast_threshold_high", c.orb.fast_threshold_high, wo);
  read(orb, "fast_threshold_low", c.orb.fast_threshold_low, wo);
  requirePositive(c.orb.n_features, "n_features", wo);
  if (!(c.orb.scale_factor > 1.0)) throw Error(wo + ": 'scale_factor' must be > 1");
  if (c.orb.n_levels < 1 || c.orb.n_levels > 16) throw Error(wo + ": 'n_levels' must be in 1..16");

  const std::string wt = path + " tracking";
  const YAML::Node tr = root["tracking"];
  read(tr, "min_init_features", c.tracking.min_init_features, wt);
  read(tr, "motion_search_radius_px", c.tracking.motion_search_radius_px, wt);
  read(tr, "local_map_radius_px", c.tracking.local_map_radius_px, wt);
  read(tr, "min_inliers", c.tracking.min_inliers, wt);
  read(tr, "min_inliers_after_reloc", c.tracking.min_inliers_after_reloc, wt);
  read(tr, "provisional_points_frames", c.tracking.provisional_points_frames, wt);
  read(tr, "close_depth_m", c.tracking.close_depth_m, wt);
  read(tr, "max_frames_between_keyframes", c.tracking.max_frames_between_keyframes, wt);
  read(tr, "min_frames_between_keyframes", c.tracking.min_frames_between_keyframes, wt);
  read(tr, "keyframe_ref_ratio", c.tracking.keyframe_ref_ratio, wt);
  read(tr, "lockstep_mapping_busy_frames", c.tracking.lockstep_mapping_busy_frames, wt);
  read(tr, "min_new_points", c.tracking.min_new_points, wt);
  read(tr, "relocalization_candidates", c.tracking.relocalization_candidates, wt);
  requirePositive(c.tracking.close_depth_m, "close_depth_m", wt);
  requirePositive(c.tracking.motion_search_radius_px, "motion_search_radius_px", wt);

  const std::string wd = path + " dynamics";
  const YAML::Node dy = root["dynamics"];
  std::string mode = tracking::toString(c.tracking.dynamics_mode);
  read(dy, "mode", mode, wd);
  c.tracking.dynamics_mode = tracking::parseDynamicsMode(mode);
  auto& d = c.tracking.dynamics;
  read(dy, "epipolar_thresh_sigma", d.epipolar_thresh_sigma, wd);
  read(dy, "depth_thresh_sigma", d.depth_thresh_sigma, wd);
  read(dy, "reprojection_thresh_sigma", d.reprojection_thresh_sigma, wd);
  read(dy, "instance_outlier_ratio", d.instance_outlier_ratio, wd);
  read(dy, "min_matches", d.min_matches, wd);
  read(dy, "mutual_matches", d.mutual_matches, wd);
  read(dy, "min_moving_outliers", d.min_moving_outliers, wd);
  read(dy, "alpha", d.alpha, wd);
  read(dy, "beta", d.beta, wd);
  read(dy, "moving_threshold", d.moving_threshold, wd);
  read(dy, "window_frames", d.window_frames, wd);
  read(dy, "check_interval_frames", d.check_interval_frames, wd);
  read(dy, "min_gap_frames", d.min_gap_frames, wd);
  read(dy, "mask_margin_px", d.mask_margin_px, wd);
  if (!(d.alpha > 0.5 && d.alpha < 1 && d.beta > 0.5 && d.beta < 1)) throw Error(wd + ": alpha and beta must be in (0.5, 1)");

  const std::string wm = path + " mapping";
  const YAML::Node mp = root["mapping"];
  read(mp, "triangulation_neighbours", c.mapping.triangulation_neighbours, wm);
  read(mp, "fusion_radius_px", c.mapping.fusion_radius_px, wm);
  read(mp, "redundancy_ratio", c.mapping.redundancy_ratio, wm);
  read(mp, "bundle_adjustment", c.mapping.bundle_adjustment, wm);
  read(mp, "ba_threads", c.mapping.ba.threads, wm);
  read(mp, "ba_max_local_keyframes", c.mapping.ba.max_local_keyframes, wm);
  read(mp, "ba_max_fixed_keyframes", c.mapping.ba.max_fixed_keyframes, wm);
  c.mapping.close_depth_m = c.tracking.close_depth_m;
  return c;
}

}  // namespace geoyolo::system
