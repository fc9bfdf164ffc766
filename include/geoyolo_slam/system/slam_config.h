// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/mapping/local_mapper.h"
#include "geoyolo_slam/tracking/tracker.h"

namespace geoyolo::system {

/// Every parameter of a run, loaded from one YAML (config/<dataset>.yaml):
/// `camera`, `depth`, `dataset` (camera::CameraConfig) plus `orb`, `tracking`
/// and `mapping`. Keys left out keep the defaults of the structs.
struct SlamConfig {
  camera::CameraConfig camera;
  features::OrbParams orb;
  tracking::TrackingParams tracking;
  mapping::LocalMappingParams mapping;
};

/// Throws geoyolo::Error naming file and key on a bad value.
SlamConfig loadSlamConfig(const std::string& yaml_path);

}  // namespace geoyolo::system
