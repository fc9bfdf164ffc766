// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include "geoyolo_slam/features/feature_set.h"

#include <array>
#include <opencv2/core.hpp>
#include <vector>

namespace geoyolo::features {

struct OrbParams {
  int n_features = 1000;
  double scale_factor = 1.2;
  int n_levels = 8;
  int fast_threshold_high = 20;  ///< first FAST threshold per grid cell
  int fast_threshold_low = 7;    ///< fallback where a cell has no corner at the high one
  int cell_size_px = 35;         ///< FAST grid cell size
};

/// The 256 binary tests of the descriptor: point pairs (2k, 2k+1) in patch
/// coordinates (pixels, |p| <= 13).
using TestPattern = std::array<cv::Point2f, 512>;

/// The pattern used by default: learned by `geoyolo_learn_orb_pattern` (ORB's
/// greedy search for uncorrelated high-variance tests on steered patches)
/// and stored in src/features/orb_pattern_table.inc.
const TestPattern& learnedTestPattern();
/// Untrained steered-BRIEF pattern: Gaussian pairs, sigma = 31/5 (BRIEF G II).
TestPattern gaussianTestPattern(uint32_t seed);

/// Oriented FAST + rotated BRIEF (Rublee et al. 2011) as ORB-SLAM uses it:
/// an image pyramid; FAST per grid cell with a high and a fallback low
/// threshold; a quadtree that keeps the strongest corner per node so features
/// cover the image evenly; orientation by intensity centroid; a 256-bit binary
/// test on the Gaussian-smoothed level image, rotated by the orientation.
///
/// Untrained steered BRIEF loses much of its discriminative power when
/// rotated (Rublee et al., section 4.2), so the default test pattern is a
/// learned one (learnedTestPattern); descriptors are identical across runs
/// and machines.
///
/// Not thread-safe: one extractor per thread (it keeps its pyramid buffers
/// to avoid per-frame allocations).
class OrbExtractor {
 public:
  explicit OrbExtractor(const OrbParams& params = {}, const TestPattern& pattern = learnedTestPattern());

  /// Side of the steered sample grid of steeredPatches().
  static constexpr int kSteeredSide = 27;
  using SteeredPatch = std::array<uint8_t, kSteeredSide * kSteeredSide>;
  /// For pattern learning: detects keypoints like extract() and samples the
  /// smoothed level image on a 27 x 27 grid rotated by each keypoint's angle.
  void steeredPatches(const cv::Mat& grey, std::vector<SteeredPatch>& out);

  /// Keypoints in level-0 pixel coordinates (octave = pyramid level, size =
  /// patch size at that level, angle in degrees) and an N x 32 CV_8U matrix.
  void extract(const cv::Mat& grey, std::vector<cv::KeyPoint>& keypoints, cv::Mat& descriptors);

  const OrbParams& params() const { return params_; }
  const std::vector<float>& scaleFactors() const { return scale_; }
  const std::vector<float>& levelSigma2() const { return sigma2_; }
  const std::vector<float>& invLevelSigma2() const { return inv_sigma2_; }
  /// The pyramid constants every frame of a run shares.
  features::ScaleInfo scaleInfo() const;

  static constexpr int kPatchSize = 31;
  static constexpr int kHalfPatch = 15;
  static constexpr int kEdgeThreshold = 19;

 private:
  void buildPyramid(const cv::Mat& grey);
  void detectLevel(int level, std::vector<cv::KeyPoint>& out) const;
  float orientation(const cv::Mat& img, const cv::Point2f& pt) const;
  void describe(const cv::Mat& smoothed, const cv::KeyPoint& kp, uint8_t* desc) const;

  OrbParams params_;
  std::vector<float> scale_, inv_scale_, sigma2_, inv_sigma2_;
  std::vector<int> features_per_level_;
  std::vector<int> umax_;  // circle half-widths for the centroid patch
  TestPattern pattern_;
  static constexpr int kPatternPoints = 512;
  alignas(16) std::array<float, kPatternPoints> pattern_x_{}, pattern_y_{};  // pattern_ by coordinate (SIMD loads)
  std::vector<cv::Mat> pyramid_;
  std::vector<cv::Mat> smoothed_;
};

/// Hamming distance of two 32-byte descriptors.
int descriptorDistance(const uint8_t* a, const uint8_t* b);

}  // namespace geoyolo::features
