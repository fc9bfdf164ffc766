// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_bench_inpaint: plain vs edge-aware bilinear interpolation (docs/architecture.md
// 8) on real frames whose hidden pixels are known. Holes are cut into
// frames where the detector finds no person: random ellipses, and the
// (dilated) person masks YOLO finds in the dataset's other frames. Prints the
// mean absolute colour and depth error of the filled pixels.
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/dense/restoration.h"
#include "geoyolo_slam/detection/yolo_segmenter.h"
#include "geoyolo_slam/io/tum_dataset.h"

namespace {

struct Error {
  double colour = 0, depth = 0;
  size_t pixels = 0, depth_pixels = 0;
};

void accumulate(const cv::Mat& hole, const cv::Mat& bgr, const cv::Mat& depth, const geoyolo::io::RgbdFrame& truth,
                Error& e) {
  for (int y = 0; y < hole.rows; ++y) {
    for (int x = 0; x < hole.cols; ++x) {
      if (!hole.at<uint8_t>(y, x)) continue;
      const cv::Vec3b a = bgr.at<cv::Vec3b>(y, x), t = truth.bgr.at<cv::Vec3b>(y, x);
      e.colour += (std::abs(a[0] - t[0]) + std::abs(a[1] - t[1]) + std::abs(a[2] - t[2])) / 3.0;
      ++e.pixels;
      const float zt = truth.depth_m.at<float>(y, x), ze = depth.at<float>(y, x);
      if (zt > 0 && ze > 0) e.depth += std::abs(zt - ze), ++e.depth_pixels;
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string folder, model = "../shared/models/yolov8n-seg-320.onnx";
  double lambda_colour = geoyolo::dense::RestorationParams{}.lambda_colour;
  double lambda_depth = geoyolo::dense::RestorationParams{}.lambda_depth;
  int step = 15, ellipses = 4, seed = 7, reach = 400;
  try {
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        std::printf(
            "usage: geoyolo_bench_inpaint <dataset-folder> [--model M.onnx] [--lambda-colour L] [--lambda-depth L]\n"
            "                             [--step N] [--ellipses N] [--seed S] [--reach PX]\n"
            "  every N-th frame is segmented; frames without a person get the holes (N random ellipses\n"
            "  each, and every person mask of the other frames), filled by plain and edge-aware bilinear\n"
            "  interpolation and compared with the hidden pixels. --reach: how far the interpolation looks\n"
            "  for valid pixels (default 400, so that whole-person holes fill; the mapper's is 60)\n");
        return 0;
      } else if (a == "--model") {
        model = args.value();
      } else if (a == "--lambda-colour") {
        lambda_colour = std::stod(args.value());
      } else if (a == "--lambda-depth") {
        lambda_depth = std::stod(args.value());
      } else if (a == "--step") {
        step = std::max(1, std::stoi(args.value()));
      } else if (a == "--ellipses") {
        ellipses = std::stoi(args.value());
      } else if (a == "--seed") {
        seed = std::stoi(args.value());
      } else if (a == "--reach") {
        reach = std::max(1, std::stoi(args.value()));
      } else if (!a.empty() && a[0] == '-') {
        throw geoyolo::Error("unknown option " + a);
      } else {
        folder = a;
      }
    }
    if (folder.empty()) throw geoyolo::Error("no dataset folder given (--help)");
    const geoyolo::io::TumDatasetReader reader(folder, geoyolo::io::TumDatasetReader::Options{});
    geoyolo::detection::YoloSegmenter yolo({model, 320});
    std::vector<size_t> backgrounds;
    std::vector<cv::Mat> person_masks;
    const cv::Mat dilate = cv::getStructuringElement(cv::MORPH_ELLIPSE, {9, 9});  // as the dense mapper's 4 px
    for (size_t i = 0; i < reader.size(); i += static_cast<size_t>(step)) {
      const auto seg = yolo.segment(reader.load(i).bgr);
      cv::Mat persons = cv::Mat::zeros(seg.labels.size(), CV_8U);
      for (const auto& in : seg.instances) {
        if (in.class_name == "person") persons.setTo(255, seg.labels == in.id);
      }
      if (cv::countNonZero(persons) == 0) {
        backgrounds.push_back(i);
      } else if (cv::countNonZero(persons) > 2000) {
        cv::dilate(persons, persons, dilate);
        person_masks.push_back(persons);
      }
    }
    if (backgrounds.empty()) throw geoyolo::Error("no frame without a person in " + folder);
    std::mt19937 rng(static_cast<uint32_t>(seed));
    Error err[2][2];  // [holes: ellipses, person masks][plain, edge-aware]
    for (size_t b : backgrounds) {
      const geoyolo::io::RgbdFrame f = reader.load(b);
      std::vector<std::pair<int, cv::Mat>> holes;
      for (int k = 0; k < ellipses; ++k) {
        cv::Mat hole = cv::Mat::zeros(f.bgr.size(), CV_8U);
        std::uniform_int_distribution<int> w(20, 90), h(60, 220), cx(60, f.bgr.cols - 60), cy(60, f.bgr.rows - 60);
        cv::ellipse(hole, {cx(rng), cy(rng)}, {w(rng) / 2, h(rng) / 2}, std::uniform_real_distribution<double>(0, 30)(rng),
                    0, 360, cv::Scalar(255), -1);
        holes.emplace_back(0, hole);
      }
      for (const cv::Mat& m : person_masks) holes.emplace_back(1, m);
      for (const auto& [kind, hole] : holes) {
        for (int v = 0; v < 2; ++v) {
          cv::Mat bgr = f.bgr.clone(), depth = f.depth_m.clone();
          bgr.setTo(cv::Scalar(0, 0, 0), hole);
          depth.setTo(0, hole);
          geoyolo::dense::interpolateHoles(bgr, depth, hole, v ? lambda_colour : 0.0, v ? lambda_depth : 0.0, reach);
          accumulate(hole, bgr, depth, f, err[kind][v]);
        }
      }
    }
    std::printf("%zu frames without a person, %zu person masks from the others; lambda colour %.3f, depth %.2f\n\n",
                backgrounds.size(), person_masks.size(), lambda_colour, lambda_depth);
    std::printf("| holes | method | colour error (grey levels) | depth error (m) | pixels |\n|---|---|---|---|---|\n");
    const char* kinds[2] = {"random ellipses", "person masks"};
    const char* methods[2] = {"plain bilinear", "edge-aware bilinear"};
    for (int k = 0; k < 2; ++k) {
      for (int v = 0; v < 2; ++v) {
        const Error& e = err[k][v];
        std::printf("| %s | %s | %.3f | %.4f | %zu |\n", kinds[k], methods[v], e.pixels ? e.colour / e.pixels : 0.0,
                    e.depth_pixels ? e.depth / e.depth_pixels : 0.0, e.pixels);
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_bench_inpaint: %s\n", e.what());
    return 1;
  }
  return 0;
}
