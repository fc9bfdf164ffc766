// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_bench_dense: dense-map quality on a synthetic sequence (issue 6).
// Runs the SLAM (oracle masks, lockstep) once and feeds every keyframe to four
// dense mappers -- raw fusion, moving pixels removed, + restoration, +
// OctoMap carving -- then scores each cloud against the scene's exact
// geometry: ghost ratio, accuracy, completeness behind the moving objects.
#include <yaml-cpp/yaml.h>

#include <pcl/common/transforms.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/dense/dense_config.h"
#include "geoyolo_slam/dense/dense_eval.h"
#include "geoyolo_slam/detection/mask_source.h"
#include "geoyolo_slam/eval/trajectory_eval.h"
#include "geoyolo_slam/io/atomic_file.h"
#include "geoyolo_slam/io/frame_source.h"
#include "geoyolo_slam/system/dense_feed.h"
#include "geoyolo_slam/system/frame_pipeline.h"
#include "geoyolo_slam/system/slam_system.h"

namespace fs = std::filesystem;
using namespace geoyolo;

namespace {

void usage(FILE* out) {
  std::fprintf(out,
               "usage: geoyolo_bench_dense <synthetic-folder> --config FILE [--max-frames N]\n"
               "                           [--poses slam|groundtruth] [--out DIR]\n"
               "  the folder must come from geoyolo_synth (info.json, masks.txt, groundtruth.txt)\n"
               "  --poses groundtruth  feed the dense mappers true poses (isolates the dense stage)\n"
               "  --out DIR            also save each variant's cloud as DIR/<variant>.ply\n");
}

size_t peakRssKiB() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stoul(line.substr(6));
  return 0;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5))];
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::string folder, config_path, poses = "slam", out_dir;
    long max_frames = -1;
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        usage(stdout);
        return 0;
      } else if (a == "--config") {
        config_path = args.value();
      } else if (a == "--max-frames") {
        max_frames = std::stol(args.value());
      } else if (a == "--poses") {
        poses = args.value();
      } else if (a == "--out") {
        out_dir = args.value();
      } else if (!a.empty() && a[0] != '-' && folder.empty()) {
        folder = a;
      } else {
        usage(stderr);
        throw Error("unknown argument " + a);
      }
    }
    if (folder.empty() || config_path.empty()) {
      usage(stderr);
      return 2;
    }
    if (poses != "slam" && poses != "groundtruth") throw Error("--poses must be slam or groundtruth");
    const std::string info_path = (fs::path(folder) / "info.json").string();
    if (!fs::exists(info_path)) throw Error(folder + " has no info.json: not a geoyolo_synth sequence");
    const YAML::Node info = YAML::LoadFile(info_path);  // JSON is YAML
    synth::SceneContent content;
    synth::CameraMotion motion;
    synth::parseScenario(info["scenario"].as<std::string>(), content, motion);
    const synth::SyntheticScene scene(content, motion, info["seed"].as<uint32_t>());
    camera::Intrinsics K;
    K.width = info["width"].as<int>(), K.height = info["height"].as<int>();
    K.fx = info["fx"].as<double>(), K.fy = info["fy"].as<double>(), K.cx = info["cx"].as<double>(),
    K.cy = info["cy"].as<double>();

    system::SlamConfig config = system::loadSlamConfig(config_path);
    const dense::DenseParams base = dense::loadDenseParams(config_path);
    io::TumDatasetReader::Options ro;
    ro.max_association_dt_s = config.camera.max_association_dt_s;
    ro.depth = config.camera.depth;
    const io::TumFolderSource reader(folder, ro);
    detection::OracleMaskSource oracle(folder);
    // The runner's and the nodes' per-frame chain, with masks on every frame.
    system::FramePipeline::Params chain;
    chain.timing = system::MaskTiming::kEveryFrame;
    system::FramePipeline::configure(config, chain.timing);
    system::SlamSystem slam(config, system::MappingMode::kLockstep);
    system::FramePipeline pipeline(slam, chain);

    struct Variant {
      const char* name;
      dense::DenseParams params;
      std::unique_ptr<dense::DenseMapper> mapper;
    };
    std::vector<Variant> variants(4);
    variants[0] = {"raw fusion", base, nullptr};
    variants[0].params.remove_moving = false;
    variants[0].params.carve_cloud = false;
    variants[1] = {"moving removed", base, nullptr};
    variants[1].params.restore = false;
    variants[1].params.carve_cloud = false;
    variants[2] = {"removed + restored", base, nullptr};
    variants[2].params.carve_cloud = false;
    variants[3] = {"removed + restored + carved", base, nullptr};
    variants[3].params.carve_cloud = true;
    const camera::Intrinsics DK = dense::intrinsicsOf(config.camera);
    for (Variant& v : variants) v.mapper = std::make_unique<dense::DenseMapper>(DK, v.params);

    const size_t n = max_frames >= 0 ? std::min(reader.size(), static_cast<size_t>(max_frames)) : reader.size();
    if (n == 0) throw Error(folder + ": no frames");
    const double t0 = reader.load(0).stamp;
    std::vector<double> frame_times, keyframe_times;
    std::vector<double> restore_ms, fuse_ms;
    std::map<double, Eigen::Isometry3d> gt;
    for (const auto& p : reader.groundtruth()) gt[p.stamp] = p.pose;
    // Each keyframe (with its masks and completed depth) to every variant.
    pipeline.setKeyframeSink([&](const system::KeyframeOutput& k) {
      keyframe_times.push_back(k.stamp - t0);
      dense::DenseKeyFrameInput in = system::denseKeyFrameInput(k);
      if (poses == "groundtruth") {
        const auto it = gt.lower_bound(k.stamp - 1e-4);
        if (it == gt.end() || std::abs(it->first - k.stamp) > 1e-3)
          throw Error(folder + ": no groundtruth pose at " + std::to_string(k.stamp));
        in.T_wc = it->second;
      }
      for (size_t v = 0; v < variants.size(); ++v) {
        const auto rep = variants[v].mapper->addKeyFrame(in);
        if (!rep.accepted) std::fprintf(stderr, "warning: %s\n", rep.message.c_str());
        if (v == 3) restore_ms.push_back(rep.restore_ms), fuse_ms.push_back(rep.fuse_ms);
        if (poses == "slam") variants[v].mapper->updatePoses(slam.keyframePoses());
      }
    });
    const auto wall0 = std::chrono::steady_clock::now();
    for (size_t i = 0; i < n; ++i) {
      io::RgbdFrame frame = reader.load(i);
      const detection::Segmentation seg = oracle.masksFor(frame.bgr, frame.rgb_path);
      frame_times.push_back(frame.stamp - t0);
      pipeline.processFrame(frame.bgr, frame.depth_m, frame.stamp, &seg);
    }
    pipeline.flush();
    slam.finish();
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();

    // The SLAM map frame is the first camera's; align it to the scene's world
    // with the keyframe trajectory (Umeyama, as for ATE).
    Eigen::Isometry3d T_world_map = Eigen::Isometry3d::Identity();
    if (poses == "slam") {
      for (Variant& v : variants) v.mapper->updatePoses(slam.keyframePoses());
      const io::Trajectory kfs = slam.keyframeTrajectory();
      const auto assoc = eval::associateTrajectories(reader.groundtruth(), kfs, 0.02);
      std::vector<Eigen::Vector3d> src, dst;
      for (size_t k = 0; k < assoc.size(); ++k) {
        src.push_back(kfs[assoc.est_index[k]].pose.translation());
        dst.push_back(reader.groundtruth()[assoc.gt_index[k]].pose.translation());
      }
      if (src.empty()) throw Error("no keyframe matches the groundtruth: cannot align the map");
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (const auto& p : dst) mean += p / dst.size();
      double spread = 0;
      for (const auto& p : dst) spread = std::max(spread, (p - mean).norm());
      // A camera that mostly rotates (rpy) gives positions too close together
      // for Umeyama: anchor the map at the first keyframe instead.
      if (src.size() >= 3 && spread > 0.2) {
        T_world_map = eval::alignRigid(src, dst);
      } else {
        T_world_map = reader.groundtruth()[assoc.gt_index[0]].pose * kfs[assoc.est_index[0]].pose.inverse();
      }
    }
    const auto ate = eval::evaluateTrajectory(reader.groundtruth(), slam.frameTrajectory(), {});

    std::printf("\ndense map on %s (%zu frames, %zu keyframes, poses: %s, SLAM ATE %.4f m)\n", folder.c_str(), n,
                keyframe_times.size(), poses.c_str(), ate.ate.rmse);
    std::printf("%-29s %9s %9s %10s %10s %12s\n", "variant", "points", "ghost %", "acc mean", "acc med",
                "completeness");
    double final_ms = 0;
    for (Variant& v : variants) {
      const auto tf = std::chrono::steady_clock::now();
      const auto fused = v.mapper->cloud();
      final_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - tf).count();
      dense::Cloud world;
      pcl::transformPointCloud(*fused, world, Eigen::Affine3f(T_world_map.cast<float>().matrix()));
      const auto m = dense::evaluateSyntheticMap(world, scene, frame_times, keyframe_times, K);
      std::printf("%-29s %9zu %9.3f %10.4f %10.4f %12.3f\n", v.name, m.points, 100 * m.ghost_ratio, m.accuracy_mean_m,
                  m.accuracy_median_m, m.completeness);
      if (!out_dir.empty()) {
        std::string file = v.name;
        std::replace_if(file.begin(), file.end(), [](char c) { return !std::isalnum(static_cast<unsigned char>(c)); }, '_');
        dense::saveCloud(*fused, (fs::path(out_dir) / (file + ".ply")).string());
      }
    }
    std::printf("(ghost: points in the volume swept by moving objects and off every static surface;\n"
                " accuracy: distance to the nearest static surface, m; completeness: share of the static\n"
                " surface hidden by moving objects in a keyframe that has a map point within 3 cm)\n\n");
    std::printf("full pipeline per keyframe: restore median %.1f ms p90 %.1f ms, fuse median %.1f ms p90 %.1f ms\n",
                percentile(restore_ms, 0.5), percentile(restore_ms, 0.9), percentile(fuse_ms, 0.5),
                percentile(fuse_ms, 0.9));
    std::printf("final fusion of the full pipeline (voxel grid, SOR, OctoMap rebuild if poses moved, carving): %.0f ms\n",
                final_ms);
    std::printf("peak memory of this process (SLAM + 4 mappers): %.0f MiB; wall time %.1f s\n",
                peakRssKiB() / 1024.0, seconds);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_bench_dense: error: %s\n", e.what());
    return 1;
  }
}
