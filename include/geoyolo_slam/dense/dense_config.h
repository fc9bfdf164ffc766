// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/io/camera_config.h"

namespace geoyolo::dense {

/// Reads the optional `dense:` section of a config YAML (defaults for every
/// key left out). Throws geoyolo::Error naming the file and key on bad values.
DenseParams loadDenseParams(const std::string& yaml_path);

camera::Intrinsics intrinsicsOf(const camera::CameraConfig& camera);

}  // namespace geoyolo::dense
