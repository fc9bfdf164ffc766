// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/detection/segmentation.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <filesystem>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::detection {

std::string toString(ClassGroup g) {
  switch (g) {
    case ClassGroup::kStatic: return "static";
    case ClassGroup::kMovable: return "movable";
    case ClassGroup::kPriorDynamic: return "prior_dynamic";
  }
  return "static";
}

const std::vector<std::string>& cocoClassNames() {
  static const std::vector<std::string> names = {
      "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat", "traffic light",
      "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog", "horse", "sheep", "cow",
      "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella", "handbag", "tie", "suitcase", "frisbee",
      "skis", "snowboard", "sports ball", "kite", "baseball bat", "baseball glove", "skateboard", "surfboard",
      "tennis racket", "bottle", "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple",
      "sandwich", "orange", "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch",
      "potted plant", "bed", "dining table", "toilet", "tv", "laptop", "mouse", "remote", "keyboard", "cell phone",
      "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors", "teddy bear",
      "hair drier", "toothbrush"};
  return names;
}

ClassGroups::ClassGroups()
    : prior_dynamic_{"person", "bird", "cat", "dog", "horse", "sheep", "cow", "elephant", "bear", "zebra", "giraffe"},
      movable_{"chair", "bottle", "cup", "book", "laptop", "backpack", "umbrella", "handbag", "suitcase",
               "sports ball", "wine glass", "bowl", "mouse", "remote", "keyboard", "cell phone", "teddy bear",
               "potted plant", "vase", "scissors", "bicycle"} {}

ClassGroups ClassGroups::fromYaml(const std::string& path) {
  if (!std::filesystem::is_regular_file(path)) throw Error("class group file not found: " + path);
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    throw Error(path + ": invalid YAML: " + e.what());
  }
  ClassGroups g;
  g.prior_dynamic_.clear();
  g.movable_.clear();
  const auto& names = cocoClassNames();
  auto readList = [&](const char* key, std::set<std::string>& out) {
    if (!root[key]) return;
    for (const auto& n : root[key]) {
      const std::string name = n.as<std::string>();
      if (std::find(names.begin(), names.end(), name) == names.end() && name != "box") {
        throw Error(path + ": '" + std::string(key) + "' lists unknown class '" + name + "'");
      }
      out.insert(name);
    }
  };
  readList("prior_dynamic", g.prior_dynamic_);
  readList("movable", g.movable_);
  return g;
}

ClassGroup ClassGroups::groupOf(const std::string& name) const {
  if (prior_dynamic_.count(name)) return ClassGroup::kPriorDynamic;
  if (movable_.count(name)) return ClassGroup::kMovable;
  return ClassGroup::kStatic;
}

DepthCompletionStats completeDepthInMasks(cv::Mat& depth_m, const cv::Mat& labels, const DepthCompletionParams& p) {
  CV_Assert(depth_m.type() == CV_32FC1 && labels.type() == CV_16UC1 && depth_m.size() == labels.size());
  DepthCompletionStats stats;
  const cv::Mat original = depth_m.clone();
  std::vector<float> samples;
  samples.reserve(static_cast<size_t>(p.max_window_px * p.max_window_px));
  for (int r = 0; r < depth_m.rows; ++r) {
    const uint16_t* lab = labels.ptr<uint16_t>(r);
    const float* src = original.ptr<float>(r);
    float* dst = depth_m.ptr<float>(r);
    for (int c = 0; c < depth_m.cols; ++c) {
      if (lab[c] == 0 || src[c] > 0) continue;
      ++stats.holes_in_masks;
      for (int w = p.initial_window_px; w <= p.max_window_px; w += p.step_px) {
        const int h = w / 2;
        samples.clear();
        for (int rr = std::max(0, r - h); rr <= std::min(depth_m.rows - 1, r + h); ++rr) {
          const uint16_t* l2 = labels.ptr<uint16_t>(rr);
          const float* s2 = original.ptr<float>(rr);
          for (int cc = std::max(0, c - h); cc <= std::min(depth_m.cols - 1, c + h); ++cc) {
            if (l2[cc] == lab[c] && s2[cc] > 0) samples.push_back(s2[cc]);
          }
        }
        if (static_cast<int>(samples.size()) >= p.min_samples) {
          std::nth_element(samples.begin(), samples.begin() + static_cast<long>(samples.size() / 2), samples.end());
          dst[c] = samples[samples.size() / 2];
          ++stats.filled;
          break;
        }
      }
    }
  }
  return stats;
}

}  // namespace geoyolo::detection
