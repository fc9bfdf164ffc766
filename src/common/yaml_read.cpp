// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/common/yaml_read.h"

#include <algorithm>
#include <filesystem>

namespace geoyolo::yaml {

const std::vector<std::string>& knownSections() {
  static const std::vector<std::string> names = {"camera", "depth",    "dataset", "orb",
                                                 "tracking", "dynamics", "mapping", "dense"};
  return names;
}

namespace {

size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

std::string unknownMessage(const std::string& where, const char* what, const std::string& name,
                           const std::vector<std::string>& known) {
  std::string msg = where + ": unknown " + what + " '" + name + "'";
  const std::string near = nearestName(name, known);
  if (!near.empty()) msg += " (did you mean '" + near + "'?)";
  return msg;
}

}  // namespace

std::string nearestName(const std::string& name, const std::vector<std::string>& known) {
  std::string best;
  size_t best_d = 4;
  for (const std::string& k : known) {
    const size_t d = editDistance(name, k);
    if (d < best_d) best_d = d, best = k;
  }
  return best;
}

YAML::Node loadConfigFile(const std::string& path) {
  if (!std::filesystem::is_regular_file(path)) throw Error("config file not found: " + path);
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    throw Error(path + ": invalid YAML: " + e.what());
  }
  if (root.IsNull()) return root;
  if (!root.IsMap()) throw Error(path + ": a config is a mapping of sections (camera:, tracking:, ...)");
  for (const auto& kv : root) {
    const std::string name = kv.first.as<std::string>();
    const auto& known = knownSections();
    if (std::find(known.begin(), known.end(), name) == known.end()) {
      throw Error(unknownMessage(path, "section", name, known));
    }
  }
  return root;
}

Section::Section(const YAML::Node& root, const std::string& name, const std::string& path)
    : where_(path + " " + name) {
  if (root && root.IsMap()) node_ = root[name];
  if (node_ && node_.IsNull()) node_ = YAML::Node();  // `orb:` with nothing under it
  if (node_ && !node_.IsMap()) throw Error(where_ + ": the section must be a mapping of keys");
}

bool Section::has(const char* key) {
  known_.emplace_back(key);
  const YAML::Node& n = node_;
  return n && n[key];
}

void Section::finish() const {
  if (!node_) return;
  for (const auto& kv : node_) {
    const std::string key = kv.first.as<std::string>();
    if (std::find(known_.begin(), known_.end(), key) == known_.end()) {
      throw Error(unknownMessage(where_, "key", key, known_));
    }
  }
}

}  // namespace geoyolo::yaml
