// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_detect: YOLOv8-seg instance segmentation of images.
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/common/json.h"
#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/detection/mask_source.h"
#include "geoyolo_slam/detection/yolo_segmenter.h"
#include "geoyolo_slam/io/atomic_file.h"

namespace fs = std::filesystem;
using namespace geoyolo;

namespace {

void usage(FILE* out) {
  std::fprintf(out,
               "usage: geoyolo_detect --model M.onnx [--size 640|320] [--conf 0.25] [--classes classes.yaml]\n"
               "                      [--json FILE] [--overlay DIR] [--masks-out DIR] <image-or-folder>...\n\n"
               "Instance segmentation with a YOLOv8-seg ONNX model through OpenCV DNN. Prints one line per\n"
               "instance and a timing table; --json writes {\"frames\": [{\"file\", \"instances\": [...]}]};\n"
               "--overlay writes each image with its masks and boxes drawn; --masks-out saves label PNG + JSON per\n"
               "image, for `run --masks <DIR>` (slow networks offline, SLAM runs reuse them).\n");
}

cv::Mat overlay(const cv::Mat& bgr, const detection::Segmentation& seg) {
  cv::Mat out = bgr.clone();
  for (const auto& inst : seg.instances) {
    const cv::Scalar colour((inst.id * 67) % 255, (inst.id * 151) % 255, (inst.id * 29 + 100) % 255);
    cv::Mat tint(out.size(), out.type(), colour);
    cv::Mat blended;
    cv::addWeighted(out, 0.5, tint, 0.5, 0, blended);
    blended.copyTo(out, seg.labels == inst.id);
    cv::rectangle(out, inst.box, colour, 2);
    char text[96];
    std::snprintf(text, sizeof(text), "%s %.2f", inst.class_name.c_str(), inst.score);
    cv::putText(out, text, inst.box.tl() + cv::Point(2, 16), cv::FONT_HERSHEY_SIMPLEX, 0.55, colour, 2);
  }
  return out;
}


}  // namespace

int main(int argc, char** argv) {
  detection::SegmenterParams params;
  std::string json_path, overlay_dir, classes_path, masks_dir;
  std::vector<std::string> inputs;
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw Error(a + " needs a value");
        return argv[++i];
      };
      if (a == "-h" || a == "--help") {
        usage(stdout);
        return 0;
      } else if (a == "--model") {
        params.model_path = value();
      } else if (a == "--size") {
        params.input_size = std::stoi(value());
      } else if (a == "--conf") {
        params.confidence = std::stof(value());
      } else if (a == "--classes") {
        classes_path = value();
      } else if (a == "--json") {
        json_path = value();
      } else if (a == "--overlay") {
        overlay_dir = value();
      } else if (a == "--masks-out") {
        masks_dir = value();
      } else if (!a.empty() && a[0] == '-') {
        throw Error("unknown option " + a);
      } else {
        inputs.push_back(a);
      }
    }
    if (params.model_path.empty() || inputs.empty()) {
      usage(stderr);
      return 2;
    }
    std::vector<std::string> files;
    for (const std::string& in : inputs) {
      if (fs::is_directory(in)) {
        std::vector<std::string> found;
        for (const auto& e : fs::directory_iterator(in)) {
          const std::string ext = e.path().extension().string();
          if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") found.push_back(e.path().string());
        }
        std::sort(found.begin(), found.end());
        files.insert(files.end(), found.begin(), found.end());
      } else if (fs::is_regular_file(in)) {
        files.push_back(in);
      } else {
        throw Error("image or folder not found: " + in);
      }
    }
    const detection::ClassGroups groups = classes_path.empty() ? detection::ClassGroups() : detection::ClassGroups::fromYaml(classes_path);
    detection::YoloSegmenter segmenter(params, groups);
    if (!overlay_dir.empty()) io::ensureDirectory(overlay_dir);
    TimingLog timing;
    std::string json = "{\"model\": \"" + jsonEscape(params.model_path) + "\", \"input_size\": " +
                       std::to_string(params.input_size) + ", \"frames\": [";
    for (size_t f = 0; f < files.size(); ++f) {
      const cv::Mat bgr = cv::imread(files[f], cv::IMREAD_COLOR);
      if (bgr.empty()) throw Error("cannot read image " + files[f]);
      detection::SegmenterTimings t;
      const detection::Segmentation seg = segmenter.segment(bgr, &t);
      timing.add("preprocess", t.preprocess);
      timing.add("inference", t.inference);
      timing.add("decode", t.decode);
      std::printf("%s: %zu instances\n", files[f].c_str(), seg.instances.size());
      json += std::string(f ? ", " : "") + "{\"file\": \"" + jsonEscape(files[f]) + "\", \"instances\": " +
              detection::instancesJson(seg);
      for (const auto& in : seg.instances) {
        std::printf("  %-14s %.2f  box %d %d %d %d  area %u  %s\n", in.class_name.c_str(), in.score, in.box.x, in.box.y,
                    in.box.width, in.box.height, in.area, detection::toString(in.group).c_str());
      }
      if (!masks_dir.empty()) detection::writeSegmentation(masks_dir, fs::path(files[f]).stem().string(), seg);
      json += "}";
      if (!overlay_dir.empty()) {
        const std::string out = (fs::path(overlay_dir) / (fs::path(files[f]).stem().string() + "_overlay.png")).string();
        if (!cv::imwrite(out, overlay(bgr, seg))) throw Error("cannot write " + out);
      }
    }
    json += "]}\n";
    if (!json_path.empty()) io::writeFileAtomically(json_path, json);
    std::printf("\n%zu images at %dx%d\n%s", files.size(), params.input_size, params.input_size, timing.table().c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_detect: error: %s\n", e.what());
    return 1;
  }
}
