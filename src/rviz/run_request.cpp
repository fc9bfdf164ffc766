// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/rviz/run_request.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <iterator>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::rviz_panel {

namespace fs = std::filesystem;

namespace {

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

bool contains(const std::string& s, const char* what) { return s.find(what) != std::string::npos; }

std::string datasetName(const std::string& dataset) {
  fs::path p = fs::path(dataset).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  return fs::is_regular_file(p) ? p.stem().string() : p.filename().string();
}

}  // namespace

// The same rule as guess_config in scripts/geoyolo; keep the two together.
std::string guessConfig(const std::string& dataset, const std::string& config_dir) {
  const fs::path info = fs::path(dataset) / "info.json";
  if (fs::is_regular_file(info)) {
    std::ifstream f(info);
    const std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    if (contains(text, "geoyolo_synth")) return (fs::path(config_dir) / "synthetic.yaml").string();
  }
  // A folder of links into a recording (make_crowd_500.sh's) is that
  // recording's camera: the first image's real path counts as well.
  std::string name = lower(dataset);
  std::ifstream list(fs::path(dataset) / "rgb.txt");
  for (std::string line; std::getline(list, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string stamp, image;
    if (fields >> stamp >> image) {
      std::error_code ec;
      const fs::path real = fs::canonical(fs::path(dataset) / image, ec);
      if (!ec) name += " " + lower(real.string());
    }
    break;
  }
  const char* file = contains(name, "bonn")                                     ? "bonn.yaml"
                     : (contains(name, "freiburg1") || contains(name, "fr1")) ? "tum_fr1.yaml"
                     : (contains(name, "freiburg2") || contains(name, "fr2")) ? "tum_fr2.yaml"
                                                                              : "tum_fr3.yaml";
  return (fs::path(config_dir) / file).string();
}

std::string outputDirOf(const RunRequest& request, const std::string& home) {
  if (!request.output_dir.empty()) return request.output_dir;
  return (fs::path(home) / ".ros" / "geoyolo" / datasetName(request.dataset)).string();
}

std::vector<std::string> roslaunchArguments(const RunRequest& r, const std::string& config_dir,
                                            const std::string& home) {
  if (r.dataset.empty()) throw Error("choose a dataset: a TUM/Bonn folder or a .bag file");
  if (fs::is_directory(r.dataset)) {
    const fs::path dir(r.dataset);
    if (!fs::is_regular_file(dir / "rgb.txt") || !fs::is_regular_file(dir / "depth.txt"))
      throw Error(r.dataset + " is not a TUM/Bonn dataset folder (no rgb.txt and depth.txt)");
  } else if (fs::is_regular_file(r.dataset)) {
    if (fs::path(r.dataset).extension() != ".bag") throw Error(r.dataset + " is neither a folder nor a .bag file");
  } else {
    throw Error("no such dataset: " + r.dataset);
  }
  const std::string config = r.config.empty() ? guessConfig(r.dataset, config_dir) : r.config;
  if (!fs::is_regular_file(config)) throw Error("no such config: " + config);
  if (!r.model.empty() && !fs::is_regular_file(r.model)) throw Error("no such model: " + r.model);
  if (!(r.rate > 0) || !std::isfinite(r.rate)) throw Error("the playback rate must be positive");
  std::vector<std::string> args = {"geoyolo_slam",
                                   "slam.launch",
                                   "source:=" + r.dataset,
                                   "config:=" + config,
                                   "output_dir:=" + outputDirOf(r, home),
                                   std::string("lockstep:=") + (r.lockstep ? "true" : "false"),
                                   "rviz:=false",
                                   "measure:=false"};
  if (!r.lockstep) args.push_back("rate:=" + std::to_string(r.rate));
  if (!r.model.empty()) {
    args.push_back("detection:=true");
    args.push_back("model:=" + r.model);
    // Real time on a CPU: only keyframes are segmented, tracking never waits.
    if (!r.lockstep) args.push_back("keyframe_masks:=true");
  }
  return args;
}

std::string describeRunState(uint8_t state, uint32_t frames_done, uint32_t frames_total, const std::string& message,
                             const std::vector<std::string>& output_paths) {
  const std::string frames =
      std::to_string(frames_done) + (frames_total ? " / " + std::to_string(frames_total) : std::string()) + " frames";
  switch (state) {
    case 0:
      return "started: " + (frames_total ? std::to_string(frames_total) + " frames" : std::string("playing"));
    case 1:  // the message: what went wrong in the graph so far (the player's health report)
      return "running: " + frames + (message.empty() ? "" : "; " + message);
    case 2: {
      std::string s = "completed: " + frames;
      if (!output_paths.empty()) s += "; outputs in " + fs::path(output_paths.front()).parent_path().string();
      return s + (message.empty() ? "" : "; " + message);
    }
    case 3:
      return "failed: " + (message.empty() ? std::string("see the log") : message);
    default:
      return "unknown run state " + std::to_string(state);
  }
}

}  // namespace geoyolo::rviz_panel
