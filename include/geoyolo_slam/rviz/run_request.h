// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace geoyolo::rviz_panel {

/// What the run panel asks for (docs/architecture.md 9, run control): one run of
/// slam.launch over a dataset folder or bag. Kept free of Qt and ROS so that
/// it is tested alone.
struct RunRequest {
  std::string dataset;     ///< TUM/Bonn folder (rgb.txt, depth.txt) or a .bag
  std::string config;      ///< camera + SLAM YAML; empty: guessed from the dataset's name
  std::string model;       ///< YOLOv8-seg ONNX; empty: no detection node
  std::string output_dir;  ///< empty: <home>/.ros/geoyolo/<dataset name>
  bool lockstep = false;   ///< true: every frame, deterministic; false: real time
  double rate = 1.0;       ///< playback speed in real time
};

/// The camera YAML for a dataset, as `scripts/geoyolo run` guesses it:
/// synthetic (info.json of geoyolo_synth), bonn, tum_fr1, tum_fr2, else tum_fr3.
std::string guessConfig(const std::string& dataset, const std::string& config_dir);

/// The output folder a request writes to (see RunRequest::output_dir).
std::string outputDirOf(const RunRequest& request, const std::string& home);

/// Checks the request and returns the arguments of
/// `roslaunch geoyolo_slam slam.launch ...` (rviz and the measure node stay
/// off: the panel lives in a running rviz). Throws geoyolo::Error with a
/// message for the user: no dataset, a folder that is not a TUM/Bonn layout,
/// a missing config or model, a rate that is not positive.
std::vector<std::string> roslaunchArguments(const RunRequest& request, const std::string& config_dir,
                                            const std::string& home);

/// One line for the panel's status from a geoyolo_slam/RunState message: its
/// message is the cause of a failure, or what went wrong in the graph so far
/// (the player's health report: a local mapping node that died).
std::string describeRunState(uint8_t state, uint32_t frames_done, uint32_t frames_total, const std::string& message,
                             const std::vector<std::string>& output_paths);

}  // namespace geoyolo::rviz_panel
