// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <string>

#include "geoyolo_slam/synth/renderer.h"
#include "geoyolo_slam/synth/scene.h"

namespace geoyolo::synth {

struct SequenceOptions {
  std::string scenario = "walking_xyz";
  int frames = 300;
  uint32_t seed = 1;
  std::string out_dir;
  double fps = 30.0;
  double start_stamp = 1700000000.0;  ///< first rgb timestamp, seconds
  double depth_stamp_offset_s = 0.002;  ///< depth.txt stamps lag rgb.txt, as on a Kinect
  camera::Intrinsics intrinsics;  ///< config/synthetic.yaml holds the same values
  SensorModel sensor;
};

struct SequenceSummary {
  int frames = 0;
  double seconds = 0.0;  ///< wall time spent
  double mean_valid_depth_fraction = 0.0;
};

/// Renders a sequence and writes it in TUM layout under out_dir:
///   rgb/<stamp>.png, depth/<stamp>.png (16UC1, metres * 5000), rgb.txt,
///   depth.txt, groundtruth.txt (camera optical frame to world, TUM format),
///   masks/<stamp>.png (16UC1 instance ids, 0 = background), masks.txt
///   (`stamp masks/<stamp>.png id:moving:pixels ...` for every instance in
///   view; moving is 1/0), objects.json (instance id, class, COCO id, group,
///   scripted motion) and info.json (scenario, seed, intrinsics).
/// Frames render in parallel; the result depends only on the options.
/// Throws geoyolo::Error when out_dir cannot be written.
SequenceSummary generateSequence(const SequenceOptions& options);

/// Timestamp formatting shared by all list files ("%.6f").
std::string formatStamp(double stamp);

}  // namespace geoyolo::synth
