// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <yaml-cpp/yaml.h>

#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::yaml {

/// The top-level sections a GeoYOLO-SLAM config may have (and `base`).
const std::vector<std::string>& knownSections();

/// A config with its bases merged in. `base: FILE` (relative to the file's
/// folder) names a config whose sections this one starts from: each key of
/// the file replaces the base's. The shipped configs hold a camera and what
/// differs for it, over config/algorithm.yaml.
struct ConfigFile {
  YAML::Node root;   ///< the merged sections
  std::string path;  ///< the file asked for
  std::map<std::string, std::string> origin;  ///< "section/key" -> the file it came from

  /// The file that set section/key, or `path` when none did (a default).
  const std::string& fileOf(const std::string& section, const std::string& key) const;
};

/// Loads a config file and its bases: a missing file, invalid YAML, a
/// document that is not a mapping, a top-level section of another name (a
/// misspelt 'trackng:'), a section that is not a mapping or a cycle of bases
/// is a geoyolo::Error naming the file (and the nearest known section).
ConfigFile loadConfigFile(const std::string& path);

/// The known name nearest to `name` (edit distance at most 3), or "".
std::string nearestName(const std::string& name, const std::vector<std::string>& known);

/// One section of a config file whose keys are checked: each read() records
/// its key, and finish() throws on any key of the file that no read() asked
/// for (a misspelt key was silently ignored before), naming the nearest
/// known key. Range checks name the file that set the key, the section and
/// the key.
class Section {
 public:
  Section(const ConfigFile& file, const std::string& name);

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
      throw Error(whereKey(key) + ": key '" + key + "' has the wrong type");
    }
  }

  /// As read(), then the value (read or default) must lie in [lo, hi].
  template <typename T>
  void read(const char* key, T& value, T lo, T hi) {
    read(key, value);
    if (!(value >= lo && value <= hi)) {
      std::ostringstream s;
      s << whereKey(key) << ": '" << key << "' is " << value << ", outside " << lo << " .. " << hi;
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
  /// "FILE SECTION" of the file that set key.
  std::string whereKey(const std::string& key) const { return file_->fileOf(name_, key) + " " + name_; }

  const ConfigFile* file_;
  std::string name_;
  YAML::Node node_;
  std::string where_;
  std::vector<std::string> known_;
};

}  // namespace geoyolo::yaml
