// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_learn_orb_pattern: learns the ORB binary-test pattern from images.
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/features/pattern_learning.h"
#include "geoyolo_slam/io/atomic_file.h"

namespace fs = std::filesystem;

int main(int argc, char** argv) {
  std::string out;
  size_t candidates = 20000;
  std::vector<std::string> inputs;
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "-h" || a == "--help") {
        std::printf(
            "usage: geoyolo_learn_orb_pattern --out orb_pattern_table.inc [--candidates N] <image|folder>...\n\n"
            "Learns the 256 ORB tests (uncorrelated, balanced, on steered FAST patches) and writes\n"
            "them as C++ source for src/features/orb_pattern_table.inc.\n");
        return 0;
      } else if (a == "--out" && i + 1 < argc) {
        out = argv[++i];
      } else if (a == "--candidates" && i + 1 < argc) {
        candidates = std::stoul(argv[++i]);
      } else {
        inputs.push_back(a);
      }
    }
    if (out.empty() || inputs.empty()) {
      std::fprintf(stderr, "usage: geoyolo_learn_orb_pattern --out FILE <image|folder>...\n");
      return 2;
    }
    std::vector<std::string> files;
    for (const std::string& in : inputs) {
      if (fs::is_directory(in)) {
        for (const auto& e : fs::directory_iterator(in)) {
          const std::string ext = e.path().extension().string();
          if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") files.push_back(e.path().string());
        }
      } else if (fs::is_regular_file(in)) {
        files.push_back(in);
      } else {
        throw geoyolo::Error("not found: " + in);
      }
    }
    std::sort(files.begin(), files.end());
    geoyolo::features::OrbExtractor extractor({}, geoyolo::features::gaussianTestPattern(1));
    std::vector<geoyolo::features::OrbExtractor::SteeredPatch> patches;
    for (const std::string& f : files) {
      const cv::Mat grey = cv::imread(f, cv::IMREAD_GRAYSCALE);
      if (grey.empty()) throw geoyolo::Error("cannot read image " + f);
      extractor.steeredPatches(grey, patches);
    }
    geoyolo::features::PatternLearningStats stats;
    const auto pattern = geoyolo::features::learnTestPattern(patches, candidates, 2011, &stats);
    char provenance[256];
    std::snprintf(provenance, sizeof(provenance),
                  "%zu images, %zu steered patches, %zu candidates; mean |bit mean - 0.5| %.3f, max |corr| %.2f",
                  files.size(), stats.patches, stats.candidates, stats.mean_bit_balance, stats.max_correlation);
    geoyolo::io::writeFileAtomically(out, geoyolo::features::patternTableSource(pattern, provenance));
    std::printf("wrote %s: %s\n", out.c_str(), provenance);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_learn_orb_pattern: error: %s\n", e.what());
    return 1;
  }
}
