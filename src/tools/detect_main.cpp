// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_detect: YOLOv8-seg instance segmentation of images.
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/common/json.h"
#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/detection/mask_source.h"
#include "geoyolo_slam/detection/yolo_segmenter.h"
#include "geoyolo_slam/io/atomic_file.h"
#include "geoyolo_slam/io/depth.h"
#include "geoyolo_slam/io/tum_dataset.h"

namespace fs = std::filesystem;
using namespace geoyolo;

namespace {

void usage(FILE* out) {
  std::fprintf(out,
               "usage: geoyolo_detect --model M.onnx [--size S] [--conf 0.25] [--classes classes.yaml]\n"
               "                      [--json FILE] [--overlay DIR] [--masks-out DIR] [--frames N] [--quiet]\n"
               "                      [--row] <image-or-folder-or-dataset>...\n\n"
               "Instance segmentation with a YOLOv8-seg ONNX model through OpenCV DNN. Prints one line per\n"
               "instance and a timing table; --json writes {\"frames\": [{\"file\", \"instances\": [...]}]};\n"
               "--overlay writes each image with its masks and boxes drawn; --masks-out saves label PNG + JSON per\n"
               "image, for `run --masks <DIR>` (slow networks offline, SLAM runs reuse them).\n"
               "A TUM/Bonn dataset folder (rgb.txt + depth.txt) is read with its associated depth, and depth\n"
               "completion inside the masks is timed and counted too. --frames N keeps the first N images,\n"
               "--quiet drops the per-instance lines, --row prints one markdown row of medians (for bench detect).\n"
               "--size S: the input size; left out, it is read from the ONNX file (a size that disagrees is an error).\n");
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
  size_t max_frames = 0;
  bool quiet = false, row = false;
  try {
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        usage(stdout);
        return 0;
      } else if (a == "--model") {
        params.model_path = args.value();
      } else if (a == "--size") {
        params.input_size = std::stoi(args.value());
      } else if (a == "--conf") {
        params.confidence = std::stof(args.value());
      } else if (a == "--classes") {
        classes_path = args.value();
      } else if (a == "--json") {
        json_path = args.value();
      } else if (a == "--overlay") {
        overlay_dir = args.value();
      } else if (a == "--masks-out") {
        masks_dir = args.value();
      } else if (a == "--frames") {
        max_frames = static_cast<size_t>(std::stoul(args.value()));
      } else if (a == "--quiet") {
        quiet = true;
      } else if (a == "--row") {
        row = quiet = true;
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
    // An image file, or a depth file to complete inside the masks (empty for none).
    std::vector<std::string> files, depth_files;
    for (const std::string& in : inputs) {
      if (fs::is_directory(in) && fs::exists(fs::path(in) / "rgb.txt") && fs::exists(fs::path(in) / "depth.txt")) {
        const io::TumDatasetReader dataset(in, io::TumDatasetReader::Options{});
        for (const io::FrameRecord& r : dataset.records()) {
          files.push_back(r.rgb_path);
          depth_files.resize(files.size() - 1);
          depth_files.push_back(r.depth_path);
        }
      } else if (fs::is_directory(in)) {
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
    depth_files.resize(files.size());
    if (max_frames > 0 && files.size() > max_frames) files.resize(max_frames), depth_files.resize(max_frames);
    if (files.empty()) throw Error("no .png/.jpg images found in the inputs");
    const detection::ClassGroups groups = classes_path.empty() ? detection::ClassGroups() : detection::ClassGroups::fromYaml(classes_path);
    detection::YoloSegmenter segmenter(params, groups);
    params.input_size = segmenter.params().input_size;  // read from the model when not given
    if (!overlay_dir.empty()) io::ensureDirectory(overlay_dir);
    TimingLog timing;
    detection::DepthCompletionStats completion;
    size_t depth_frames = 0, instances = 0;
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
      timing.add("segment total", t.preprocess + t.inference + t.decode);
      instances += seg.instances.size();
      if (!depth_files[f].empty()) {
        const cv::Mat raw = cv::imread(depth_files[f], cv::IMREAD_UNCHANGED);
        cv::Mat depth = io::decodeDepth(raw, camera::DepthSpec{}, depth_files[f]);
        ScopedTimer timer(&timing, "depth completion");
        const detection::DepthCompletionStats s = detection::completeDepthInMasks(depth, seg.labels);
        timer.stop();
        completion.holes_in_masks += s.holes_in_masks;
        completion.filled += s.filled;
        ++depth_frames;
      }
      if (!quiet) std::printf("%s: %zu instances\n", files[f].c_str(), seg.instances.size());
      json += std::string(f ? ", " : "") + "{\"file\": \"" + jsonEscape(files[f]) + "\", \"instances\": " +
              detection::instancesJson(seg);
      for (const auto& in : seg.instances) {
        if (quiet) break;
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
    if (row) {
      // | size | images | instances/img | preprocess | inference | decode | completion | total | holes filled |
      auto med = [&](const char* stage) { return timing.summary(stage).median; };
      const double total = med("segment total") + (depth_frames ? med("depth completion") : 0.0);
      char completion_ms[32] = "-", filled[48] = "-";
      if (depth_frames) {
        std::snprintf(completion_ms, sizeof(completion_ms), "%.1f", med("depth completion"));
        std::snprintf(filled, sizeof(filled), "%.1f %% of %zu", 100 * completion.filledFraction(), completion.holes_in_masks);
      }
      std::printf("| %d | %zu | %.1f | %.1f | %.1f / %.1f | %.1f | %s | %.1f | %s |\n", params.input_size, files.size(),
                  static_cast<double>(instances) / static_cast<double>(files.size()), med("preprocess"),
                  med("inference"), timing.summary("inference").p90, med("decode"), completion_ms, total, filled);
      return 0;
    }
    std::printf("\n%zu images at %dx%d\n%s", files.size(), params.input_size, params.input_size, timing.table().c_str());
    if (depth_frames) {
      std::printf("depth completion in %zu frames: %zu holes inside masks, %zu filled (%.1f %%)\n", depth_frames,
                  completion.holes_in_masks, completion.filled, 100 * completion.filledFraction());
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_detect: error: %s\n", e.what());
    return 1;
  }
}
