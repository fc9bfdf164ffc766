// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <array>
#include <string>

namespace geoyolo::camera {

/// How a depth image stores distance.
enum class DepthEncoding {
  kUInt16Scaled,  ///< 16UC1, metres = value / factor (TUM/Bonn PNG: 5000; millimetre drivers: 1000)
  kFloat32Metres  ///< 32FC1 in metres (official TUM rosbags, most ROS drivers)
};

/// Declared depth format; a depth image whose type disagrees is rejected.
struct DepthSpec {
  DepthEncoding encoding = DepthEncoding::kUInt16Scaled;
  double factor = 5000.0;   ///< raw units per metre, used for kUInt16Scaled only
  double max_depth_m = 0.0; ///< readings beyond are invalid (0); 0 disables the cut
};

/// Pinhole camera with Brown-Conrady distortion (k1, k2, p1, p2, k3), as in
/// OpenCV and the TUM/Bonn calibration files.
struct CameraConfig {
  std::string name;
  int width = 640;
  int height = 480;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::array<double, 5> distortion{};  ///< k1, k2, p1, p2, k3
  double fps = 30.0;
  DepthSpec depth;
  double max_association_dt_s = 0.02;  ///< rgb/depth pairing tolerance of the dataset reader
  /// Groundtruth convention of the dataset: "camera" (TUM, synthetic) or
  /// "bonn_marker" (Bonn mocap marker poses, see eval::bonnMarkerToCamera).
  std::string groundtruth_frame = "camera";

  bool hasDistortion() const;
};

/// Throws geoyolo::Error naming `where` when the intrinsics cannot be a
/// camera's: principal point outside the image, focal lengths for a field of
/// view under 3 or over 175 degrees, distortion beyond +-10.
void checkIntrinsics(const CameraConfig& camera, const std::string& where);

/// The intrinsics recorded with the data (a bag's camera_info).
struct RecordedCamera {
  std::string source;  ///< e.g. "crowd.bag /camera/rgb/camera_info"
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::array<double, 5> distortion{};
};

/// The 640x480 driver defaults (fx = fy = 525, cx 319.5, cy 239.5, no
/// distortion) that uncalibrated OpenNI cameras publish, and the official
/// TUM bags carry instead of their calibration.
bool isOpenNiDefault(const RecordedCamera& recorded);

/// The recorded intrinsics replace the config's (they describe the data;
/// the config may have been guessed from a file name), except the OpenNI
/// defaults, which never replace another calibration. Returns a one-line
/// warning naming both when they disagree (more than 0.5 px, another image
/// size or other distortion), "" when they agree. Throws geoyolo::Error
/// (checkIntrinsics) when the recorded ones are not a camera's.
std::string adoptRecordedCamera(CameraConfig& camera, const RecordedCamera& recorded);

/// Parses "16UC1" / "32FC1" (the sensor_msgs encodings); throws on anything else.
DepthEncoding parseDepthEncoding(const std::string& text);
std::string toString(DepthEncoding encoding);

}  // namespace geoyolo::camera
