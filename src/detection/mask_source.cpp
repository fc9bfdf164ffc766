// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/detection/mask_source.h"

#include <yaml-cpp/yaml.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/common/json.h"
#include "geoyolo_slam/io/atomic_file.h"

namespace fs = std::filesystem;

namespace geoyolo::detection {

namespace {

ClassGroup parseGroup(const std::string& g) {
  if (g == "prior_dynamic") return ClassGroup::kPriorDynamic;
  if (g == "movable") return ClassGroup::kMovable;
  return ClassGroup::kStatic;
}

cv::Mat readLabels(const std::string& path) {
  const cv::Mat labels = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (labels.empty()) throw Error("cannot read mask image " + path);
  if (labels.type() != CV_16UC1) throw Error("mask image " + path + " is not a 16-bit label image");
  return labels;
}

YAML::Node readJson(const std::string& path) {
  if (!fs::is_regular_file(path)) throw Error("missing " + path);
  try {
    return YAML::LoadFile(path);  // JSON is valid YAML
  } catch (const YAML::Exception& e) {
    throw Error(path + ": invalid JSON: " + e.what());
  }
}


}  // namespace

OracleMaskSource::OracleMaskSource(const std::string& dir) : dir_(dir) {
  const YAML::Node objects = readJson((fs::path(dir) / "objects.json").string());
  for (const auto& o : objects["instances"]) {
    objects_[o["id"].as<uint16_t>()] = {o["class_name"].as<std::string>(), o["coco_class_id"].as<int>(),
                                        parseGroup(o["group"].as<std::string>())};
  }
  const std::string list = (fs::path(dir) / "masks.txt").string();
  std::ifstream in(list);
  if (!in) throw Error("missing " + list + " (not a synthetic sequence with ground-truth masks?)");
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string stamp, file, entry;
    fields >> stamp >> file;
    auto& flags = moving_[stamp];
    while (fields >> entry) {
      unsigned id = 0, moving = 0, pixels = 0;
      if (std::sscanf(entry.c_str(), "%u:%u:%u", &id, &moving, &pixels) == 3) flags[static_cast<uint16_t>(id)] = moving != 0;
    }
  }
}

Segmentation OracleMaskSource::masksFor(const cv::Mat& bgr, const std::string& rgb_path) {
  const std::string stem = fs::path(rgb_path).stem().string();
  Segmentation seg;
  seg.labels = readLabels((fs::path(dir_) / "masks" / (stem + ".png")).string());
  if (!bgr.empty() && seg.labels.size() != bgr.size()) throw Error("mask of " + rgb_path + " has another size");
  for (const auto& [id, info] : objects_) {
    const cv::Mat m = seg.labels == id;
    const int area = cv::countNonZero(m);
    if (area == 0) continue;
    Instance inst;
    inst.id = id;
    inst.class_id = info.class_id;
    inst.class_name = info.class_name;
    inst.score = 1.0f;
    inst.box = cv::boundingRect(m);
    inst.area = static_cast<uint32_t>(area);
    inst.group = info.group;
    seg.instances.push_back(inst);
  }
  return seg;
}

std::map<uint16_t, bool> OracleMaskSource::movingFlags(const std::string& rgb_path) const {
  const auto it = moving_.find(fs::path(rgb_path).stem().string());
  return it == moving_.end() ? std::map<uint16_t, bool>{} : it->second;
}

FolderMaskSource::FolderMaskSource(const std::string& dir) : dir_(dir) {
  if (!fs::is_directory(dir)) throw Error("mask folder not found: " + dir);
}

Segmentation FolderMaskSource::masksFor(const cv::Mat& bgr, const std::string& rgb_path) {
  const std::string stem = fs::path(rgb_path).stem().string();
  Segmentation seg;
  seg.labels = readLabels((fs::path(dir_) / (stem + ".png")).string());
  if (!bgr.empty() && seg.labels.size() != bgr.size()) throw Error("mask of " + rgb_path + " has another size");
  const YAML::Node j = readJson((fs::path(dir_) / (stem + ".json")).string());
  for (const auto& o : j["instances"]) {
    Instance inst;
    inst.id = o["id"].as<uint16_t>();
    inst.class_id = o["class_id"].as<int>();
    inst.class_name = o["class_name"].as<std::string>();
    inst.score = o["score"].as<float>();
    const auto b = o["box"];
    inst.box = cv::Rect(b[0].as<int>(), b[1].as<int>(), b[2].as<int>(), b[3].as<int>());
    inst.area = o["area"].as<uint32_t>();
    inst.group = parseGroup(o["group"].as<std::string>());
    seg.instances.push_back(inst);
  }
  return seg;
}

std::string instancesJson(const Segmentation& seg) {
  std::string json = "[";
  for (size_t k = 0; k < seg.instances.size(); ++k) {
    const auto& in = seg.instances[k];
    char buf[384];
    std::snprintf(buf, sizeof(buf),
                  "%s{\"id\": %u, \"class_id\": %d, \"class_name\": \"%s\", \"score\": %.4f, \"box\": [%d, %d, %d, %d], "
                  "\"area\": %u, \"group\": \"%s\"}",
                  k ? ", " : "", in.id, in.class_id, jsonEscape(in.class_name).c_str(), in.score, in.box.x, in.box.y,
                  in.box.width, in.box.height, in.area, toString(in.group).c_str());
    json += buf;
  }
  return json + "]";
}

void writeSegmentation(const std::string& dir, const std::string& stem, const Segmentation& seg) {
  io::ensureDirectory(dir);
  const std::string png = (fs::path(dir) / (stem + ".png")).string();
  std::vector<uint8_t> bytes;
  if (!cv::imencode(".png", seg.labels, bytes)) throw Error("cannot encode " + png);
  io::writeFileAtomically(png, std::string(bytes.begin(), bytes.end()));
  io::writeFileAtomically((fs::path(dir) / (stem + ".json")).string(), "{\"instances\": " + instancesJson(seg) + "}\n");
}

}  // namespace geoyolo::detection
