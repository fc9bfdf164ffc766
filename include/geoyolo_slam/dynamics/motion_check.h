// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "geoyolo_slam/camera/depth_noise.h"
#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/features/feature_set.h"
#include "geoyolo_slam/map/map_point.h"

namespace geoyolo::dynamics {

/// Thresholds of the joint outlier check (docs/architecture.md 5.1), in units of the
/// expected noise: pixels / pyramid-level sigma for the epipolar distance,
/// Kinect depth sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 for the depth residual.
struct MotionCheckParams {
  double epipolar_thresh_sigma = 3.0;  ///< defaults from residuals of static objects: see README
  double depth_thresh_sigma = 6.0;
  double reprojection_thresh_sigma = 6.0;
  double instance_outlier_ratio = 0.35;  ///< instance moving when this share of its matches are outliers
  int min_matches = 4;                    ///< fewer: no decision from this pair
  bool mutual_matches = true;             ///< object matches must be each other's best
  int min_moving_outliers = 3;            ///< a moving verdict needs this many outliers
  /// Below this many matches a moving verdict needs min_moving_outliers
  /// outliers that one rigid motion explains (rigidOutliers); else the view
  /// only makes the verdict suspicious. A still object half hidden by a
  /// walker keeps a few corners, and its outliers are wrong matches or one
  /// corner found at several pyramid levels (0: no such check).
  int rigid_check_below_matches = 10;
  double alpha = 0.9;                     ///< p(z = d | m = d)
  double beta = 0.9;                      ///< p(z = s | m = s)
  double moving_threshold = 0.5;          ///< map points above are excluded
  int window_frames = 10;                 ///< following dynamic window (5.2)
  /// Besides every keyframe, objects are re-checked every this many frames
  /// (0: keyframes only), so a box that starts to move is caught early.
  int check_interval_frames = 1;
  /// A reference view must be this many frames older than the checked one:
  /// over a shorter time a walking person moves too little to stand out.
  int min_gap_frames = 5;
  /// Features this close to a mask (px) belong to it: YOLO's masks come from
  /// 160x160 prototypes, and the corners on a person's outline move with them
  /// (Bonn crowd frames 300-499: ATE 0.130 m with 0 px, 0.0175 m with 4 px).
  int mask_margin_px = 4;
};

/// One feature correspondence between a reference view (1) and the current view (2).
struct Correspondence {
  Eigen::Vector2d x1, x2;  ///< undistorted pixels
  double z1 = 0, z2 = 0;   ///< measured depths (0 = none)
  double sigma_px = 1.0;   ///< keypoint position sigma (pyramid level scale)
};

struct Residuals {
  double epipolar_sigma = 0;  ///< |x2^T F x1| / |(F x1)_12| / sigma_px
  double depth_sigma = -1;    ///< |z_pred - z2| / sigma(z2); -1 when a depth is missing
  double reprojection_sigma = -1;  ///< |pi(T_21 p1) - x2| / sigma; -1 without depth at x1
  bool outlier = false;
};

/// Kinect depth noise at z (metres), Nguyen et al. 2012.
using camera::depthSigma;

/// Joint depth + epipolar residuals of a correspondence under the relative
/// pose T_21 (view 1 -> view 2) estimated from the static scene. The
/// epipolar term misses motion along the epipolar line, the depth term
/// catches it when the depth changes. Motion along the epipolar line at
/// constant depth (a person walking across the view while the camera moves
/// sideways) escapes both, so with depth at x1 the full reprojection of the
/// back-projected point is checked too; any term over its threshold makes
/// the feature an outlier.
Residuals jointResiduals(const Correspondence& c, const Eigen::Isometry3d& T_21, const Eigen::Matrix3d& F21,
                         const camera::PinholeCamera& cam, const MotionCheckParams& params);

/// Share of outliers among an instance's correspondences, or -1 when there
/// are fewer than params.min_matches.
/// residuals (optional) receives each correspondence's residuals.
double outlierRatio(const std::vector<Correspondence>& matches, const Eigen::Isometry3d& T_21,
                    const camera::PinholeCamera& cam, const MotionCheckParams& params,
                    std::vector<Residuals>* residuals = nullptr);

/// The most outliers (by `residuals`) with depth in both views that one
/// rigid motion of the object can explain: each pair keeps its 3-D distance
/// (the static prediction T_21 p1 against the measured p2) within 3 sigma of
/// the depth noise plus 1 cm, and no two lie within 4 px of each other in
/// view 2 (one corner at two pyramid levels counts once). A carried box
/// passes; wrong matches, which jump anywhere, do not.
int rigidOutliers(const std::vector<Correspondence>& matches, const std::vector<Residuals>& residuals,
                  const Eigen::Isometry3d& T_21, const camera::PinholeCamera& cam);

/// A view to check an object against: its features, pose and the label the
/// same object has there (0 = not in view).
struct ReferenceView {
  const features::FeatureSet* features = nullptr;
  Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();
  uint16_t label = 0;
};

struct ObjectDecision {
  int view = -1;              ///< index of the view that decided, -1: none had enough matches
  size_t matches = 0;
  double outlier_ratio = -1;
  bool moving = false;
  /// No view decided, but one had outliers over the ratio, too few of them
  /// for a moving verdict: the object's earlier verdict is no longer trusted.
  bool suspicious = false;
  Eigen::Isometry3d T_21 = Eigen::Isometry3d::Identity();  ///< deciding view -> current view
  std::vector<Residuals> residuals;  ///< of the deciding view's matches, when asked for
};

/// The following dynamic window (docs/architecture.md 5.2): the object's features in
/// the current view (label in `current`) are matched by descriptor (<= 50
/// bits, ratio 0.8, mutual best when params.mutual_matches) to the same
/// object's features in each reference view in turn; the first view with
/// params.min_matches matches decides through the joint outlier ratio (a
/// moving verdict also needs params.min_moving_outliers outliers; a view
/// short of them decides nothing and marks the decision suspicious).
/// level_scale: pyramid scale per octave.
ObjectDecision checkObject(const features::FeatureSet& current, const Eigen::Isometry3d& T_cw, uint16_t label,
                           const std::vector<ReferenceView>& views, const camera::PinholeCamera& cam,
                           const std::vector<float>& level_scale, const MotionCheckParams& params,
                           bool keep_residuals = false);

/// Bayesian update of a point's belief of being dynamic (docs/architecture.md 6):
/// bel' = eta p(z | m) bel with p(d|d) = alpha, p(s|s) = beta.
double updateMovingProbability(double belief, bool observed_dynamic, double alpha, double beta);

/// One keyframe observation of a map point: its belief by the rule above,
/// and excluded from tracking, BA and the dense map while the belief
/// exceeds threshold.
void observeMotion(map::MapPoint& point, bool observed_dynamic, double alpha, double beta, double threshold);

}  // namespace geoyolo::dynamics
