// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <yaml-cpp/yaml.h>

#include <sstream>
#include <string>
#include <vector>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::yaml {

/// The top-level sections a GeoYOLO-SLAM config may have.
const std::vector<std::string>& knownSections();

/// Loads a config file: a missing file, invalid YAML, a document that is not
/// a mapping or a top-level section of another name (a misspelt 'trackng:')
/// is a geoyolo::Error naming the file (and the nearest known section).
YAML::Node loadConfigFile(const std::string& path);

/// The known name nearest to `name` (edit distance at most 3), or "".
std::string nearestName(const std::string& name, const std::vector<std::string>& known);

/// One section of a config file whose keys are checked: each read() records
/// its key, and finish() throws on any key of the file that no read() asked
/// for (a misspelt key was silently ignored before), naming the nearest
/// known key. Range checks name the file, section and key.
class Section {
 public:
  Section(const YAML::Node& root, const std::string& name, const std::string& path);

  bool present() const { return static_cast<bool>(node_); }
  bool has(const char* key);
  const std::string& where() const { return where_; }

  /// `value` = section[key] when present (the default stays otherwise).
  template <typename T>
  void read(const char* key, T& value) {
    known_.emplace_back(key);
    const YAML::Node& n = node_;  // const access: a missing key is never inserted
    if (!n || !n[key]) return;
    try {
      value = n[key].as<T>();
    } catch (const YAML::Exception&) {
      throw Error(where_ + ": key '" + key + "' has the wrong type");
    }
  }

  /// As read(), then the value (read or default) must lie in [lo, hi].
  template <typename T>
  void read(const char* key, T& value, T lo, T hi) {
    read(key, value);
    if (!(value >= lo && value <= hi)) {
      std::ostringstream s;
      s << where_ << ": '" << key << "' is " << value << ", outside " << lo << " .. " << hi;
      throw Error(s.str());
    }
  }

  /// section[key], which must be there.
  template <typename T>
  T required(const char* key) {
    if (!has(key)) throw Error(where_ + ": missing key '" + key + "'");
    T value{};
    read(key, value);
    return value;
  }

  /// Throws on keys of the section that were never read.
  void finish() const;

 private:
  YAML::Node node_;
  std::string where_;
  std::vector<std::string> known_;
};

}  // namespace geoyolo::yaml
