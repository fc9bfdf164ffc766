// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/system/slam_config.h"

#include <cstdlib>
#include <filesystem>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/common/yaml_read.h"
#include "geoyolo_slam/detection/segmentation.h"

namespace geoyolo::system {

static_assert(static_cast<uint8_t>(detection::ClassGroup::kPriorDynamic) == optimization::kPriorDynamicGroup,
              "local BA's copy of the prior-dynamic class group");

namespace {
constexpr int kManyFrames = 100000;        // an upper bound that only catches typos (frames, features)
constexpr float kFarPx = 1000.0f;          // search radii in pixels
}  // namespace

std::string builtVocabularyPath() {
#ifdef GEOYOLO_DEFAULT_VOCABULARY
  return GEOYOLO_DEFAULT_VOCABULARY;
#else
  return "";
#endif
}

std::string resolveVocabulary(const std::string& setting, const std::string& config_dir, std::string* note) {
  namespace fs = std::filesystem;
  if (note) note->clear();
  if (setting == "none") return "";
  if (setting == "default") {
    const char* env = std::getenv("GEOYOLO_VOCABULARY");
    if (env && *env) {
      if (!fs::is_regular_file(env))
        throw Error(std::string("GEOYOLO_VOCABULARY names ") + env + ", which is not a file");
      return env;
    }
    const std::string built = builtVocabularyPath();
    if (!built.empty() && fs::is_regular_file(built)) return built;
    if (note) {
      *note = built.empty() ? "this build trained no vocabulary (no ../shared/data at build time)"
                            : "the built vocabulary " + built + " does not exist";
    }
    return "";
  }
  fs::path p(setting);
  if (p.is_relative() && !config_dir.empty()) p = fs::path(config_dir) / p;
  if (!fs::is_regular_file(p)) throw Error("place.vocabulary: " + p.string() + " is not a file");
  return p.string();
}

SlamConfig loadSlamConfig(const std::string& path) {
  SlamConfig c;
  c.camera = io::loadCameraConfig(path);  // validates the file and the camera sections
  const yaml::ConfigFile file = yaml::loadConfigFile(path);

  yaml::Section orb(file, "orb");
  orb.read("n_features", c.orb.n_features, 50, kManyFrames);
  orb.read("scale_factor", c.orb.scale_factor, 1.01, 4.0);
  orb.read("n_levels", c.orb.n_levels, 1, 16);
  orb.read("fast_threshold_high", c.orb.fast_threshold_high, 1, 254);
  orb.read("fast_threshold_low", c.orb.fast_threshold_low, 1, c.orb.fast_threshold_high);
  orb.finish();

  yaml::Section tr(file, "tracking");
  auto& t = c.tracking;
  tr.read("min_init_features", t.min_init_features, 10, kManyFrames);
  tr.read("motion_search_radius_px", t.motion_search_radius_px, 1.0f, kFarPx);
  tr.read("local_map_radius_px", t.local_map_radius_px, 0.5f, kFarPx);
  tr.read("min_inliers", t.min_inliers, 6, kManyFrames);
  tr.read("min_inliers_after_reloc", t.min_inliers_after_reloc, 6, kManyFrames);
  tr.read("provisional_points_frames", t.provisional_points_frames, 0, kManyFrames);
  tr.read("check_unsegmented_keyframes", t.check_unsegmented_keyframes);
  tr.read("provisional_triangulated", t.provisional_triangulated);
  tr.read("observe_late_points", t.observe_late_points);
  tr.read("refine_recent_frames", t.refine_recent_frames);
  tr.read("refine_final_frames", t.refine_final_frames);
  tr.read("refine_final_kept_frames", t.refine_final_kept_frames, 0, kManyFrames);
  tr.read("refine_final_sigma_m", t.refine_final_sigma_m, 0.0, 10.0);
  tr.read("refine_final_sigma_deg", t.refine_final_sigma_deg, 0.0, 90.0);
  tr.read("busy_mapping_max_queued", t.busy_mapping_max_queued, -1, 1000);
  tr.read("provisional_only_with_people", t.provisional_only_with_people);
  tr.read("close_depth_m", t.close_depth_m, 0.1, 100.0);
  tr.read("motion_prior_sigma_m", t.motion_prior_sigma_m, 0.0, 10.0);
  tr.read("motion_prior_sigma_deg", t.motion_prior_sigma_deg, 0.0, 90.0);
  tr.read("motion_prior_smoothing", t.motion_prior_smoothing, 0.01, 1.0);
  // A prior's two sigmas are set together (both 0: none).
  auto paired = [&](double m, double deg, const char* name, const char* none) {
    if ((m > 0) != (deg > 0)) {
      throw Error(path + ": tracking." + name + "_m and " + name + "_deg are set together (both 0: " + none + ")");
    }
  };
  paired(t.refine_final_sigma_m, t.refine_final_sigma_deg, "refine_final_sigma", "frames not held in the pass at the end");
  paired(t.motion_prior_sigma_m, t.motion_prior_sigma_deg, "motion_prior_sigma", "no prior");
  tr.read("max_frames_between_keyframes", t.max_frames_between_keyframes, 1, kManyFrames);
  tr.read("min_frames_between_keyframes", t.min_frames_between_keyframes, 0, t.max_frames_between_keyframes);
  tr.read("keyframe_ref_ratio", t.keyframe_ref_ratio, 0.05f, 1.0f);
  tr.read("lockstep_mapping_busy_frames", t.lockstep_mapping_busy_frames, 0, kManyFrames);
  tr.read("min_new_points", t.min_new_points, 0, kManyFrames);
  tr.read("relocalization_candidates", t.relocalization_candidates, 1, kManyFrames);
  tr.read("relocalization_database_candidates", t.relocalization_database_candidates, 0, kManyFrames);
  tr.read("restart_after_lost_frames", t.restart_after_lost_frames, 0, kManyFrames);
  tr.finish();

  yaml::Section dy(file, "dynamics");
  std::string mode = tracking::toString(t.dynamics_mode);
  dy.read("mode", mode);
  try {
    t.dynamics_mode = tracking::parseDynamicsMode(mode);
  } catch (const Error& e) {
    throw Error(dy.where() + ": " + e.what());
  }
  auto& d = t.dynamics;
  const double kSigmas = 100.0;
  dy.read("epipolar_thresh_sigma", d.epipolar_thresh_sigma, 0.1, kSigmas);
  dy.read("depth_thresh_sigma", d.depth_thresh_sigma, 0.1, kSigmas);
  dy.read("reprojection_thresh_sigma", d.reprojection_thresh_sigma, 0.1, kSigmas);
  dy.read("instance_outlier_ratio", d.instance_outlier_ratio, 0.01, 1.0);
  dy.read("min_matches", d.min_matches, 1, kManyFrames);
  dy.read("mutual_matches", d.mutual_matches);
  dy.read("min_moving_outliers", d.min_moving_outliers, 0, kManyFrames);
  dy.read("rigid_check_below_matches", d.rigid_check_below_matches, 0, kManyFrames);
  // Open interval (0.5, 1): a sensor no better than chance, or a certain one, breaks the Bayes rule.
  const double above_half = 0.5 + 1e-9, below_one = 1.0 - 1e-9;
  dy.read("alpha", d.alpha, above_half, below_one);
  dy.read("beta", d.beta, above_half, below_one);
  dy.read("moving_threshold", d.moving_threshold, 0.01, 0.99);
  dy.read("window_frames", d.window_frames, 1, 1000);
  dy.read("check_interval_frames", d.check_interval_frames, 0, kManyFrames);
  dy.read("min_gap_frames", d.min_gap_frames, 0, 1000);
  dy.read("mask_margin_px", d.mask_margin_px, 0, 100);
  dy.finish();

  yaml::Section mp(file, "mapping");
  mp.read("triangulation_neighbours", c.mapping.triangulation_neighbours, 1, 1000);
  mp.read("fusion_radius_px", c.mapping.fusion_radius_px, 0.5f, kFarPx);
  mp.read("redundancy_ratio", c.mapping.redundancy_ratio, 0.05, 1.0);
  mp.read("bundle_adjustment", c.mapping.bundle_adjustment);
  mp.read("ba_threads", c.mapping.ba.threads, 1, 256);
  mp.read("ba_first_iterations", c.mapping.ba.first_iterations, 0, 1000);
  mp.read("ba_second_iterations", c.mapping.ba.second_iterations, 0, 1000);
  mp.read("ba_function_tolerance", c.mapping.ba.function_tolerance, 1e-12, 0.5);
  mp.read("ba_max_local_keyframes", c.mapping.ba.max_local_keyframes, 0, kManyFrames);
  mp.read("ba_max_fixed_keyframes", c.mapping.ba.max_fixed_keyframes, 0, kManyFrames);
  mp.finish();

  yaml::Section be(file, "backend");
  be.read("rigid_segments", c.mapping.ba.rigid_segments);
  be.read("rigid_prior_dynamic", c.mapping.ba.rigid_prior_dynamic);
  be.read("rigid_pairs_per_object", c.mapping.ba.rigid_pairs_per_object, 1, 1000);
  be.read("rigid_min_separation_m", c.mapping.ba.rigid_min_separation_m, 0.0, 10.0);
  be.read("max_rigid_factors", c.mapping.ba.max_rigid_factors, 0, kManyFrames);
  be.read("epipolar", c.mapping.ba.epipolar);
  be.read("max_epipolar_factors", c.mapping.ba.max_epipolar_factors, 0, kManyFrames);
  be.read("time_reprojection_only", c.mapping.ba.time_reprojection_only);
  be.finish();

  yaml::Section lp(file, "loop");
  lp.read("enabled", c.loop.enabled);
  lp.read("correct", c.loop.correct);
  lp.read("global_ba", c.loop.global_ba);
  lp.read("global_ba_max_keyframes", c.loop.global_ba_max_keyframes, 0, kManyFrames);
  lp.read("global_ba_factors", c.loop.global_ba_factors);
  lp.read("global_ba_thread", c.loop.global_ba_thread);
  lp.read("consistency", c.loop.consistency, 0, 100);
  lp.read("min_keyframes_between", c.loop.min_keyframes_between, 0, kManyFrames);
  lp.read("min_matches", c.loop.min_matches, 3, kManyFrames);
  lp.read("min_inliers", c.loop.min_inliers, 3, kManyFrames);
  lp.read("min_projected", c.loop.min_projected, 3, kManyFrames);
  lp.read("ransac_iterations", c.loop.ransac_iterations, 1, kManyFrames);
  lp.read("covisible_checks", c.loop.covisible_checks, 0, 20);
  lp.read("agreement_m", c.loop.agreement_m, 0.0, 10.0);
  lp.read("agreement_deg", c.loop.agreement_deg, 0.0, 180.0);
  lp.finish();

  yaml::Section pl(file, "place");
  std::string vocabulary = "default";
  pl.read("vocabulary", vocabulary);
  pl.finish();
  try {
    const std::string dir = std::filesystem::path(file.fileOf("place", "vocabulary")).parent_path().string();
    c.vocabulary = resolveVocabulary(vocabulary, dir, &c.vocabulary_note);
  } catch (const Error& e) {
    throw Error(file.fileOf("place", "vocabulary") + ": " + e.what());
  }
  c.mapping.close_depth_m = c.tracking.close_depth_m;
  if (c.camera.fps > 0) c.tracking.frame_interval_s = 1.0 / c.camera.fps;

  // The dense section has its own loader (dense::loadDenseParams): its keys
  // are checked there.
  return c;
}

}  // namespace geoyolo::system
