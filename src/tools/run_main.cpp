// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_run: the single-process SLAM runner over a TUM/Bonn folder.
#include <array>
#include <algorithm>
#include <atomic>
#include <map>
#include <chrono>
#include <csignal>
#include <cstring>
#include <deque>
#include <cstdio>
#include <filesystem>
#include <string>

#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/common/json.h"
#include "geoyolo_slam/dense/dense_config.h"
#include "geoyolo_slam/detection/mask_source.h"
#include "geoyolo_slam/detection/yolo_segmenter.h"
#include "geoyolo_slam/eval/trajectory_eval.h"
#include "geoyolo_slam/io/atomic_file.h"
#include "geoyolo_slam/io/frame_source.h"
#include "geoyolo_slam/ros/bag_frame_source.h"
#include "geoyolo_slam/mapping/mapping_server.h"
#include "geoyolo_slam/system/dense_feed.h"
#include "geoyolo_slam/system/detector_queue.h"
#include "geoyolo_slam/system/frame_pipeline.h"
#include "geoyolo_slam/system/slam_system.h"

namespace {

// The signal that stopped the run (0: none): SIGINT, SIGTERM or SIGHUP end
// the frame loop, the outputs are written, and the exit code is 128 + it.
std::atomic<int> g_signal{0};
void onSignal(int sig) { g_signal = sig; }

// Frames that cannot be read in a row before the run stops (and writes the
// outputs of the frames before them).
constexpr size_t kMaxConsecutiveBadFrames = 10;

// "A-B[,C-D...]": inclusive frame index ranges.
std::vector<std::pair<size_t, size_t>> parseFrameRanges(const std::string& text) {
  std::vector<std::pair<size_t, size_t>> out;
  size_t start = 0;
  while (start <= text.size()) {
    const size_t comma = std::min(text.find(',', start), text.size());
    const std::string item = text.substr(start, comma - start);
    const size_t dash = item.find('-');
    size_t a = 0, b = 0, used_a = 0, used_b = 0;
    try {
      if (dash == std::string::npos || item.find_first_not_of("0123456789-") != std::string::npos) throw 0;
      a = std::stoul(item.substr(0, dash), &used_a);
      b = std::stoul(item.substr(dash + 1), &used_b);
      if (used_a != dash || used_b != item.size() - dash - 1) throw 0;
    } catch (...) {
      throw geoyolo::Error("--blank: '" + item + "' is not a frame range A-B (e.g. 440-539)");
    }
    if (b < a) throw geoyolo::Error("--blank: " + item + " ends before it starts");
    out.emplace_back(a, b);
    start = comma + 1;
  }
  return out;
}

void usage(FILE* out) {
  std::fprintf(out,
               "usage: geoyolo_run <dataset-folder|bag> --config FILE [--out DIR] [--max-frames N]\n"
               "                   [--mapping lockstep|threaded|replicated|replicated-threaded] [--masks none|oracle|yolo|DIR] [--model M.onnx]\n"
               "                   [--model-size S] [--dynamics off|semantic|geometry|full] [--dense] [--quiet]\n"
               "                   [--mode keyframes|every-frame] [--mask-delay FRAMES] [--detector-frames P]\n"
               "                   [--mapping-frames F] [--blank A-B[,C-D...]] [--save-map FILE] [--load-map FILE [--localize-only]]\n"
               "\n"
               "Runs RGB-D SLAM over a TUM/Bonn folder or a TUM-layout rosbag and writes, in DIR (default ./out/run):\n"
               "  trajectory.txt           every tracked frame, TUM format, camera-to-world\n"
               "  keyframe_trajectory.txt  keyframes after local BA\n"
               "  online_trajectory.txt    each frame's pose as estimated when it was tracked\n"
               "  map_points.ply           sparse map: x, y, z, moving_probability, observations\n"
               "  timing.csv               ms per stage (median, p90, ...)\n"
               "  frames.csv               per frame: tracking state, features, features left out, inliers\n"
               "  loop_candidates.csv      with loop detection: each keyframe's loop candidates and how far they went\n"
               "                           (database, consistent, verified); scripts/loop_candidates.py scores them\n"
               "  run.json                 frames, tracked, lost, keyframes, ATE when groundtruth exists\n"
               "  --mapping lockstep  local mapping after each keyframe, deterministic (default)\n"
               "  --mapping threaded  local mapping in its own thread (real-time behaviour)\n"
               "  --mapping replicated  local mapping on its own map replica, exchanging keyframe and map-update\n"
               "                      packets as the tracking and local_mapping nodes do (lockstep)\n"
               "  --mapping replicated-threaded  the same with local mapping answering from its own thread\n"
               "  --mapping-frames F  replicated local mapping that is busy F frames per keyframe (the local_mapping\n"
               "              node beside tracking and detection on a loaded machine): keyframes queue, each\n"
               "              answer reaches tracking when it is done; deterministic (implies --mapping replicated)\n"
               "  --masks     instance masks: none, oracle (synthetic ground truth), yolo (--model) or a folder\n"
               "              written by geoyolo_detect --masks-out; default: oracle for a synthetic sequence,\n"
               "              yolo when --model is given, else none\n"
               "  --model-size S  the model's input size; left out, it is read from the ONNX file\n"
               "  --blank A-B  frames A to B (indices from 0, inclusive) become black with no depth, as if\n"
               "              the lens were covered: tracking is lost there and must relocalize after (frames.csv)\n"
               "  --save-map FILE  the final map (keyframes, points with moving probabilities, covisibility,\n"
               "              spanning tree) in a versioned binary file, written atomically (Ctrl-C too);\n"
               "              with --dense, the dense static cloud beside it (FILE.static_cloud.pcd)\n"
               "  --load-map FILE  start from a saved map (every --mapping mode):\n"
               "              tracking starts lost and relocalizes in it, then maps on into it; with --dense,\n"
               "              the dense map starts from FILE.static_cloud.pcd when it is there\n"
               "  --localize-only  with --load-map: no keyframe is added, the map stays as saved\n"
               "  --dynamics  moving-object handling (default: the config's, normally full)\n"
               "  --mode keyframes  the live graph's computation (default): tracking never waits, keyframes are\n"
               "              segmented and their masks reach tracking --mask-delay frames later (default 5,\n"
               "              YOLOv8n-seg 320 beside tracking on 2 cores); the decision acts on later frames\n"
               "              through the map points' moving probability. Deterministic: it predicts a live run\n"
               "  --mode every-frame  each frame is tracked with its own masks (the detector's time is not\n"
               "              hidden; a live graph cannot run it in real time on a CPU). Old names: realtime,\n"
               "              lockstep\n"
               "  --detector-frames P  keyframes mode: a detector that is busy P frames per image (0: off, every\n"
               "              keyframe answered after --mask-delay). A keyframe made while it is busy waits, and\n"
               "              a newer one takes its place: the older never gets masks, as with the detection\n"
               "              node's queue of one on a loaded machine (YOLO at 190 ms here: P = 6)\n"
               "  --dense     build the dense static map (the config's dense: section); writes\n"
               "              static_cloud.ply, static_cloud.pcd and static_map.bt\n"
               "  --motion-log FILE  one CSV row per correspondence of every object decision (residuals in\n"
               "              sigmas, baseline, rotation, the ground truth with oracle masks): for\n"
               "              scripts/calibrate_dynamics.py\n"
               "Ctrl-C stops the run and still writes every output.\n");
}

}  // namespace

