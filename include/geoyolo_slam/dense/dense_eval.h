// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <vector>

#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/synth/renderer.h"
#include "geoyolo_slam/synth/scene.h"

namespace geoyolo::dense {

/// Dense-map quality against the synthetic scene's exact geometry (issue 6).
struct DenseMetrics {
  size_t points = 0;
  size_t ghosts = 0;
  double ghost_ratio = 0;       ///< points inside the volume swept by moving objects, off every static surface
  double accuracy_mean_m = 0;   ///< mean distance of all points to the nearest static surface
  double accuracy_median_m = 0;
  size_t hidden_samples = 0;    ///< static surface samples the moving objects hid in some keyframe
  double completeness = 0;      ///< fraction of those with a map point within completeness_radius_m
};

struct DenseEvalOptions {
  double ghost_margin_m = 0.02;        ///< moving boxes grown by this much
  double static_tolerance_m = 0.03;    ///< a point this close to a static surface is not a ghost
  double completeness_radius_m = 0.03;
  double max_depth_m = 4.0;            ///< hidden samples beyond it are not expected in the map
  int sample_step_px = 4;
};

/// Distance from a point to the surface of a box (solid or room shell).
double distanceToBoxSurface(const synth::Box& box, const Eigen::Vector3d& p);
bool insideBox(const synth::Box& box, const Eigen::Vector3d& p, double margin);

/// `cloud_world` must be in the scene's world frame (align the map first).
/// `frame_times` (scene seconds) sample the swept volume; `keyframe_times`
/// are the views whose hidden background completeness is measured.
DenseMetrics evaluateSyntheticMap(const Cloud& cloud_world, const synth::SyntheticScene& scene,
                                  const std::vector<double>& frame_times, const std::vector<double>& keyframe_times,
                                  const camera::Intrinsics& K, const DenseEvalOptions& options = {});

}  // namespace geoyolo::dense
