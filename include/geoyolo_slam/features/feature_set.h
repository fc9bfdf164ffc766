// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "geoyolo_slam/camera/pinhole_camera.h"

namespace geoyolo::features {

/// Pyramid scale constants shared by every frame of a run.
struct ScaleInfo {
  int levels = 8;
  float scale_factor = 1.2f;
  float log_scale_factor = 0.0f;
  std::vector<float> scale, sigma2, inv_sigma2;
};

/// The features of one image: raw and undistorted keypoints, descriptors,
/// depth and virtual right coordinate per keypoint, and a grid over the
/// undistorted image for radius searches.
struct FeatureSet {
  std::vector<cv::KeyPoint> keypoints;  ///< raw (distorted) positions, octave, angle
  std::vector<cv::Point2f> points;      ///< undistorted positions
  cv::Mat descriptors;                  ///< N x 32 CV_8U
  std::vector<float> depth;             ///< metres, 0 = no depth
  std::vector<float> u_right;           ///< u - bf / depth, -1 = no depth
  std::vector<uint16_t> instance;       ///< object label at the keypoint, 0 = none
  /// Another object's label within the mask margin (an occlusion edge
  /// between two objects: the corner moves with the one in front), 0 = none.
  /// May be empty (features restored from a message): no edges known.
  std::vector<uint16_t> boundary;
  std::vector<uint8_t> excluded;        ///< 1: on an object judged moving (or not yet judged
                                        ///< and prior-dynamic): never matched to the map

  size_t size() const { return keypoints.size(); }
  const uint8_t* descriptor(size_t i) const { return descriptors.ptr<uint8_t>(static_cast<int>(i)); }
  bool hasDepth(size_t i) const { return depth[i] > 0; }
  uint16_t boundaryLabel(size_t i) const { return i < boundary.size() ? boundary[i] : 0; }

  /// Fills depth / u_right from a CV_32F depth image (metres) at the raw
  /// keypoint positions (registered depth) and builds the search grid.
  void assignDepthAndGrid(const cv::Mat& depth_m, const camera::PinholeCamera& camera);

  /// For features that arrive with their depths (a keyframe message): the
  /// virtual right coordinates from `depth` and the search grid.
  void restoreDerived(const camera::PinholeCamera& camera);

  /// Object labels at the raw keypoint positions (empty labels: all 0).
  /// Each feature takes the label under it or, failing that, the first one
  /// found margin_px away (8 directions): the outline of a mask belongs to it.
  /// A second, different label among those 8 samples goes to `boundary`.
  void assignInstances(const cv::Mat& labels, int margin_px = 0);

  /// Indices of features within radius r of (u, v) with min_level <= octave
  /// <= max_level (-1 = unbounded). Writes into `out` (cleared first).
  void featuresInArea(float u, float v, float r, int min_level, int max_level,
                      std::vector<size_t>& out) const;

 private:
  void buildGrid(const camera::PinholeCamera& camera);
  static constexpr int kCols = 64, kRows = 48;
  std::vector<std::vector<uint32_t>> grid_;
  float min_x_ = 0, min_y_ = 0, inv_cell_w_ = 1, inv_cell_h_ = 1;
};

}  // namespace geoyolo::features
