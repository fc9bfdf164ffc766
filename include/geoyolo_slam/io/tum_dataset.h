// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/io/trajectory_io.h"

namespace geoyolo::io {

/// One associated rgb/depth pair as listed in rgb.txt / depth.txt.
struct FrameRecord {
  double rgb_stamp = 0.0;
  double depth_stamp = 0.0;
  std::string rgb_path;    ///< absolute or dataset-relative path as resolved
  std::string depth_path;
};

/// A loaded frame: colour as BGR8, depth as CV_32FC1 metres (0 = invalid).
struct RgbdFrame {
  size_t index = 0;
  double stamp = 0.0;  ///< the rgb timestamp: every pose is stamped with it
  cv::Mat bgr;
  cv::Mat depth_m;
  std::string rgb_path;
  std::string depth_path;
};

/// Pairs two sorted-or-not timestamp lists one-to-one the way TUM's
/// associate.py does: every pair closer than max_dt is a candidate, candidates
/// are taken greedily by increasing time difference, each stamp used once.
/// Returns index pairs (into a, into b) sorted by a's stamp.
std::vector<std::pair<size_t, size_t>> associateStamps(const std::vector<double>& a,
                                                       const std::vector<double>& b,
                                                       double max_dt);

/// Reads a TUM / Bonn RGB-D folder (`rgb.txt`, `depth.txt`, optional
/// `groundtruth.txt`). The lists are parsed and associated up front; images
/// are loaded one frame at a time (load / next), never all in memory.
class TumDatasetReader {
 public:
  struct Options {
    double max_association_dt_s = 0.02;
    camera::DepthSpec depth;  ///< declared encoding of the depth files
  };

  /// Throws geoyolo::Error naming the file for a missing folder, a missing or
  /// empty rgb.txt / depth.txt, or lists with no rgb/depth pair within
  /// max_association_dt_s.
  TumDatasetReader(const std::string& folder, const Options& options);

  size_t size() const { return records_.size(); }
  const std::vector<FrameRecord>& records() const { return records_; }
  const std::string& folder() const { return folder_; }
  /// rgb images that found no depth partner (dropped, like associate.py does).
  size_t unmatchedRgb() const { return unmatched_rgb_; }

  bool hasGroundtruth() const { return !groundtruth_.empty(); }
  const Trajectory& groundtruth() const { return groundtruth_; }

  /// Loads frame i; throws geoyolo::Error naming the file if an image is
  /// unreadable or the depth type contradicts Options::depth.
  RgbdFrame load(size_t i) const;

  /// Streams the frames in order; returns false after the last one.
  bool next(RgbdFrame& frame);
  void rewind() { cursor_ = 0; }

 private:
  std::string folder_;
  Options options_;
  std::vector<FrameRecord> records_;
  Trajectory groundtruth_;
  size_t unmatched_rgb_ = 0;
  size_t cursor_ = 0;
};

/// Parses a TUM image list (`timestamp filename` per line, '#' comments).
/// Throws geoyolo::Error with file and line on a malformed line.
std::vector<std::pair<double, std::string>> readImageList(const std::string& path);

}  // namespace geoyolo::io
