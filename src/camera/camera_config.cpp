// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/camera/camera_config.h"

#include <cmath>
#include <cstdio>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::camera {

bool CameraConfig::hasDistortion() const {
  for (double d : distortion) {
    if (d != 0.0) return true;
  }
  return false;
}

DepthEncoding parseDepthEncoding(const std::string& text) {
  if (text == "16UC1" || text == "mono16") return DepthEncoding::kUInt16Scaled;
  if (text == "32FC1") return DepthEncoding::kFloat32Metres;
  throw Error("unknown depth encoding '" + text + "' (expected 16UC1 or 32FC1)");
}

std::string toString(DepthEncoding encoding) {
  return encoding == DepthEncoding::kUInt16Scaled ? "16UC1" : "32FC1";
}

void checkIntrinsics(const CameraConfig& c, const std::string& where) {
  if (c.width <= 0 || c.height <= 0) throw Error(where + ": width and height must be positive");
  if (!(c.fx > 0 && c.fy > 0)) throw Error(where + ": fx and fy must be positive");
  // A focal length beyond these is a field of view under 3 degrees or over
  // 175: a typo (a value in mm, a missing digit), not a camera.
  const double lo = c.width / 20.0, hi = c.width * 20.0;
  if (c.fx < lo || c.fx > hi || c.fy < lo || c.fy > hi) {
    throw Error(where + ": fx and fy must lie in " + std::to_string(lo) + " .. " + std::to_string(hi) +
                " pixels for a " + std::to_string(c.width) + " px wide image");
  }
  if (!(c.cx > 0 && c.cx < c.width && c.cy > 0 && c.cy < c.height)) {
    throw Error(where + ": the principal point (cx, cy) must lie inside the " + std::to_string(c.width) + "x" +
                std::to_string(c.height) + " image");
  }
  for (double k : c.distortion) {
    if (!std::isfinite(k) || std::abs(k) > 10.0) throw Error(where + ": distortion coefficients must lie in -10 .. 10");
  }
}

bool isOpenNiDefault(const RecordedCamera& r) {
  bool zero = true;
  for (double k : r.distortion) zero = zero && k == 0.0;
  return zero && r.width == 640 && r.height == 480 && r.fx == 525.0 && r.fy == 525.0 && r.cx == 319.5 && r.cy == 239.5;
}

std::string adoptRecordedCamera(CameraConfig& c, const RecordedCamera& r) {
  if (isOpenNiDefault(r) && !(c.fx == r.fx && c.fy == r.fy && c.cx == r.cx && c.cy == r.cy)) {
    // The official TUM bags carry the driver's defaults, not the calibration.
    return r.source + " holds the uncalibrated OpenNI defaults (fx 525, cx 319.5): keeping the calibration of '" +
           c.name + "'";
  }
  CameraConfig adopted = c;
  adopted.width = r.width, adopted.height = r.height;
  adopted.fx = r.fx, adopted.fy = r.fy, adopted.cx = r.cx, adopted.cy = r.cy;
  adopted.distortion = r.distortion;
  checkIntrinsics(adopted, r.source);
  bool same = c.width == r.width && c.height == r.height && std::abs(c.fx - r.fx) <= 0.5 &&
              std::abs(c.fy - r.fy) <= 0.5 && std::abs(c.cx - r.cx) <= 0.5 && std::abs(c.cy - r.cy) <= 0.5;
  for (size_t i = 0; i < c.distortion.size(); ++i) same = same && std::abs(c.distortion[i] - r.distortion[i]) <= 1e-4;
  std::string warning;
  if (!same) {
    char buf[512];
    std::snprintf(buf, sizeof buf,
                  "%s (%dx%d, fx %.2f fy %.2f cx %.2f cy %.2f, k1 %.4f) disagrees with config '%s' (%dx%d, fx %.2f "
                  "fy %.2f cx %.2f cy %.2f, k1 %.4f): using the recorded camera",
                  r.source.c_str(), r.width, r.height, r.fx, r.fy, r.cx, r.cy, r.distortion[0], c.name.c_str(),
                  c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.distortion[0]);
    warning = buf;
  }
  c = adopted;
  return warning;
}

}  // namespace geoyolo::camera
