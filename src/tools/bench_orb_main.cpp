// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_bench_orb: our ORB extractor against cv::ORB on a TUM/Bonn folder.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/io/tum_dataset.h"

namespace {
// Share of the cells of a 16 x 12 grid that hold at least one keypoint.
double coverage(const std::vector<cv::KeyPoint>& kps, cv::Size size) {
  constexpr int cols = 16, rows = 12;
  std::vector<char> cell(cols * rows, 0);
  for (const auto& k : kps) {
    const int c = std::clamp(static_cast<int>(k.pt.x * cols / size.width), 0, cols - 1);
    const int r = std::clamp(static_cast<int>(k.pt.y * rows / size.height), 0, rows - 1);
    cell[static_cast<size_t>(r * cols + c)] = 1;
  }
  return std::count(cell.begin(), cell.end(), 1) / static_cast<double>(cell.size());
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    std::printf("usage: geoyolo_bench_orb <dataset-folder> [--frames N] [--features N]\n\n"
                "ms per frame (median, p90), features and 16x12-grid coverage of our ORB extractor and cv::ORB.\n");
    return argc < 2 ? 2 : 0;
  }
  try {
    int frames = 100, n_features = 1000;
    for (int i = 2; i + 1 < argc; i += 2) {
      const std::string a = argv[i];
      if (a == "--frames") frames = std::stoi(argv[i + 1]);
      else if (a == "--features") n_features = std::stoi(argv[i + 1]);
      else throw geoyolo::Error("unknown option " + a);
    }
    geoyolo::io::TumDatasetReader reader(argv[1], {});
    geoyolo::features::OrbParams params;
    params.n_features = n_features;
    geoyolo::features::OrbExtractor ours(params);
    auto theirs = cv::ORB::create(n_features, 1.2f, 8);
    geoyolo::TimingLog log;
    double cov_ours = 0, cov_cv = 0, n_ours = 0, n_cv = 0;
    const int n = std::min<int>(frames, static_cast<int>(reader.size()));
    for (int i = 0; i < n; ++i) {
      const geoyolo::io::RgbdFrame f = reader.load(static_cast<size_t>(i));
      cv::Mat grey;
      cv::cvtColor(f.bgr, grey, cv::COLOR_BGR2GRAY);
      std::vector<cv::KeyPoint> k1, k2;
      cv::Mat d1, d2;
      {
        geoyolo::ScopedTimer t(&log, "geoyolo ORB (ours)");
        ours.extract(grey, k1, d1);
      }
      {
        geoyolo::ScopedTimer t(&log, "cv::ORB");
        theirs->detectAndCompute(grey, cv::noArray(), k2, d2);
      }
      cov_ours += coverage(k1, grey.size());
      cov_cv += coverage(k2, grey.size());
      n_ours += static_cast<double>(k1.size());
      n_cv += static_cast<double>(k2.size());
    }
    std::printf("%d frames of %s, %d features requested, %d threads available\n\n", n, argv[1], n_features,
                cv::getNumThreads());
    std::printf("%-22s %10s %10s %10s %14s\n", "extractor", "median ms", "p90 ms", "features", "grid coverage");
    const auto a = log.summary("geoyolo ORB (ours)"), b = log.summary("cv::ORB");
    std::printf("%-22s %10.2f %10.2f %10.0f %13.1f%%\n", "geoyolo ORB (ours)", a.median, a.p90, n_ours / n, 100 * cov_ours / n);
    std::printf("%-22s %10.2f %10.2f %10.0f %13.1f%%\n", "cv::ORB", b.median, b.p90, n_cv / n, 100 * cov_cv / n);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_bench_orb: error: %s\n", e.what());
    return 1;
  }
}
