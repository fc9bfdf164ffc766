// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/common/yaml_read.h"

#include <algorithm>
#include <filesystem>

namespace geoyolo::yaml {

const std::vector<std::string>& knownSections() {
  static const std::vector<std::string> names = {"camera",   "depth",    "dataset", "orb",  "tracking",
                                                 "dynamics", "mapping", "dense",   "place", "loop", "backend", "base",
                                                 // the operator archive's archive.yaml (docs/archive.md)
                                                 "archive", "server", "accounts"};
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

namespace {

constexpr int kMaxBaseDepth = 8;

YAML::Node loadOneFile(const std::string& path) {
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
    if (name == "base") {
      if (!kv.second.IsScalar()) throw Error(path + ": 'base' names one config file");
    } else if (!kv.second.IsNull() && !kv.second.IsMap()) {
      throw Error(path + " " + name + ": the section must be a mapping of keys");
    }
  }
  return root;
}

// The file's bases first, then its own keys over them.
void mergeInto(ConfigFile& out, const std::string& path, std::vector<std::string>& chain) {
  const std::string canonical = std::filesystem::weakly_canonical(path).string();
  if (std::find(chain.begin(), chain.end(), canonical) != chain.end()) {
    throw Error(path + ": its 'base' chain comes back to itself");
  }
  if (static_cast<int>(chain.size()) >= kMaxBaseDepth) throw Error(path + ": more than 8 bases deep");
  chain.push_back(canonical);
  const YAML::Node root = loadOneFile(path);
  if (!root.IsMap()) return;
  if (root["base"]) {
    const std::filesystem::path base(root["base"].as<std::string>());
    const std::filesystem::path resolved = base.is_absolute() ? base : std::filesystem::path(path).parent_path() / base;
    if (!std::filesystem::is_regular_file(resolved)) {
      throw Error(path + ": base config not found: " + resolved.string() +
                  " (a relative base is looked up beside the file; a copied config names its base by an absolute path)");
    }
    mergeInto(out, resolved.string(), chain);
  }
  for (const auto& section : root) {
    const std::string name = section.first.as<std::string>();
    if (name == "base") continue;
    // (No assignment to a Node that refers to one: yaml-cpp would overwrite what it refers to.)
    if (!out.root[name].IsMap()) out.root[name] = YAML::Node(YAML::NodeType::Map);
    YAML::Node merged = out.root[name];
    if (section.second.IsNull()) continue;
    for (const auto& kv : section.second) {
      const std::string key = kv.first.as<std::string>();
      merged[key] = kv.second;
      out.origin[name + "/" + key] = path;
    }
  }
}

}  // namespace

const std::string& ConfigFile::fileOf(const std::string& section, const std::string& key) const {
  const auto it = origin.find(section + "/" + key);
  return it == origin.end() ? path : it->second;
}

ConfigFile loadConfigFile(const std::string& path) {
  ConfigFile file;
  file.path = path;
  file.root = YAML::Node(YAML::NodeType::Map);
  std::vector<std::string> chain;
  mergeInto(file, path, chain);
  return file;
}

Section::Section(const ConfigFile& file, const std::string& name)
    : file_(&file), name_(name), where_(file.path + " " + name) {
  const YAML::Node& root = file.root;
  if (!root.IsMap()) return;
  // A section the file leaves out (a zombie node: assigning it would throw)
  // or leaves empty (`orb:` with nothing under it) reads its defaults.
  const YAML::Node section = root[name];
  if (!section || section.IsNull()) return;
  if (!section.IsMap()) throw Error(where_ + ": the section must be a mapping of keys");
  node_.reset(section);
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
      throw Error(unknownMessage(whereKey(key), "key", key, known_));
    }
  }
}

}  // namespace geoyolo::yaml
