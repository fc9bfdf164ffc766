// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <map>
#include <memory>
#include <string>

#include "geoyolo_slam/detection/segmentation.h"
#include "geoyolo_slam/detection/yolo_segmenter.h"

namespace geoyolo::detection {

/// Where a frame's instance masks come from: the network, the synthetic
/// generator's ground truth, or a folder of masks computed earlier. All give
/// the same Segmentation, so every later stage can be run and checked
/// without a network.
class MaskSource {
 public:
  virtual ~MaskSource() = default;
  /// Masks of the colour image `bgr` whose file is `rgb_path` (the stem
  /// identifies the frame for file-based sources). Throws geoyolo::Error when
  /// the masks of that frame are missing or unreadable.
  virtual Segmentation masksFor(const cv::Mat& bgr, const std::string& rgb_path) = 0;
  virtual std::string name() const = 0;
};

/// Ground truth of a synthetic sequence (masks/<stamp>.png, masks.txt,
/// objects.json; see README): score 1, class and group from objects.json.
/// Also knows each instance's true moving flag per frame.
class OracleMaskSource : public MaskSource {
 public:
  explicit OracleMaskSource(const std::string& sequence_dir);
  Segmentation masksFor(const cv::Mat& bgr, const std::string& rgb_path) override;
  std::string name() const override { return "oracle"; }
  /// True motion flags of the instances in view in the frame of `rgb_path`.
  std::map<uint16_t, bool> movingFlags(const std::string& rgb_path) const;

 private:
  struct Info {
    std::string class_name;
    int class_id;
    ClassGroup group;
  };
  std::string dir_;
  std::map<uint16_t, Info> objects_;
  std::map<std::string, std::map<uint16_t, bool>> moving_;  // frame stem -> id -> moving
};

/// Masks saved by `geoyolo_detect --masks-out DIR`: DIR/<stem>.png (16UC1)
/// and DIR/<stem>.json ({"instances": [...]} as in the detect JSON).
class FolderMaskSource : public MaskSource {
 public:
  explicit FolderMaskSource(const std::string& dir);
  Segmentation masksFor(const cv::Mat& bgr, const std::string& rgb_path) override;
  std::string name() const override { return "folder " + dir_; }

 private:
  std::string dir_;
};

/// The network itself (YoloSegmenter) on each frame.
class YoloMaskSource : public MaskSource {
 public:
  explicit YoloMaskSource(const SegmenterParams& params, const ClassGroups& groups = {}) : segmenter_(params, groups) {}
  Segmentation masksFor(const cv::Mat& bgr, const std::string&) override { return segmenter_.segment(bgr); }
  std::string name() const override { return "yolo"; }

 private:
  YoloSegmenter segmenter_;
};

/// Writes a Segmentation in FolderMaskSource's format (atomically).
void writeSegmentation(const std::string& dir, const std::string& stem, const Segmentation& seg);
/// The instances of a Segmentation as a JSON array.
std::string instancesJson(const Segmentation& seg);

}  // namespace geoyolo::detection
