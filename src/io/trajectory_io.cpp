// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/io/trajectory_io.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/atomic_file.h"
#include "geoyolo_slam/io/number_parse.h"

namespace geoyolo::io {

Trajectory readTumTrajectory(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error("cannot open trajectory file " + path);
  Trajectory out;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::replace(line.begin(), line.end(), ',', ' ');
    // Whole tokens (not operator>>): "nan" / "inf" parse and are reported as
    // such, and "15x83" is an error, not 15.
    double v[8];
    std::istringstream fields(line);
    std::string token;
    for (double& x : v) {
      if (!(fields >> token)) {
        throw Error(path + ":" + std::to_string(line_no) + ": expected 'timestamp tx ty tz qx qy qz qw'");
      }
      if (!parseWholeNumber(token, x)) {
        throw Error(path + ":" + std::to_string(line_no) + ": '" + token + "' is not a number");
      }
    }
    for (double x : v) {
      if (!std::isfinite(x)) {
        throw Error(path + ":" + std::to_string(line_no) + ": non-finite value in pose");
      }
    }
    Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (q.norm() < 1e-9) throw Error(path + ":" + std::to_string(line_no) + ": zero quaternion");
    q.normalize();
    StampedPose p;
    p.stamp = v[0];
    p.pose.linear() = q.toRotationMatrix();
    p.pose.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    out.push_back(p);
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const StampedPose& a, const StampedPose& b) { return a.stamp < b.stamp; });
  return out;
}

std::string formatTumTrajectory(const Trajectory& trajectory) {
  std::string text;
  text.reserve(trajectory.size() * 96);
  char buf[256];
  for (const StampedPose& p : trajectory) {
    const Eigen::Quaterniond q(p.pose.rotation());
    const Eigen::Vector3d& t = p.pose.translation();
    std::snprintf(buf, sizeof(buf), "%.6f %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n", p.stamp, t.x(),
                  t.y(), t.z(), q.x(), q.y(), q.z(), q.w());
    text += buf;
  }
  return text;
}

void writeTumTrajectory(const std::string& path, const Trajectory& trajectory) {
  for (const StampedPose& p : trajectory) {
    if (!std::isfinite(p.stamp) || !p.pose.matrix().allFinite()) {
      throw Error("refusing to write " + path + ": non-finite pose at stamp " +
                  std::to_string(p.stamp));
    }
  }
  writeFileAtomically(path, formatTumTrajectory(trajectory));
}

}  // namespace geoyolo::io
