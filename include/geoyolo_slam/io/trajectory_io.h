// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace geoyolo::io {

/// One pose of a trajectory: camera-to-world (T_wc), stamped with the image
/// timestamp in seconds.
struct StampedPose {
  double stamp = 0.0;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
};

using Trajectory = std::vector<StampedPose>;

/// Reads a TUM trajectory (`timestamp tx ty tz qx qy qz qw`, '#' comments).
/// Quaternions are normalised. Throws geoyolo::Error with file and line number
/// on a missing file, a malformed line, a non-finite value or a zero
/// quaternion. The result is sorted by timestamp.
Trajectory readTumTrajectory(const std::string& path);

/// Formats a trajectory in TUM format (timestamps with 6 decimals, positions
/// with 9 significant digits).
std::string formatTumTrajectory(const Trajectory& trajectory);

/// Writes a TUM trajectory atomically (see writeFileAtomically). Throws on
/// a non-finite pose instead of writing garbage.
void writeTumTrajectory(const std::string& path, const Trajectory& trajectory);

}  // namespace geoyolo::io
