// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <set>
#include <vector>

#include "geoyolo_slam/camera/intrinsics.h"
#include "geoyolo_slam/map/tracked_object.h"

namespace geoyolo::dense {

// The dense mapper's images are used as delivered, with the pinhole
// camera::Intrinsics (no undistortion): the TUM/Bonn distortion moves points
// by well under a voxel inside the 4 m range the map keeps.

/// Background restoration (docs/architecture.md 8).
struct RestorationParams {
  bool multi_view = true;        ///< 8.1: warp static pixels of earlier keyframes into the holes
  bool interpolate = true;       ///< 8.2: fill what remains from the four nearest valid pixels
  double lambda_colour = 0.02;   ///< W = 1 / (1 + lambda G), G = Sobel magnitude of the grey image (0..255 scale)
  double lambda_depth = 20.0;    ///< the same for depth, G of inverse depth (Sobel / 8, 1/m per pixel)
  int max_search_px = 60;        ///< farthest valid pixel the interpolation looks for, per direction
  double bleed_through_ratio = 0.05;  ///< warped pixel this much deeper than a warped neighbour (5x5): a crack
  int cloud_interpolation_reach_px = 4;  ///< interpolated pixels farther from known depth stay out of the cloud
  double min_depth_m = 0.3, max_depth_m = 4.0;  ///< depth range used for warping and fusion
};

/// An earlier keyframe lending its static pixels to a hole (8.1).
struct RestorationSource {
  const cv::Mat* bgr = nullptr;      ///< CV_8UC3
  const cv::Mat* depth_m = nullptr;  ///< CV_32FC1, 0 = invalid
  const cv::Mat* removed = nullptr;  ///< CV_8UC1, nonzero = not static (never warped); may be null
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
};

/// How each pixel of a restored image came to be.
enum FillKind : uint8_t { kOriginal = 0, kWarped = 1, kInterpolated = 2, kUnfilled = 3 };

struct RestoredImage {
  cv::Mat bgr;      ///< CV_8UC3
  cv::Mat depth_m;  ///< CV_32FC1, 0 where nothing is known
  cv::Mat fill;     ///< CV_8UC1 FillKind per pixel; kOriginal outside the removed region
  size_t removed = 0, warped = 0, interpolated = 0, unfilled = 0;
};

/// Pixels that must not enter the static map: instances whose motion state is
/// moving and, when `drop_undecided_prior_dynamic`, prior-dynamic instances
/// not decided yet; grown by `dilation_px` so mask borders do not leave a
/// halo of person pixels. Objects whose track id is in `moved_tracks` are
/// removed whatever their state here: an object seen moving later (a box that
/// stood still, then was carried away) was never part of the background.
/// Returns CV_8UC1 (255 = removed).
cv::Mat removedMask(const cv::Mat& labels, const std::vector<map::TrackedObject>& objects,
                    bool drop_undecided_prior_dynamic, int dilation_px, const std::set<int>* moved_tracks = nullptr);

/// Restores one keyframe: pixels in `removed` are cleared, then filled by
/// z-buffered warping of the sources' static pixels (P_w = T_wk1 pi^-1(u1,
/// d1), (u, v) = pi(T_kw P_w)), then by edge-aware bilinear interpolation.
/// Throws geoyolo::Error on images of mismatched size or type.
RestoredImage restoreKeyFrame(const cv::Mat& bgr, const cv::Mat& depth_m, const cv::Mat& removed,
                              const Eigen::Isometry3d& T_wc, const std::vector<RestorationSource>& sources,
                              const camera::Intrinsics& K, const RestorationParams& params);

/// Improved bilinear interpolation (8.2) of the pixels where `hole` is
/// nonzero. For a hole pixel (x, y) the nearest valid pixels to the left
/// (x1), right (x2), above (y1) and below (y2) are found; the horizontal pair
/// gets bilinear weights (x2 - x) / (x2 - x1), (x - x1) / (x2 - x1), the
/// vertical pair likewise, and every weight is multiplied by the edge-aware
/// W = 1 / (1 + lambda G) of that valid pixel, I = sum W I / sum W. G is the
/// Sobel magnitude of a provisional plain fill (so the hole's own border is
/// not an edge): of grey for colour, of inverse depth for depth (constant on
/// any plane, so one surface's pixels weigh alike); lambda = 0 gives plain
/// bilinear interpolation. A pixel is valid when it is outside the hole and
/// has depth. Returns how many hole pixels were filled; the others keep
/// depth 0.
size_t interpolateHoles(cv::Mat& bgr, cv::Mat& depth_m, const cv::Mat& hole, double lambda_colour,
                        double lambda_depth, int max_search_px);

}  // namespace geoyolo::dense
