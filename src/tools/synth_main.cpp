// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_synth: writes a deterministic synthetic dynamic RGB-D sequence.
#include <cstdio>
#include <string>

#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/synth/sequence.h"

namespace {
void usage(FILE* out) {
  std::string names;
  for (const auto& n : geoyolo::synth::scenarioNames()) names += " " + n;
  std::fprintf(out,
               "usage: geoyolo_synth --out DIR [--scenario NAME] [--frames N] [--seed S] [--max-depth M]\n"
               "\n"
               "Renders a textured room seen by a moving RGB-D camera (640x480, 30 Hz, TUM layout,\n"
               "depth PNG / 5000) with ground-truth poses and instance masks.\n"
               "  --scenario  <content>_<motion> (default walking_xyz):%s\n"
               "  --frames    number of frames (default 300)\n"
               "  --seed      noise / texture seed (default 1)\n"
               "  --max-depth no depth beyond M metres (default 4.5, the Kinect's range; e.g. 2 leaves\n"
               "              the far walls without depth, as black or distant surfaces do)\n",
               names.c_str());
}
}  // namespace

int main(int argc, char** argv) {
  geoyolo::synth::SequenceOptions o;
  try {
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        usage(stdout);
        return 0;
      } else if (a == "--out") {
        o.out_dir = args.value();
      } else if (a == "--scenario") {
        o.scenario = args.value();
      } else if (a == "--frames") {
        o.frames = std::stoi(args.value());
      } else if (a == "--max-depth") {
        o.sensor.max_depth_m = std::stod(args.value());
        if (!(o.sensor.max_depth_m > o.sensor.min_depth_m)) {
          throw geoyolo::Error("--max-depth must be above the sensor's minimum range (0.4 m)");
        }
      } else if (a == "--seed") {
        o.seed = static_cast<uint32_t>(std::stoul(args.value()));
      } else {
        throw geoyolo::Error("unknown argument " + a);
      }
    }
    if (o.out_dir.empty()) {
      usage(stderr);
      return 2;
    }
    const auto s = geoyolo::synth::generateSequence(o);
    std::printf("wrote %d frames of %s (seed %u) to %s in %.1f s (%.1f ms/frame), valid depth %.1f%%\n",
                s.frames, o.scenario.c_str(), o.seed, o.out_dir.c_str(), s.seconds,
                1000.0 * s.seconds / s.frames, 100.0 * s.mean_valid_depth_fraction);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_synth: error: %s\n", e.what());
    return 1;
  }
}
