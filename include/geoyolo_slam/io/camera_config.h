// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "geoyolo_slam/camera/camera_config.h"

namespace geoyolo::io {

/// Loads the `camera:`, `depth:` and `dataset:` sections of a YAML config
/// (config/*.yaml). Throws geoyolo::Error naming the file and the key when a
/// key is missing or a value is out of range.
camera::CameraConfig loadCameraConfig(const std::string& yaml_path);

}  // namespace geoyolo::io
