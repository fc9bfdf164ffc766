// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_evaluate: ATE / RPE of a TUM-format estimate against groundtruth.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/eval/trajectory_eval.h"
#include "geoyolo_slam/io/atomic_file.h"

namespace {

void usage(FILE* out) {
  std::fprintf(out,
               "usage: geoyolo_evaluate <groundtruth.txt> <estimate.txt> [--bonn-gt]\n"
               "                        [--max-dt SECONDS] [--rpe-delta SECONDS] [--json FILE] [--errors FILE]\n"
               "\n"
               "ATE RMSE after SE(3) Umeyama alignment (no scale) of the estimate onto the\n"
               "groundtruth, poses associated within --max-dt (default 0.02 s, like\n"
               "evo_ape --t_max_diff); RPE = translation error over --rpe-delta (default 1 s).\n"
               "  --bonn-gt   groundtruth is Bonn RGB-D Dynamic marker poses: convert them to\n"
               "              camera poses (T_ROS^-1 T_gt T_ROS T_M) before evaluating.\n"
               "  --json FILE also write the figures as JSON (atomically).\n"
               "  --errors FILE  also write each matched pose's ATE: `stamp error_m` per line\n"
               "              (atomically), to see where a trajectory goes wrong.\n");
}

void printStats(const char* name, const geoyolo::eval::ErrorStats& s) {
  std::printf("%-4s %9zu %10.6f %10.6f %10.6f %10.6f %10.6f %10.6f\n", name, s.count, s.rmse,
              s.mean, s.median, s.std, s.min, s.max);
}

}  // namespace

int main(int argc, char** argv) {
  std::string gt_path, est_path, json_path, errors_path;
  bool bonn = false;
  geoyolo::eval::EvaluationOptions options;
  try {
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        usage(stdout);
        return 0;
      } else if (a == "--bonn-gt") {
        bonn = true;
      } else if (a == "--max-dt") {
        options.max_dt_s = std::stod(args.value());
      } else if (a == "--rpe-delta") {
        options.rpe_delta_s = std::stod(args.value());
      } else if (a == "--json") {
        json_path = args.value();
      } else if (a == "--errors") {
        errors_path = args.value();
      } else if (!a.empty() && a[0] == '-') {
        throw geoyolo::Error("unknown option " + a);
      } else if (gt_path.empty()) {
        gt_path = a;
      } else if (est_path.empty()) {
        est_path = a;
      } else {
        throw geoyolo::Error("unexpected argument " + a);
      }
    }
    if (gt_path.empty() || est_path.empty()) {
      usage(stderr);
      return 2;
    }
    if (!(options.max_dt_s > 0) || !(options.rpe_delta_s > 0)) {
      throw geoyolo::Error("--max-dt and --rpe-delta must be positive");
    }
    geoyolo::io::Trajectory gt = geoyolo::io::readTumTrajectory(gt_path);
    const geoyolo::io::Trajectory est = geoyolo::io::readTumTrajectory(est_path);
    if (gt.empty()) throw geoyolo::Error("no poses in " + gt_path);
    if (est.empty()) throw geoyolo::Error("no poses in " + est_path);
    if (bonn) gt = geoyolo::eval::bonnMarkerToCamera(gt);

    geoyolo::eval::EvaluationResult r;
    try {
      r = geoyolo::eval::evaluateTrajectory(gt, est, options);
    } catch (const geoyolo::Error& e) {
      throw geoyolo::Error(gt_path + " vs " + est_path + ": " + e.what());
    }
    const std::string convention = bonn ? "bonn-camera (T_ROS^-1 T_gt T_ROS T_M)" : "as-is";
    std::printf("groundtruth %s (%zu poses, %s)\nestimate    %s (%zu poses)\n", gt_path.c_str(),
                r.groundtruth_poses, convention.c_str(), est_path.c_str(), r.estimate_poses);
    std::printf("matched %zu poses within %.3f s, %zu estimate poses without groundtruth\n",
                r.matched, options.max_dt_s, r.unmatched_estimate);
    std::printf("%-4s %9s %10s %10s %10s %10s %10s %10s   [m]\n", "", "count", "rmse", "mean",
                "median", "std", "min", "max");
    printStats("ATE", r.ate);
    printStats("RPE", r.rpe);
    if (!json_path.empty()) geoyolo::io::writeFileAtomically(json_path, geoyolo::eval::toJson(r, convention));
    if (!errors_path.empty()) {
      std::string text = "# stamp ate_error_m (after the SE(3) alignment of the whole estimate)\n";
      char line[64];
      for (size_t k = 0; k < r.ate_errors.size(); ++k) {
        std::snprintf(line, sizeof line, "%.6f %.6f\n", r.ate_stamps[k], r.ate_errors[k]);
        text += line;
      }
      geoyolo::io::writeFileAtomically(errors_path, text);
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_evaluate: error: %s\n", e.what());
    return 1;
  }
}
