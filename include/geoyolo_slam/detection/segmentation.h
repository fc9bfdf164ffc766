// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <set>
#include <string>
#include <vector>

namespace geoyolo::detection {

/// Semantic prior of a class (docs/architecture.md 4.1): it only says which objects may
/// move; whether one does is decided from geometry.
enum class ClassGroup : uint8_t { kStatic = 0, kMovable = 1, kPriorDynamic = 2 };
std::string toString(ClassGroup g);

/// One segmented object of an image.
struct Instance {
  uint16_t id = 0;          ///< value in Segmentation::labels
  int class_id = -1;        ///< COCO index (-1 when the class is not a COCO one)
  std::string class_name;
  float score = 0;
  cv::Rect box;             ///< pixels of the original image
  uint32_t area = 0;        ///< mask pixels
  ClassGroup group = ClassGroup::kStatic;
};

/// Instance segmentation of one image: a 16-bit label image (0 = nothing)
/// and the instances, ordered by decreasing score.
struct Segmentation {
  cv::Mat labels;  ///< CV_16UC1, image size
  std::vector<Instance> instances;
};

/// The 80 COCO class names in YOLO's index order.
const std::vector<std::string>& cocoClassNames();

/// Class groups, by class name; user-editable in config/classes.yaml.
class ClassGroups {
 public:
  ClassGroups();  ///< defaults: person and animals prior-dynamic; chairs, cups, books, ... movable
  /// Reads `prior_dynamic: [...]` and `movable: [...]`; throws geoyolo::Error
  /// naming the file and an unknown class name.
  static ClassGroups fromYaml(const std::string& path);
  ClassGroup groupOf(const std::string& class_name) const;

 private:
  std::set<std::string> prior_dynamic_, movable_;
};

/// Depth completion inside masks (docs/architecture.md 4.2): every zero-depth pixel of
/// an instance takes the median of the valid depths of the same instance in
/// a window that grows from initial_window_px by step_px up to max_window_px
/// (odd sizes, centred) until it holds at least min_samples. Only original
/// depths are used as samples, so fills never propagate.
struct DepthCompletionParams {
  int initial_window_px = 3;
  int max_window_px = 15;
  int step_px = 2;
  int min_samples = 3;
};
struct DepthCompletionStats {
  size_t holes_in_masks = 0;
  size_t filled = 0;
  double filledFraction() const { return holes_in_masks ? static_cast<double>(filled) / holes_in_masks : 1.0; }
};
DepthCompletionStats completeDepthInMasks(cv::Mat& depth_m, const cv::Mat& labels,
                                          const DepthCompletionParams& params = {});

}  // namespace geoyolo::detection