int main(int argc, char** argv) {
  std::string folder, config_path, out_dir = "out/run", mapping = "lockstep", masks_arg, model_path, dynamics_arg;
  int model_size = 0;  // 0: the size the ONNX model was exported for
  long max_frames = -1;
  std::string timing_mode = "keyframes", motion_log_path;
  int mask_delay = 5;
  int detector_frames = 0;  // 0: every keyframe answered mask_delay frames later
  int mapping_frames = 0;   // 0: local mapping answers before the next frame
  bool quiet = false;
  bool dense_on = false;
  std::string save_map, load_map;
  bool localize_only = false;
  std::vector<std::pair<size_t, size_t>> blank;  // --blank: inclusive frame index ranges
  try {
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        usage(stdout);
        return 0;
      } else if (a == "--config") {
        config_path = args.value();
      } else if (a == "--out") {
        out_dir = args.value();
      } else if (a == "--max-frames") {
        max_frames = std::stol(args.value());
      } else if (a == "--mapping") {
        mapping = args.value();
      } else if (a == "--masks") {
        masks_arg = args.value();
      } else if (a == "--model") {
        model_path = args.value();
      } else if (a == "--model-size") {
        model_size = std::stoi(args.value());
      } else if (a == "--dynamics") {
        dynamics_arg = args.value();
      } else if (a == "--motion-log") {
        motion_log_path = args.value();
      } else if (a == "--mode") {
        timing_mode = args.value();
      } else if (a == "--mask-delay") {
        mask_delay = std::stoi(args.value());
      } else if (a == "--detector-frames") {
        detector_frames = std::stoi(args.value());
      } else if (a == "--mapping-frames") {
        mapping_frames = std::stoi(args.value());
      } else if (a == "--blank") {
        blank = parseFrameRanges(args.value());
      } else if (a == "--save-map") {
        save_map = args.value();
      } else if (a == "--load-map") {
        load_map = args.value();
      } else if (a == "--localize-only") {
        localize_only = true;
      } else if (a == "--dense") {
        dense_on = true;
      } else if (a == "--quiet") {
        quiet = true;
      } else if (!a.empty() && a[0] == '-') {
        throw geoyolo::Error("unknown option " + a);
      } else if (folder.empty()) {
        folder = a;
      } else {
        throw geoyolo::Error("unexpected argument " + a);
      }
    }
    if (folder.empty() || config_path.empty()) {
      usage(stderr);
      return 2;
    }
    if (mapping != "lockstep" && mapping != "threaded" && mapping != "replicated" && mapping != "replicated-threaded")
      throw geoyolo::Error("--mapping must be lockstep, threaded, replicated or replicated-threaded");
    // The names of earlier releases stay accepted.
    if (timing_mode == "realtime") timing_mode = "keyframes";
    if (timing_mode == "lockstep") timing_mode = "every-frame";
    if (timing_mode != "keyframes" && timing_mode != "every-frame")
      throw geoyolo::Error("--mode must be keyframes or every-frame");
    if (mask_delay < 0) throw geoyolo::Error("--mask-delay must be >= 0");
    if (detector_frames < 0) throw geoyolo::Error("--detector-frames must be >= 0");
    if (mapping_frames < 0) throw geoyolo::Error("--mapping-frames must be >= 0");
    if (mapping_frames > 0 && mapping == "lockstep") mapping = "replicated";
    if (mapping_frames > 0 && mapping != "replicated")
      throw geoyolo::Error("--mapping-frames needs --mapping replicated (the answers' timing is set by frames)");
    if (localize_only && load_map.empty()) throw geoyolo::Error("--localize-only needs --load-map FILE");
    const bool realtime = timing_mode == "keyframes";
    geoyolo::system::SlamConfig config = geoyolo::system::loadSlamConfig(config_path);
    if (!dynamics_arg.empty()) config.tracking.dynamics_mode = geoyolo::tracking::parseDynamicsMode(dynamics_arg);
    namespace fs = std::filesystem;
    if (masks_arg.empty()) {
      masks_arg = fs::exists(fs::path(folder) / "masks.txt") ? "oracle" : (!model_path.empty() ? "yolo" : "none");
    }
    std::unique_ptr<geoyolo::detection::MaskSource> mask_source;
    geoyolo::detection::OracleMaskSource* oracle = nullptr;
    if (masks_arg == "oracle") {
      auto o = std::make_unique<geoyolo::detection::OracleMaskSource>(folder);
      oracle = o.get();
      mask_source = std::move(o);
    } else if (masks_arg == "yolo") {
      if (model_path.empty()) throw geoyolo::Error("--masks yolo needs --model M.onnx");
      geoyolo::detection::SegmenterParams sp;
      sp.model_path = model_path;
      sp.input_size = model_size;
      mask_source = std::make_unique<geoyolo::detection::YoloMaskSource>(sp);
    } else if (masks_arg != "none") {
      mask_source = std::make_unique<geoyolo::detection::FolderMaskSource>(masks_arg);
    }
    const geoyolo::system::MaskTiming timing = !mask_source ? geoyolo::system::MaskTiming::kNone
                                               : realtime   ? geoyolo::system::MaskTiming::kKeyframesLate
                                                            : geoyolo::system::MaskTiming::kEveryFrame;
    geoyolo::system::FramePipeline::configure(config, timing);
    const auto source = geoyolo::ros_io::openFrameSource(folder, config.camera);
    const geoyolo::io::FrameSource& reader = *source;
    std::string camera_from = "config";
    if (const geoyolo::camera::RecordedCamera* recorded = reader.recordedCamera()) {
      const std::string warning = geoyolo::camera::adoptRecordedCamera(config.camera, *recorded);
      if (!warning.empty()) std::fprintf(stderr, "geoyolo_run: warning: %s\n", warning.c_str());
      if (!geoyolo::camera::isOpenNiDefault(*recorded) || warning.empty()) camera_from = recorded->source;
    }
    geoyolo::io::ensureWritableDirectory(out_dir);  // before the first frame, not after the last
    if (reader.unmatchedRgb() > 0) {
      std::fprintf(stderr, "geoyolo_run: warning: %zu rgb frames have no depth within %.3f s and are skipped\n",
                   reader.unmatchedRgb(), config.camera.max_association_dt_s);
    }
    for (const int sig : {SIGINT, SIGTERM, SIGHUP}) std::signal(sig, onSignal);

    const auto mode = mapping == "lockstep"   ? geoyolo::system::MappingMode::kLockstep
                      : mapping == "threaded" ? geoyolo::system::MappingMode::kThreaded
                                              : geoyolo::system::MappingMode::kRemote;
    geoyolo::system::SlamSystem slam(config, mode);
    std::unique_ptr<geoyolo::mapping::MappingServer> server;
    std::unique_ptr<geoyolo::mapping::MappingWorker> worker;
    // --mapping-frames: local mapping's answers, by the frame they reach tracking.
    struct MappingAnswer {
      size_t at;
      geoyolo::mapping::MapUpdatePacket update;
    };
    std::deque<MappingAnswer> mapping_answers;
    size_t mapping_free_at = 0, frame_index = 0;
    auto applyMappingAnswers = [&](size_t now) {
      while (!mapping_answers.empty() && mapping_answers.front().at <= now) {
        slam.applyMapUpdate(mapping_answers.front().update);
        mapping_answers.pop_front();
      }
    };
    if (mode == geoyolo::system::MappingMode::kRemote) {
      server = std::make_unique<geoyolo::mapping::MappingServer>(slam.camera(), config.orb, config.mapping, &slam.timing());
      if (!config.vocabulary.empty() && config.loop.enabled) {
        // Loop detection where the split graph has it: beside local mapping;
        // its global BA in a thread of its own only where local mapping has
        // one (lockstep: the same result in every run).
        geoyolo::mapping::LoopParams loop = config.loop;
        loop.global_ba_thread = loop.global_ba_thread && mapping == "replicated-threaded";
        server->enableLoopDetection(
            std::make_shared<const geoyolo::place::Vocabulary>(geoyolo::place::Vocabulary::load(config.vocabulary)),
            loop);
      }
      if (mapping == "replicated" && mapping_frames > 0) {
        // The replica changes only through the packets, so answering each at
        // once and holding the answer until local mapping would be done is
        // the same computation as a node that works through its queue.
        slam.setRemoteMapping(
            [&](const geoyolo::mapping::KeyFramePacket& p) {
              const size_t start = std::max(mapping_free_at, frame_index);
              mapping_free_at = start + static_cast<size_t>(mapping_frames);
              mapping_answers.push_back({mapping_free_at, server->process(p)});
            },
            false);
      } else if (mapping == "replicated") {
        slam.setRemoteMapping([&](const geoyolo::mapping::KeyFramePacket& p) { slam.applyMapUpdate(server->process(p)); },
                              true);
      } else {  // replicated-threaded: answers come from another thread, late
        worker = std::make_unique<geoyolo::mapping::MappingWorker>(
            *server, [&slam](const geoyolo::mapping::MapUpdatePacket& u) { slam.applyMapUpdate(u); });
        slam.setRemoteMapping([&](const geoyolo::mapping::KeyFramePacket& p) { worker->submit(p); }, false);
      }
    }
    std::string map_loaded_json = "null";
    if (!load_map.empty()) {
      const auto l = slam.loadMap(load_map, localize_only);
      std::printf("loaded map %s: %zu keyframes, %zu points, %zu bytes%s\n", load_map.c_str(), l.keyframes, l.points,
                  l.bytes, localize_only ? " (localization only)" : "");
      if (!l.note.empty()) std::fprintf(stderr, "geoyolo_run: warning: %s: %s\n", load_map.c_str(), l.note.c_str());
      char buf[128];
      std::snprintf(buf, sizeof(buf), "\", \"keyframes\": %zu, \"points\": %zu, \"bytes\": %zu, \"localize_only\": %s}",
                    l.keyframes, l.points, l.bytes, localize_only ? "true" : "false");
      map_loaded_json = "{\"file\": \"" + geoyolo::jsonEscape(load_map) + buf;
      if (server) server->load(slam.mapSnapshot());  // split mapping: local mapping's replica too
    }
    std::unique_ptr<geoyolo::dense::DenseMapper> dense;
    if (dense_on) {
      dense = std::make_unique<geoyolo::dense::DenseMapper>(geoyolo::dense::intrinsicsOf(config.camera),
                                                            geoyolo::dense::loadDenseParams(config_path));
      if (!load_map.empty()) {
        // The dense static cloud saved beside the map, in its frame.
        const std::string cloud = geoyolo::dense::staticCloudBeside(load_map);
        if (fs::exists(cloud)) {
          const size_t n = dense->loadStaticCloud(*geoyolo::dense::loadCloud(cloud));
          std::printf("loaded the dense static cloud %s: %zu points\n", cloud.c_str(), n);
        } else {
          std::fprintf(stderr, "geoyolo_run: note: no dense static cloud beside the map (%s): the dense map starts empty\n",
                       cloud.c_str());
        }
      }
    }
    size_t dense_skipped = 0;
    // --motion-log: the truth of the frame being tracked, for the observer.
    std::map<uint16_t, bool> frame_truth;
    std::string motion_log;
    if (!motion_log_path.empty()) {
      motion_log = "frame,label,track,truth_moving,baseline_m,rotation_deg,matches,outlier_ratio,decided_moving,"
                   "epipolar_sigma,depth_sigma,reprojection_sigma\n";
      slam.setMotionCheckObserver([&](uint64_t frame_id, const geoyolo::map::TrackedObject& o,
                                      const geoyolo::dynamics::ObjectDecision& d) {
        const auto t = frame_truth.find(o.label);
        const int truth = t == frame_truth.end() ? -1 : static_cast<int>(t->second);
        const double rot = Eigen::AngleAxisd(d.T_21.linear()).angle() * 180.0 / M_PI;
        char row[256];
        for (const auto& r : d.residuals) {
          std::snprintf(row, sizeof(row), "%lu,%u,%d,%d,%.4f,%.3f,%zu,%.3f,%d,%.3f,%.3f,%.3f\n",
                        static_cast<unsigned long>(frame_id), o.label, o.track_id, truth, d.T_21.translation().norm(),
                        rot, d.matches, d.outlier_ratio, d.moving ? 1 : 0, r.epipolar_sigma, r.depth_sigma,
                        r.reprojection_sigma);
          motion_log += row;
        }
      });
    }
    const size_t n = max_frames >= 0 ? std::min(reader.size(), static_cast<size_t>(max_frames)) : reader.size();
    size_t processed = 0, tracked = 0, keyframes = 0, empty_depth = 0, out_of_order = 0, blanked = 0;
    double last_stamp = -1e300;
    geoyolo::io::Trajectory online;  // poses as published at tracking time (before later BA)
    std::string frames_csv = "frame,stamp,state,tracked,keyframe,features,excluded,inliers\n";
    // Per object label: [pred moving & truly moving, pred moving & static, pred static & moving,
    // pred static & static, undecided] over object-frames.
    std::map<uint16_t, std::array<size_t, 5>> confusion;
    auto score = [&](const std::vector<geoyolo::map::TrackedObject>& objects, const std::string& rgb_path) {
      if (!oracle) return;
      const auto truth = oracle->movingFlags(rgb_path);
      for (const auto& o : objects) {
        const auto it = truth.find(o.label);
        if (it == truth.end()) continue;
        auto& c = confusion[o.label];
        if (o.state == geoyolo::map::MotionState::kUnknown) ++c[4];
        else ++c[(o.state == geoyolo::map::MotionState::kMoving ? 0 : 2) + (it->second ? 0 : 1)];
      }
    };
    // The per-frame chain (masks, depth completion, tracking, keyframe
    // masks, dense feed) is the pipeline's; the runner only delivers masks.
    geoyolo::system::FramePipeline pipeline(slam, geoyolo::system::FramePipeline::Params{timing});
    if (dense) {
      pipeline.setKeyframeSink([&](const geoyolo::system::KeyframeOutput& k) {
        geoyolo::ScopedTimer t(&slam.timing(), "dense.keyframe");
        const auto rep = dense->addKeyFrame(geoyolo::system::denseKeyFrameInput(k));
        if (!rep.accepted && ++dense_skipped <= 5) std::fprintf(stderr, "geoyolo_run: warning: dense map: %s\n", rep.message.c_str());
        slam.timing().add("dense.restore", rep.restore_ms);
        slam.timing().add("dense.fuse", rep.fuse_ms);
        dense->updatePoses(slam.keyframePoses());
      });
    }
    // Real-time mode: the detector's answer for a keyframe reaches tracking
    // mask_delay frames later, or from a busy detector (--detector-frames);
    // the ROS graph: when the detection node answers.
    struct Request {
      double stamp;
      std::string rgb_path;
      cv::Mat bgr;
    };
    geoyolo::system::DetectorQueue<Request> detector(static_cast<size_t>(detector_frames),
                                                     static_cast<size_t>(mask_delay));
    std::string frame_rgb_path;
    pipeline.setSegmentRequest([&](double stamp, const cv::Mat& bgr) {
      detector.request(frame_index, Request{stamp, frame_rgb_path, bgr.clone()});
    });
    auto deliver = [&](size_t now) {
      for (Request& m : detector.due(now)) {
        geoyolo::detection::Segmentation seg;
        {
          // Timed apart: the detector runs beside tracking in the real system.
          geoyolo::ScopedTimer t(&slam.timing(), "detection.masks (async)");
          seg = mask_source->masksFor(m.bgr, m.rgb_path);
        }
        std::vector<geoyolo::map::TrackedObject> objects;
        if (pipeline.addKeyframeMasks(m.stamp, seg, &objects) != 0) score(objects, m.rgb_path);
      }
    };
    size_t bad_frames = 0, consecutive_bad = 0, good_frames = 0;
    std::string stop_reason;  // why the frame loop ended early (empty: it did not, or a signal)
    const auto t0 = std::chrono::steady_clock::now();
    for (size_t i = 0; i < n && !g_signal; ++i) {
      deliver(i);
      applyMappingAnswers(i);
      geoyolo::io::RgbdFrame frame;
      std::string bad;  // why this frame cannot be used (empty: it can)
      try {
        geoyolo::ScopedTimer t(&slam.timing(), "io.read_frame");
        frame = reader.load(i);
      } catch (const std::exception& e) {
        bad = e.what();
      }
      if (bad.empty() && (frame.bgr.cols != config.camera.width || frame.bgr.rows != config.camera.height)) {
        bad = "image " + frame.rgb_path + " is " + std::to_string(frame.bgr.cols) + "x" +
              std::to_string(frame.bgr.rows) + " but " + config_path + " says " +
              std::to_string(config.camera.width) + "x" + std::to_string(config.camera.height);
        if (good_frames == 0) throw geoyolo::Error(bad);  // the config, not a frame, is wrong
      }
      if (!bad.empty()) {
        // A missing, truncated or odd frame is skipped; a run of them ends
        // the loop, and the outputs of the frames before are written.
        ++bad_frames;
        if (bad_frames <= 5) std::fprintf(stderr, "geoyolo_run: warning: frame %zu skipped: %s\n", i, bad.c_str());
        if (++consecutive_bad >= kMaxConsecutiveBadFrames) {
          stop_reason = std::to_string(consecutive_bad) + " frames in a row could not be read (last: " + bad + ")";
          break;
        }
        continue;
      }
      consecutive_bad = 0;
      ++good_frames;
      if (frame.stamp <= last_stamp) {
        ++out_of_order;
        std::fprintf(stderr, "geoyolo_run: warning: %s is not newer than the previous frame: skipped\n",
                     frame.rgb_path.c_str());
        continue;
      }
      last_stamp = frame.stamp;
      if (std::any_of(blank.begin(), blank.end(), [&](const auto& r) { return i >= r.first && i <= r.second; })) {
        frame.bgr.setTo(cv::Scalar::all(0));  // --blank: a covered lens, nothing seen
        frame.depth_m.setTo(0);
        ++blanked;
      } else if (cv::countNonZero(frame.depth_m) == 0) {
        ++empty_depth;
        if (empty_depth <= 5) std::fprintf(stderr, "geoyolo_run: warning: %s has no valid depth\n", frame.depth_path.c_str());
      }
      geoyolo::detection::Segmentation seg;
      if (timing == geoyolo::system::MaskTiming::kEveryFrame) {
        geoyolo::ScopedTimer t(&slam.timing(), "detection.masks");
        seg = mask_source->masksFor(frame.bgr, frame.rgb_path);
      }
      if (oracle && !motion_log_path.empty()) frame_truth = oracle->movingFlags(frame.rgb_path);
      frame_index = i;
      frame_rgb_path = frame.rgb_path;
      const auto r = pipeline.processFrame(frame.bgr, frame.depth_m, frame.stamp, &seg);
      if (timing == geoyolo::system::MaskTiming::kEveryFrame) score(r.objects, frame.rgb_path);
      if (mask_delay == 0 && detector_frames == 0) deliver(i);
      if (r.tracked) online.push_back({frame.stamp, r.T_wc});
      char row[160];
      std::snprintf(row, sizeof(row), "%zu,%.6f,%s,%d,%d,%d,%d,%d\n", i, frame.stamp,
                    geoyolo::tracking::toString(r.state).c_str(), r.tracked ? 1 : 0, r.keyframe ? 1 : 0, r.features,
                    r.excluded, r.inliers);
      frames_csv += row;
      ++processed;
      keyframes += r.keyframe;
      if (!quiet && (processed % 25 == 0)) {
        std::printf("frame %zu/%zu  state %s  features %d  inliers %d  keyframes %zu\n", processed, n,
                    geoyolo::tracking::toString(r.state).c_str(), r.features, r.inliers, keyframes);
        std::fflush(stdout);
      }
    }
    deliver(geoyolo::system::DetectorQueue<Request>::kEnd);  // masks still in flight at the end
    applyMappingAnswers(geoyolo::system::DetectorQueue<Request>::kEnd);
    pipeline.flush();
    const auto pstats = pipeline.stats();
    if (detector.skipped() > 0) {
      std::fprintf(stderr, "geoyolo_run: %zu keyframes were never segmented (--detector-frames %d: a newer one came while "
                   "the detector was busy)\n", detector.skipped(), detector_frames);
    }
    if (pstats.keyframes_without_masks > 0 || pstats.masks_unmatched > 0 || pstats.init_blind > 0 ||
        pstats.restarts_blind > 0) {
      std::fprintf(stderr,
                   "geoyolo_run: warning: %zu keyframes went to dense mapping without masks (%zu of those masks came "
                   "later, applied to tracking), %zu masks matched no keyframe%s%s\n",
                   pstats.keyframes_without_masks, pstats.masks_after_release, pstats.masks_unmatched,
                   pstats.init_blind ? "; the first map was built without masks (they never came)" : "",
                   pstats.restarts_blind ? "; a new map after a loss was built without masks" : "");
    }
    const int stopped_by = g_signal.load();
    if (stopped_by) {
      std::fprintf(stderr, "geoyolo_run: %s: writing outputs of %zu frames\n", strsignal(stopped_by), processed);
    }
    slam.finish();
    if (worker) worker->drain();
    if (server) server->waitForGlobalBa();  // replicated-threaded: its last one
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    const auto traj = slam.frameTrajectory();
    tracked = traj.size();  // the first map's frame included (built in the pipeline when its masks came)
    geoyolo::io::writeTumTrajectory((fs::path(out_dir) / "trajectory.txt").string(), traj);
    geoyolo::io::writeTumTrajectory((fs::path(out_dir) / "keyframe_trajectory.txt").string(), slam.keyframeTrajectory());
    geoyolo::io::writeTumTrajectory((fs::path(out_dir) / "online_trajectory.txt").string(), online);
    slam.writeMapPoints((fs::path(out_dir) / "map_points.ply").string());
    std::string map_saved_json = "null";
    if (!save_map.empty()) {
      geoyolo::ScopedTimer t(&slam.timing(), "map.save");
      const size_t bytes = slam.saveMap(save_map);
      map_saved_json = "{\"file\": \"" + geoyolo::jsonEscape(save_map) + "\", \"bytes\": " + std::to_string(bytes) + "}";
      std::printf("saved the map: %s (%zu keyframes, %.1f MB)\n", save_map.c_str(), slam.map().numActiveKeyFrames(),
                  static_cast<double>(bytes) / 1e6);
    }
    size_t dense_points = 0;
    if (dense) {
      geoyolo::ScopedTimer t(&slam.timing(), "dense.final_fuse_and_save");
      dense->updatePoses(slam.keyframePoses());
      dense->save(out_dir);
      dense_points = dense->cloud()->size();
      if (!save_map.empty()) {
        const std::string cloud = geoyolo::dense::staticCloudBeside(save_map);
        geoyolo::dense::saveCloud(*dense->cloud(), cloud);
        std::printf("saved the dense static cloud beside the map: %s (%zu points)\n", cloud.c_str(), dense_points);
      }
    }
    geoyolo::io::writeFileAtomically((fs::path(out_dir) / "timing.csv").string(), slam.timing().csv());
    geoyolo::io::writeFileAtomically((fs::path(out_dir) / "frames.csv").string(), frames_csv);
    if (const geoyolo::mapping::LoopDetector* loops = slam.loopDetector()) {
      std::string csv = "keyframe_stamp,candidate_stamp,stage\n";
      static const char* const kStage[] = {"database", "consistent", "verified"};
      for (const auto& c : loops->candidates()) {
        char row[96];
        std::snprintf(row, sizeof(row), "%.6f,%.6f,%s\n", c.keyframe_stamp, c.candidate_stamp, kStage[c.stage]);
        csv += row;
      }
      geoyolo::io::writeFileAtomically((fs::path(out_dir) / "loop_candidates.csv").string(), csv);
    }
    if (!motion_log_path.empty()) geoyolo::io::writeFileAtomically(motion_log_path, motion_log);

    std::string ate_json = "null";
    double ate_rmse = -1;
    if (!reader.groundtruth().empty() && traj.size() >= 3) {
      const bool bonn = config.camera.groundtruth_frame == "bonn_marker";
      const auto gt = bonn ? geoyolo::eval::bonnMarkerToCamera(reader.groundtruth()) : reader.groundtruth();
      try {
        const auto e = geoyolo::eval::evaluateTrajectory(gt, traj, {});
        ate_rmse = e.ate.rmse;
        ate_json = geoyolo::eval::toJson(e, bonn ? "bonn-camera" : "as-is");
        ate_json.pop_back();  // trailing newline
      } catch (const geoyolo::Error& e) {
        std::fprintf(stderr, "geoyolo_run: warning: no ATE: %s\n", e.what());
      }
    }
    std::string motion_json = "null";
    if (oracle) {
      size_t tp = 0, fp = 0, fn = 0, tn = 0;
      std::printf("\nmotion states vs ground truth (object-frames)\n%-6s %9s %9s %9s %9s %9s\n", "object", "mov|mov",
                  "mov|sta", "sta|mov", "sta|sta", "unknown");
      motion_json = "{\"objects\": {";
      for (const auto& [label, c] : confusion) {
        std::printf("%-6u %9zu %9zu %9zu %9zu %9zu\n", label, c[0], c[1], c[2], c[3], c[4]);
        tp += c[0], fp += c[1], fn += c[2], tn += c[3];
        motion_json += (motion_json.back() == '{' ? "" : ", ") + std::string("\"") + std::to_string(label) + "\": [" +
                       std::to_string(c[0]) + ", " + std::to_string(c[1]) + ", " + std::to_string(c[2]) + ", " +
                       std::to_string(c[3]) + ", " + std::to_string(c[4]) + "]";
      }
      const double precision = tp + fp ? static_cast<double>(tp) / (tp + fp) : 1.0;
      const double recall = tp + fn ? static_cast<double>(tp) / (tp + fn) : 1.0;
      std::printf("moving: precision %.3f recall %.3f\n", precision, recall);
      char buf[128];
      std::snprintf(buf, sizeof(buf), "}, \"precision\": %.4f, \"recall\": %.4f}", precision, recall);
      motion_json += buf;
    }
    char summary[8192];  // paths and the stop reason included
    std::snprintf(summary, sizeof(summary),
                  "{\"dataset\": \"%s\", \"config\": \"%s\", \"mapping\": \"%s\", \"frames\": %zu, \"tracked\": %zu, "
                  "\"lost\": %zu, \"relocalizations\": %zu, \"relocalizations_from_database\": %zu, \"new_maps\": %zu, \"keyframes\": %zu, \"map_points\": %zu, "
                  "\"empty_depth_frames\": %zu, \"blank_frames\": %zu, \"out_of_order_frames\": %zu, \"seconds\": %.2f, "
                  "\"interrupted\": %s, \"signal\": \"%s\", \"bad_frames\": %zu, \"stopped\": \"%s\", "
                  "\"masks\": \"%s\", \"dynamics\": \"%s\", \"mode\": \"%s\", "
                  "\"late_keyframe_masks\": %zu, \"keyframes_without_masks\": %zu, \"camera\": \"%s\", \"evaluation\": ",
                  geoyolo::jsonEscape(folder).c_str(), geoyolo::jsonEscape(config_path).c_str(), mapping.c_str(),
                  processed, tracked,
                  slam.tracker().framesLost(), slam.tracker().relocalizations(), slam.tracker().databaseRelocalizations(),
                  slam.tracker().restarts(), slam.map().numActiveKeyFrames(), slam.map().mapPoints().size(), empty_depth, blanked, out_of_order, seconds,
                  stopped_by ? "true" : "false",
                  stopped_by ? (std::string("SIG") + sigabbrev_np(stopped_by)).c_str() : "", bad_frames,
                  geoyolo::jsonEscape(stop_reason).c_str(),
                  masks_arg.c_str(), geoyolo::tracking::toString(config.tracking.dynamics_mode).c_str(),
                  timing_mode.c_str(), pstats.masks_applied, pstats.keyframes_without_masks,
                  geoyolo::jsonEscape(camera_from).c_str());
    // Split mapping reports its loops (and corrections) from the server.
    const std::vector<geoyolo::mapping::LoopEvent> loops = server ? server->takeLoops() : slam.loops();
    std::string loops_json = "[";
    for (size_t k = 0; k < loops.size(); ++k) {
      const auto& l = loops[k];
      char buf[900];
      int len = std::snprintf(buf, sizeof(buf),
                              "%s{\"keyframe_stamp\": %.6f, \"candidate_stamp\": %.6f, \"score\": %.4f, "
                              "\"matches\": %d, \"ransac_inliers\": %d, \"inliers\": %d, \"correction_m\": %.4f, "
                              "\"camera_before\": [%.4f, %.4f, %.4f], \"camera_loop\": [%.4f, %.4f, %.4f]",
                              loops_json.size() > 1 ? ", " : "", l.keyframe_stamp, l.candidate_stamp, l.score,
                              l.matches, l.ransac_inliers, l.inliers, l.correctionMetres(),
                              l.T_cw_before.inverse().translation().x(), l.T_cw_before.inverse().translation().y(),
                              l.T_cw_before.inverse().translation().z(), l.T_cw_loop.inverse().translation().x(),
                              l.T_cw_loop.inverse().translation().y(), l.T_cw_loop.inverse().translation().z());
      const auto& corrections = server ? server->corrections() : slam.loopCorrections();
      if (k < corrections.size()) {
        const auto& c = corrections[k];
        std::snprintf(buf + len, sizeof(buf) - static_cast<size_t>(len),
                      ", \"corrected\": %s, \"group_keyframes\": %zu, \"fused_points\": %zu, "
                      "\"loop_connections\": %zu, \"graph_keyframes\": %zu, \"graph_edges\": %zu, "
                      "\"max_keyframe_move_m\": %.4f, \"points_moved\": %zu",
                      c.applied ? "true" : "false", c.group_keyframes, c.fused_points, c.loop_connections,
                      c.graph_keyframes, c.graph_edges, c.max_keyframe_move_m, c.points_moved);
      }
      loops_json += std::string(buf) + "}";
    }
    loops_json += "]";
    geoyolo::io::writeFileAtomically((fs::path(out_dir) / "run.json").string(),
                                     summary + ate_json + ", \"motion_states\": " + motion_json +
                                         ", \"loops\": " + loops_json + ", \"keyframes_made\": " +
                                         std::to_string(keyframes) + ", \"map_loaded\": " + map_loaded_json +
                                         ", \"map_saved\": " + map_saved_json + "}\n");
    for (const auto& l : loops) {
      std::printf("loop: keyframe %lu (%.3f) sees keyframe %lu (%.3f): %d inliers, correction %.3f m\n",
                  static_cast<unsigned long>(l.keyframe_id), l.keyframe_stamp,
                  static_cast<unsigned long>(l.candidate_id), l.candidate_stamp, l.inliers, l.correctionMetres());
    }

    std::printf(
        "\n%zu frames in %.1f s (%.1f fps): %zu tracked, %zu lost, %zu relocalizations (%zu found by the keyframe "
        "database), %zu new maps, %zu keyframes\n",
        processed, seconds, processed / std::max(seconds, 1e-9), tracked, slam.tracker().framesLost(),
        slam.tracker().relocalizations(), slam.tracker().databaseRelocalizations(), slam.tracker().restarts(),
        slam.map().numActiveKeyFrames());
    if (ate_rmse >= 0) std::printf("ATE RMSE %.4f m over %zu poses\n", ate_rmse, traj.size());
    if (dense) {
      std::printf("dense static map: %zu points from %zu keyframes, %zu of them frozen (static_cloud.ply/.pcd, "
                  "static_map.bt)\n", dense_points, dense->keyframes(), dense->keyframesFrozen());
    }
    std::printf("\n%s", slam.timing().table().c_str());
    std::printf("outputs in %s\n", out_dir.c_str());
    if (!stop_reason.empty()) {
      std::fprintf(stderr, "geoyolo_run: error: stopped: %s; the outputs of %zu frames are written\n",
                   stop_reason.c_str(), processed);
      return 1;
    }
    return stopped_by ? 128 + stopped_by : 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_run: error: %s\n", e.what());
    return 1;
  }
}
