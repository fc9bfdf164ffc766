// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ceres/ceres.h>

#include <array>

#include <Eigen/Geometry>

/// The parameter blocks and the residuals of bundle adjustment beyond the
/// reprojection error (DESIGN.md 7): the rigid-segment factor e_s and the
/// epipolar factor e_d, both with analytic Jacobians in the tangent space of
/// the left-perturbed pose.
namespace geoyolo::optimization {

/// Pose parameters of a solve: R_cw row-major (9) and t_cw (3). The rotation
/// is stored as a matrix, so no residual evaluation computes a rotation from
/// angles.
constexpr int kPoseSize = 12;
using PoseParams = std::array<double, kPoseSize>;
using RowMajor3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

PoseParams toPoseParams(const Eigen::Isometry3d& T);
Eigen::Isometry3d fromPoseParams(const PoseParams& p);

/// The pose update T <- exp(delta) T on the 12 stored parameters, delta =
/// (rotation, translation): the pose optimizer's left perturbation. Cost
/// functions give their Jacobian with respect to delta in the first 6 of the
/// 12 columns (the other 6 zero), so the Plus Jacobian is [I; 0] and Ceres'
/// product of the two is the Jacobian in the tangent space.
class LeftPerturbedPose final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return kPoseSize; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* out) const override;
  bool PlusJacobian(const double* x, double* J) const override;
  bool Minus(const double* y, const double* x, double* delta) const override;
  bool MinusJacobian(const double* x, double* J) const override;
};

/// One measurement of a rigid segment: the vector from point j to point i in
/// a keyframe's camera frame, from the two features' depths, and its
/// standard deviation (isotropic, from the depth noise model).
struct SegmentMeasurement {
  Eigen::Vector3d s;
  double sigma;
};

/// Rigid-segment factor e_s over (pose k, pose k', X_i, X_j): two points of
/// one object judged static keep the segment each keyframe measured,
///   e = [ (R_k (X_i - X_j) - s_k) / sigma_k ; (R_k' (X_i - X_j) - s_k') / sigma_k' ],
/// six rows. The translations cancel: the factor constrains the rotation
/// between k and k' and holds the two points at their measured separation.
class RigidSegmentCost final : public ceres::CostFunction {
 public:
  RigidSegmentCost(const SegmentMeasurement& k, const SegmentMeasurement& k2);
  bool Evaluate(double const* const* params, double* r, double** jacobians) const override;

 private:
  SegmentMeasurement m_[2];
};

/// Epipolar factor e_d over (pose 1, pose 2): the Sampson distance of a
/// feature pair matched between two keyframes with no 3D point (no depth,
/// too little parallax to triangulate), in pixels times sqrt_info:
///   E = [t_21]x R_21,  e = x2^T E x1 / sqrt((E x1)_1^2 + (E x1)_2^2 + (E^T x2)_1^2 + (E^T x2)_2^2),
/// x1, x2 normalized image coordinates, f the focal length. Independent of
/// the baseline's length; zero information without a baseline.
class EpipolarCost final : public ceres::CostFunction {
 public:
  /// x1, x2: normalized coordinates; focal: pixels per normalized unit;
  /// sqrt_info: 1 / sigma in pixels.
  EpipolarCost(const Eigen::Vector2d& x1, const Eigen::Vector2d& x2, double focal, double sqrt_info);
  bool Evaluate(double const* const* params, double* r, double** jacobians) const override;

 private:
  Eigen::Vector2d x1_, x2_;
  double scale_;
};

}  // namespace geoyolo::optimization
