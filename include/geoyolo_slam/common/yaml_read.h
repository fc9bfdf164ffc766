// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <yaml-cpp/yaml.h>

#include <string>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::yaml {

/// Reads `section[key]` into `value` when present (keeps the default
/// otherwise); throws geoyolo::Error naming `where` and the key on a value of
/// the wrong type.
template <typename T>
void read(const YAML::Node& section, const char* key, T& value, const std::string& where) {
  if (!section || !section[key]) return;
  try {
    value = section[key].as<T>();
  } catch (const YAML::Exception&) {
    throw Error(where + ": key '" + key + "' has the wrong type");
  }
}

inline void requirePositive(double v, const char* key, const std::string& where) {
  if (!(v > 0)) throw Error(where + ": '" + std::string(key) + "' must be positive");
}

}  // namespace geoyolo::yaml
