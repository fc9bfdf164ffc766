// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/synth/sequence.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/common/json.h"
#include "geoyolo_slam/io/atomic_file.h"
#include "geoyolo_slam/io/depth.h"
#include "geoyolo_slam/io/trajectory_io.h"

namespace fs = std::filesystem;

namespace geoyolo::synth {

std::string formatStamp(double stamp) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6f", stamp);
  return buf;
}

namespace {

struct FrameStats {
  std::map<uint16_t, int> pixels;  // instance id -> visible pixel count
  std::map<uint16_t, bool> moving;
  double valid_depth_fraction = 0;
};

void writeImage(const std::string& path, const cv::Mat& image) {
  if (!cv::imwrite(path, image)) throw Error("cannot write image " + path);
}


}  // namespace

SequenceSummary generateSequence(const SequenceOptions& o) {
  if (o.frames <= 0) throw Error("--frames must be positive");
  if (o.out_dir.empty()) throw Error("no output folder given");
  SceneContent content;
  CameraMotion motion;
  parseScenario(o.scenario, content, motion);
  const SyntheticScene scene(content, motion, o.seed);
  const auto t0 = std::chrono::steady_clock::now();
  for (const char* sub : {"rgb", "depth", "masks"}) io::ensureDirectory((fs::path(o.out_dir) / sub).string());

  std::vector<FrameStats> stats(static_cast<size_t>(o.frames));
  std::vector<std::string> errors(static_cast<size_t>(o.frames));
  // One frame per task: renders are independent and their noise is hashed
  // from (seed, frame), so the output does not depend on scheduling.
  cv::parallel_for_(cv::Range(0, o.frames), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) {
      try {
        const double t = i / o.fps;
        const std::string stamp = formatStamp(o.start_stamp + t);
        const RenderedView view = renderView(scene.boxesAt(t), scene.cameraPose(t), o.intrinsics);
        cv::Mat bgr, depth;
        applySensorModel(view, o.sensor, o.seed, static_cast<uint32_t>(i), bgr, depth);
        writeImage((fs::path(o.out_dir) / "rgb" / (stamp + ".png")).string(), bgr);
        writeImage((fs::path(o.out_dir) / "depth" / (formatStamp(o.start_stamp + t + o.depth_stamp_offset_s) + ".png")).string(),
                   io::encodeDepth16(depth, 5000.0));
        writeImage((fs::path(o.out_dir) / "masks" / (stamp + ".png")).string(), view.labels);
        FrameStats& s = stats[static_cast<size_t>(i)];
        for (int r = 0; r < view.labels.rows; ++r) {
          const uint16_t* l = view.labels.ptr<uint16_t>(r);
          for (int c = 0; c < view.labels.cols; ++c) {
            if (l[c]) ++s.pixels[l[c]];
          }
        }
        for (const auto& [id, n] : s.pixels) s.moving[id] = scene.isMoving(id, t);
        s.valid_depth_fraction = cv::countNonZero(depth) / static_cast<double>(depth.total());
      } catch (const std::exception& e) {
        errors[static_cast<size_t>(i)] = e.what();
      }
    }
  });
  for (const std::string& e : errors) {
    if (!e.empty()) throw Error(e);
  }

  std::string rgb_txt = "# color images\n# timestamp filename\n";
  std::string depth_txt = "# depth maps (16-bit PNG, metres * 5000)\n# timestamp filename\n";
  std::string masks_txt =
      "# ground-truth instance masks (16-bit PNG, 0 = background)\n"
      "# timestamp filename id:moving:pixels ...\n";
  io::Trajectory gt;
  double valid = 0;
  for (int i = 0; i < o.frames; ++i) {
    const double t = i / o.fps;
    const std::string stamp = formatStamp(o.start_stamp + t);
    const std::string dstamp = formatStamp(o.start_stamp + t + o.depth_stamp_offset_s);
    rgb_txt += stamp + " rgb/" + stamp + ".png\n";
    depth_txt += dstamp + " depth/" + dstamp + ".png\n";
    masks_txt += stamp + " masks/" + stamp + ".png";
    const FrameStats& s = stats[static_cast<size_t>(i)];
    for (const auto& [id, n] : s.pixels) {
      masks_txt += " " + std::to_string(id) + ":" + (s.moving.at(id) ? "1" : "0") + ":" + std::to_string(n);
    }
    masks_txt += "\n";
    gt.push_back({o.start_stamp + t, scene.cameraPose(t)});
    valid += s.valid_depth_fraction;
  }
  const fs::path dir(o.out_dir);
  io::writeFileAtomically((dir / "rgb.txt").string(), rgb_txt);
  io::writeFileAtomically((dir / "depth.txt").string(), depth_txt);
  io::writeFileAtomically((dir / "masks.txt").string(), masks_txt);
  io::writeFileAtomically((dir / "groundtruth.txt").string(),
                          "# ground truth trajectory (camera optical frame to world)\n"
                          "# timestamp tx ty tz qx qy qz qw\n" +
                              io::formatTumTrajectory(gt));

  std::string objects = "{\"instances\": [\n";
  for (size_t k = 0; k < scene.instances().size(); ++k) {
    const InstanceInfo& in = scene.instances()[k];
    objects += "  {\"id\": " + std::to_string(in.id) + ", \"class_name\": \"" + jsonEscape(in.class_name) +
               "\", \"coco_class_id\": " + std::to_string(in.coco_class_id) + ", \"group\": \"" +
               jsonEscape(in.group) + "\", \"motion\": \"" + jsonEscape(in.motion) + "\"}" +
               (k + 1 < scene.instances().size() ? ",\n" : "\n");
  }
  objects += "]}\n";
  io::writeFileAtomically((dir / "objects.json").string(), objects);
  char info[512];
  std::snprintf(info, sizeof(info),
                "{\"generator\": \"geoyolo_synth\", \"scenario\": \"%s\", \"seed\": %u, \"frames\": %d, "
                "\"fps\": %.3f, \"width\": %d, \"height\": %d, \"fx\": %.3f, \"fy\": %.3f, "
                "\"cx\": %.3f, \"cy\": %.3f, \"depth_factor\": 5000, \"max_depth_m\": %.3f}\n",
                jsonEscape(o.scenario).c_str(), o.seed, o.frames, o.fps, o.intrinsics.width,
                o.intrinsics.height, o.intrinsics.fx, o.intrinsics.fy, o.intrinsics.cx, o.intrinsics.cy,
                o.sensor.max_depth_m);
  io::writeFileAtomically((dir / "info.json").string(), info);

  SequenceSummary summary;
  summary.frames = o.frames;
  summary.mean_valid_depth_fraction = valid / o.frames;
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace geoyolo::synth
