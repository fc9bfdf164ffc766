// SPDX-License-Identifier: GPL-3.0-or-later
// Dense static mapping (issue 6): restoration, fusion, carving, metrics,
// files and bad input, on views rendered from the synthetic scene.
#include <gtest/gtest.h>
#include <octomap/OcTree.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <limits>

#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>
#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/dense/dense_config.h"
#include "geoyolo_slam/dense/dense_eval.h"
#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/dense/point_picker.h"
#include "geoyolo_slam/detection/segmentation.h"
#include "geoyolo_slam/io/tum_dataset.h"
#include "geoyolo_slam/synth/sequence.h"
#include "test_support.h"

namespace fs = std::filesystem;
using namespace geoyolo;
using geoyolo::synth::SyntheticScene;

namespace {

struct View {
  double t;
  Eigen::Isometry3d T_wc;
  cv::Mat bgr, depth, labels;
  cv::Mat truth_bgr, truth_depth;  // the scene without its moving objects
  std::vector<map::TrackedObject> objects;
};

const camera::Intrinsics kK;

camera::Intrinsics denseK() {
  camera::Intrinsics k;
  k.width = kK.width, k.height = kK.height, k.fx = kK.fx, k.fy = kK.fy, k.cx = kK.cx, k.cy = kK.cy;
  return k;
}

/// A sensor-noised view of the walking scene with its ground-truth masks and
/// motion states, plus the clean render of the background alone.
View renderView(const SyntheticScene& scene, double t, uint32_t frame) {
  View v;
  v.t = t;
  v.T_wc = scene.cameraPose(t);
  const auto boxes = scene.boxesAt(t);
  const synth::RenderedView clean = synth::renderView(boxes, v.T_wc, kK);
  synth::applySensorModel(clean, synth::SensorModel{}, 7, frame, v.bgr, v.depth);
  v.labels = clean.labels;
  std::vector<synth::Box> still;
  for (const auto& b : boxes)
    if (b.instance != SyntheticScene::kWalkingPerson && b.instance != SyntheticScene::kCarriedBox) still.push_back(b);
  const synth::RenderedView bg = synth::renderView(still, v.T_wc, kK);
  v.truth_bgr = bg.bgr;
  v.truth_depth = bg.depth_m;
  for (const auto& in : scene.instances()) {
    map::TrackedObject o;
    o.label = in.id;
    o.track_id = in.id;
    o.class_name = in.class_name;
    o.group = static_cast<uint8_t>(in.group == "prior_dynamic" ? detection::ClassGroup::kPriorDynamic
                                                                  : detection::ClassGroup::kMovable);
    o.state = scene.isMoving(in.id, t) ? map::MotionState::kMoving : map::MotionState::kStatic;
    v.objects.push_back(o);
  }
  return v;
}

dense::DenseKeyFrameInput input(const View& v, uint64_t id) {
  dense::DenseKeyFrameInput in;
  in.id = id;
  in.stamp = v.t;
  in.T_wc = v.T_wc;
  in.bgr = v.bgr;
  in.depth_m = v.depth;
  in.labels = v.labels;
  in.objects = v.objects;
  return in;
}

struct InpaintError {
  double colour = 0, depth = 0;
  size_t pixels = 0;
  // The same over the interpolated pixels only.
  double interp_colour = 0, interp_depth = 0;
  size_t interp_pixels = 0;
  // The interpolated pixels the map keeps (within 4 px of known depth).
  double kept_colour = 0, kept_depth = 0;
  size_t kept_pixels = 0;
};

/// Mean absolute colour (grey levels, over channels) and depth error of the
/// restored pixels against the true background.
InpaintError inpaintError(const dense::RestoredImage& r, const View& v) {
  InpaintError e;
  cv::Mat known = (r.fill != dense::kInterpolated) & (r.depth_m > 0), dist;
  cv::distanceTransform(~known, dist, cv::DIST_L2, 3);
  const float reach = static_cast<float>(dense::RestorationParams{}.cloud_interpolation_reach_px);
  for (int y = 0; y < r.fill.rows; ++y) {
    for (int x = 0; x < r.fill.cols; ++x) {
      const uint8_t f = r.fill.at<uint8_t>(y, x);
      if (f != dense::kWarped && f != dense::kInterpolated) continue;
      const float zt = v.truth_depth.at<float>(y, x);
      if (!(zt > 0.4f && zt < 4.0f)) continue;
      const cv::Vec3b a = r.bgr.at<cv::Vec3b>(y, x), b = v.truth_bgr.at<cv::Vec3b>(y, x);
      e.colour += (std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]) + std::abs(a[2] - b[2])) / 3.0;
      const double ec = (std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]) + std::abs(a[2] - b[2])) / 3.0;
      const double ed = std::abs(r.depth_m.at<float>(y, x) - zt);
      e.depth += ed;
      ++e.pixels;
      if (f == dense::kInterpolated) e.interp_colour += ec, e.interp_depth += ed, ++e.interp_pixels;
      if (f == dense::kInterpolated && dist.at<float>(y, x) <= reach) e.kept_colour += ec, e.kept_depth += ed, ++e.kept_pixels;
    }
  }
  if (e.pixels) e.colour /= e.pixels, e.depth /= e.pixels;
  if (e.interp_pixels) e.interp_colour /= e.interp_pixels, e.interp_depth /= e.interp_pixels;
  if (e.kept_pixels) e.kept_colour /= e.kept_pixels, e.kept_depth /= e.kept_pixels;
  return e;
}

}  // namespace

TEST(Interpolation, ReproducesLinearRampsExactly) {
  cv::Mat bgr(60, 80, CV_8UC3), depth(60, 80, CV_32FC1);
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) {
      bgr.at<cv::Vec3b>(y, x) = cv::Vec3b(2 * x, 3 * y, 50);
      depth.at<float>(y, x) = 1.0f + 0.01f * x + 0.02f * y;
    }
  const cv::Mat truth_bgr = bgr.clone(), truth_depth = depth.clone();
  cv::Mat hole(60, 80, CV_8UC1, cv::Scalar(0));
  hole(cv::Rect(20, 15, 30, 25)).setTo(255);
  bgr.setTo(cv::Scalar(0, 0, 0), hole);
  depth.setTo(0, hole);
  // Plain weights reproduce both ramps; the edge-aware colour weight reads
  // the same gradient everywhere on a colour ramp, so it changes nothing. A
  // depth ramp linear in the image is no plane in space (on a plane 1/z is
  // linear), so the depth weight is checked on a true plane in the next test.
  for (double lambda_colour : {0.0, 0.05}) {
    cv::Mat b = bgr.clone(), d = depth.clone();
    EXPECT_EQ(dense::interpolateHoles(b, d, hole, lambda_colour, 0.0, 40), 30u * 25u);
    double max_c = 0, max_d = 0;
    for (int y = 15; y < 40; ++y)
      for (int x = 20; x < 50; ++x) {
        for (int c = 0; c < 3; ++c)
          max_c = std::max(max_c, std::abs(double(b.at<cv::Vec3b>(y, x)[c]) - truth_bgr.at<cv::Vec3b>(y, x)[c]));
        max_d = std::max(max_d, double(std::abs(d.at<float>(y, x) - truth_depth.at<float>(y, x))));
      }
    EXPECT_LE(max_c, 1.0) << "lambda " << lambda_colour;
    EXPECT_LT(max_d, 1e-4) << "lambda " << lambda_colour;
  }
}

// The depth weight reads the gradient of inverse depth, which is the same at
// every pixel of a plane: on one slanted plane it weighs the neighbours alike
// (a gradient of depth would grow with z^2 and take the plane's far side for
// an edge). A neighbour beside an occlusion edge weighs less.
TEST(Interpolation, DepthWeightIsFlatOnAPlaneAndAvoidsOcclusionEdges) {
  const int w = 120, h = 90;
  const double lambda_depth = dense::RestorationParams{}.lambda_depth;
  ASSERT_GT(lambda_depth, 0.0);
  cv::Mat bgr(h, w, CV_8UC3, cv::Scalar(90, 90, 90)), plane(h, w, CV_32FC1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) plane.at<float>(y, x) = 1.0f / (0.25f + 0.004f * x + 0.006f * y);  // 4 m .. 1 m
  cv::Mat hole(h, w, CV_8UC1, cv::Scalar(0));
  const cv::Rect box(40, 30, 30, 25);
  hole(box).setTo(255);
  auto fill = [&](const cv::Mat& depth, double lambda) {
    cv::Mat b = bgr.clone(), d = depth.clone();
    d.setTo(0, hole);
    dense::interpolateHoles(b, d, hole, 0.0, lambda, 60);
    return d;
  };
  const cv::Mat d_plain = fill(plane, 0.0), d_edge = fill(plane, lambda_depth);
  double mean_diff = 0, mean_err = 0;
  for (int y = box.y; y < box.br().y; ++y)
    for (int x = box.x; x < box.br().x; ++x) {
      mean_diff += std::abs(d_edge.at<float>(y, x) - d_plain.at<float>(y, x)) / box.area();
      mean_err += std::abs(d_plain.at<float>(y, x) - plane.at<float>(y, x)) / box.area();
    }
  // (Measured: 8e-9 m; a weight from the gradient of depth gave 1.9e-4 m.)
  EXPECT_LT(mean_diff, 1e-5) << "weights differ on one plane (plain bilinear's own error " << mean_err << " m)";

  // A 2 px pole at 1 m in front of a wall at 3 m ends at the top of the
  // hole: the hole, all wall, should not be pulled towards the pole.
  cv::Mat wall(h, w, CV_32FC1, cv::Scalar(3.0f));
  wall(cv::Rect(50, 0, 2, box.y)).setTo(1.0f);
  double err[2] = {0, 0};
  for (int v = 0; v < 2; ++v) {
    const cv::Mat d = fill(wall, v ? lambda_depth : 0.0);
    for (int y = box.y; y < box.br().y; ++y)
      for (int x = 50; x < 52; ++x) err[v] += std::abs(d.at<float>(y, x) - 3.0f);
  }
  EXPECT_GT(err[0], 1.0) << "plain bilinear should feel the pole";
  EXPECT_LT(err[1], 0.8 * err[0]) << "plain " << err[0] << " m, edge-aware " << err[1] << " m";
}

TEST(Interpolation, LeavesPixelsOutOfReachUnfilled) {
  cv::Mat bgr(50, 50, CV_8UC3, cv::Scalar(100, 100, 100)), depth(50, 50, CV_32FC1, cv::Scalar(2.0f));
  cv::Mat hole(50, 50, CV_8UC1, cv::Scalar(0));
  hole(cv::Rect(5, 5, 40, 40)).setTo(255);
  depth.setTo(0, hole);
  EXPECT_LT(dense::interpolateHoles(bgr, depth, hole, 0.0, 0.0, 10), 40u * 40u);
  EXPECT_EQ(depth.at<float>(25, 25), 0.0f);  // 20 px from any valid pixel
  EXPECT_FLOAT_EQ(depth.at<float>(5, 25), 2.0f);
}

TEST(RemovedMask, DropsMovingAndUndecidedPersonsOnly) {
  cv::Mat labels(40, 40, CV_16UC1, cv::Scalar(0));
  labels(cv::Rect(0, 0, 10, 10)).setTo(1);   // moving box
  labels(cv::Rect(20, 0, 10, 10)).setTo(2);  // static person
  labels(cv::Rect(0, 20, 10, 10)).setTo(3);  // undecided person
  labels(cv::Rect(20, 20, 10, 10)).setTo(4); // undecided chair
  std::vector<map::TrackedObject> objects(4);
  const auto pd = static_cast<uint8_t>(detection::ClassGroup::kPriorDynamic);
  const auto mv = static_cast<uint8_t>(detection::ClassGroup::kMovable);
  objects[0] = {1, 1, "box", mv, {}, map::MotionState::kMoving, 0.9};
  objects[1] = {2, 2, "person", pd, {}, map::MotionState::kStatic, 0.0};
  objects[2] = {3, 3, "person", pd, {}, map::MotionState::kUnknown, -1};
  objects[3] = {4, 4, "chair", mv, {}, map::MotionState::kUnknown, -1};
  const cv::Mat m = dense::removedMask(labels, objects, true, 0);
  EXPECT_EQ(m.at<uint8_t>(5, 5), 255);
  EXPECT_EQ(m.at<uint8_t>(5, 25), 0);
  EXPECT_EQ(m.at<uint8_t>(25, 5), 255);
  EXPECT_EQ(m.at<uint8_t>(25, 25), 0);
  EXPECT_EQ(dense::removedMask(labels, objects, false, 0).at<uint8_t>(25, 5), 0);
  EXPECT_EQ(dense::removedMask(labels, objects, true, 3).at<uint8_t>(5, 12), 255);  // dilated
}

namespace {

/// Restores the moving objects' region of the keyframes at `targets` (s) of
/// `scene` with each of `variants`, from the six keyframes 0.5 s apart before
/// each, and returns every variant's error against the true background,
/// averaged over the keyframes (views are rendered once and shared). A target
/// with fewer than 5000 removed pixels is skipped; `used` counts the others.
/// Frames where the last variant leaves 5 % or more of the removed pixels
/// unfilled go to `unfilled_over_removed_x20`.
std::vector<InpaintError> restorationErrors(const SyntheticScene& scene, const std::vector<double>& targets,
                                            const std::vector<const dense::RestorationParams*>& variants,
                                            int& used, std::vector<size_t>* unfilled_over_removed_x20 = nullptr) {
  std::map<uint32_t, View> views;
  auto view = [&](uint32_t frame) -> const View& {
    auto it = views.find(frame);
    if (it == views.end()) it = views.emplace(frame, renderView(scene, frame / 30.0, frame)).first;
    return it->second;
  };
  std::vector<InpaintError> sum(variants.size());
  used = 0;
  for (double t_target : targets) {
    const uint32_t frame = static_cast<uint32_t>(std::lround(t_target * 30));
    const View target = view(frame);
    const cv::Mat removed = dense::removedMask(target.labels, target.objects, true, 4);
    if (cv::countNonZero(removed) < 5000) continue;
    ++used;
    std::set<int> moving_now;  // as the mapper does: what moves now never was background
    for (const auto& o : target.objects)
      if (o.state == map::MotionState::kMoving) moving_now.insert(o.track_id);
    std::vector<const View*> sources;
    std::vector<cv::Mat> source_removed;
    for (int k = 1; k <= 6; ++k) {
      sources.push_back(&view(frame - 15 * k));
      source_removed.push_back(dense::removedMask(sources.back()->labels, sources.back()->objects, true, 4, &moving_now));
    }
    std::vector<dense::RestorationSource> src;
    for (size_t i = 0; i < sources.size(); ++i)
      src.push_back({&sources[i]->bgr, &sources[i]->depth, &source_removed[i], sources[i]->T_wc});
    for (size_t v = 0; v < variants.size(); ++v) {
      const dense::RestoredImage r =
          dense::restoreKeyFrame(target.bgr, target.depth, removed, target.T_wc, src, denseK(), *variants[v]);
      const InpaintError e = inpaintError(r, target);
      sum[v].colour += e.colour, sum[v].depth += e.depth, sum[v].pixels += e.pixels;
      sum[v].interp_colour += e.interp_colour, sum[v].interp_depth += e.interp_depth;
      sum[v].interp_pixels += e.interp_pixels;
      sum[v].kept_colour += e.kept_colour, sum[v].kept_depth += e.kept_depth, sum[v].kept_pixels += e.kept_pixels;
      if (unfilled_over_removed_x20 && v + 1 == variants.size() && r.unfilled * 20 >= r.removed)
        unfilled_over_removed_x20->push_back(frame);
    }
  }
  for (InpaintError& e : sum) {
    if (used == 0) break;
    e.colour /= used, e.depth /= used, e.interp_colour /= used, e.interp_depth /= used;
    e.kept_colour /= used, e.kept_depth /= used;
  }
  return sum;
}

void printErrors(const std::vector<InpaintError>& e, const std::vector<const char*>& names) {
  for (size_t v = 0; v < e.size(); ++v)
    std::printf("%-24s colour %6.2f  depth %.4f m  (%zu px); interpolated only: colour %6.2f depth %.4f m (%zu px)\n",
                names[v], e[v].colour, e[v].depth, e[v].pixels, e[v].interp_colour, e[v].interp_depth,
                e[v].interp_pixels);
  for (size_t v = 0; v < e.size(); ++v)
    std::printf("%-24s interpolated and kept in the map: colour %6.2f depth %.4f m (%zu px)\n", names[v],
                e[v].kept_colour, e[v].kept_depth, e[v].kept_pixels);
}

}  // namespace

// The inpainting check: the moving objects' region of four keyframes
// is restored and compared with the true background behind it.
TEST(Restoration, MultiViewFillBeatsInterpolationAlone) {
  const SyntheticScene scene(synth::SceneContent::kWalking, synth::CameraMotion::kXyz, 1);
  dense::RestorationParams plain;
  plain.multi_view = false;
  plain.lambda_colour = plain.lambda_depth = 0.0;
  dense::RestorationParams edge = plain;
  edge.lambda_colour = dense::RestorationParams{}.lambda_colour;
  edge.lambda_depth = dense::RestorationParams{}.lambda_depth;
  dense::RestorationParams full_plain = plain, full_edge = edge;
  full_plain.multi_view = full_edge.multi_view = true;
  int used = 0;
  std::vector<size_t> poorly_filled;
  const std::vector<InpaintError> e =
      restorationErrors(scene, {3.0, 4.0, 5.0, 6.0}, {&plain, &edge, &full_plain, &full_edge}, used, &poorly_filled);
  ASSERT_EQ(used, 4) << "a moving object must be in view at t = 3, 4, 5, 6 s";
  printErrors(e, {"plain bilinear", "edge-aware bilinear", "multi-view + plain", "multi-view + edge-aware"});
  // The multi-view fill recovers the true background; interpolation alone cannot.
  EXPECT_LT(e[3].colour, 0.6 * e[0].colour);
  EXPECT_LT(e[3].depth, 0.5 * e[0].depth);
  EXPECT_LT(e[3].depth, 0.05);
  // With it, under 5 % of the removed pixels stay unfilled.
  for (size_t frame : poorly_filled) ADD_FAILURE() << "frame " << frame << ": 5 % or more of the removed pixels unfilled";
}

// 8.2 after the multi-view fill, on the interpolated pixels: taken over
// every keyframe 0.25 s apart from 3 to 12 s in which a moving object is in
// view (36), since the effect is a few percent and its sign varies from
// keyframe to keyframe. Measured (docs/dense_mapping.md): colour 9.91 against
// 10.08 grey levels, better in 26 of 36 keyframes; depth 0.0747 against
// 0.0749 m, better in 15 of 36, a tie. On real frames, where the edges of the
// hole continue through it, the depth weight wins (next test).
TEST(Restoration, EdgeAwareInterpolationAfterTheMultiViewFill) {
  const SyntheticScene scene(synth::SceneContent::kWalking, synth::CameraMotion::kXyz, 1);
  const dense::RestorationParams edge;
  ASSERT_GT(edge.lambda_colour, 0.0);
  ASSERT_GT(edge.lambda_depth, 0.0);
  dense::RestorationParams plain = edge;
  plain.lambda_colour = plain.lambda_depth = 0.0;
  std::vector<double> targets;
  for (double t = 3.0; t < 12.0; t += 0.25) targets.push_back(t);
  int used = 0;
  const std::vector<InpaintError> e = restorationErrors(scene, targets, {&plain, &edge}, used);
  ASSERT_GE(used, 30);
  std::printf("%d keyframes\n", used);
  printErrors(e, {"multi-view + plain", "multi-view + edge-aware"});
  ASSERT_GT(e[1].interp_pixels, 20000u);
  EXPECT_LT(e[1].interp_colour, 0.99 * e[0].interp_colour);
  EXPECT_LT(e[1].interp_depth, 1.005 * e[0].interp_depth);
}

// Real frames, holes of a few tens of pixels whose hidden pixels are known:
// the first 200 Bonn crowd frames show no person (YOLO finds none), so any
// region of them is static background. This is the hole size the edge-aware
// weight is meant for (what the multi-view fill leaves); on whole-person
// holes it ties (docs/dense_mapping.md, scripts/geoyolo bench inpaint).
TEST(Interpolation, EdgeAwareBeatsPlainBilinearOnSmallHolesInRealFrames) {
  GEOYOLO_REQUIRE_SHARED("data/rgbd_bonn_crowd_300/rgb.txt");
  const io::TumDatasetReader reader(test::sharedDir() + "/data/rgbd_bonn_crowd_300", io::TumDatasetReader::Options{});
  ASSERT_GT(reader.size(), 200u);
  const dense::RestorationParams defaults;
  ASSERT_GT(defaults.lambda_colour, 0.0);
  std::mt19937 rng(7);
  double colour[2] = {0, 0}, depth[2] = {0, 0};
  size_t pixels = 0, depth_pixels = 0;
  for (size_t i = 0; i < 200; i += 15) {
    const io::RgbdFrame f = reader.load(i);
    for (int k = 0; k < 4; ++k) {
      cv::Mat hole = cv::Mat::zeros(f.bgr.size(), CV_8U);
      std::uniform_int_distribution<int> w(20, 90), h(60, 220), cx(60, f.bgr.cols - 60), cy(60, f.bgr.rows - 60);
      cv::ellipse(hole, {cx(rng), cy(rng)}, {w(rng) / 2, h(rng) / 2}, std::uniform_real_distribution<double>(0, 30)(rng),
                  0, 360, cv::Scalar(255), -1);
      for (int v = 0; v < 2; ++v) {
        cv::Mat bgr = f.bgr.clone(), d = f.depth_m.clone();
        bgr.setTo(cv::Scalar(0, 0, 0), hole);
        d.setTo(0, hole);
        dense::interpolateHoles(bgr, d, hole, v ? defaults.lambda_colour : 0.0, v ? defaults.lambda_depth : 0.0,
                                defaults.max_search_px);
        for (int y = 0; y < hole.rows; ++y) {
          for (int x = 0; x < hole.cols; ++x) {
            if (!hole.at<uint8_t>(y, x)) continue;
            const cv::Vec3b a = bgr.at<cv::Vec3b>(y, x), t = f.bgr.at<cv::Vec3b>(y, x);
            colour[v] += (std::abs(a[0] - t[0]) + std::abs(a[1] - t[1]) + std::abs(a[2] - t[2])) / 3.0;
            pixels += v == 0;
            const float zt = f.depth_m.at<float>(y, x), ze = d.at<float>(y, x);
            if (zt > 0 && ze > 0) depth[v] += std::abs(zt - ze), depth_pixels += v == 0;
          }
        }
      }
    }
  }
  ASSERT_GT(pixels, 100000u);
  for (int v = 0; v < 2; ++v) colour[v] /= static_cast<double>(pixels), depth[v] /= static_cast<double>(depth_pixels);
  std::printf("real frames, 56 holes: plain colour %.3f depth %.4f m; edge-aware colour %.3f depth %.4f m\n", colour[0],
              depth[0], colour[1], depth[1]);
  EXPECT_LT(colour[1], 0.995 * colour[0]);
  EXPECT_LT(depth[1], 0.99 * depth[0]);
}

namespace {

/// Keyframes every 0.5 s of the walking scene (ground-truth poses, masks and
/// motion states), fed to a mapper with the given settings.
struct MappedScene {
  SyntheticScene scene{synth::SceneContent::kWalking, synth::CameraMotion::kXyz, 1};
  std::vector<double> frame_times, keyframe_times;
  std::vector<View> views;
  MappedScene() {
    for (int i = 0; i < 240; ++i) frame_times.push_back(i / 30.0);
    for (int k = 0; k < 16; ++k) {
      keyframe_times.push_back(0.5 * k);
      views.push_back(renderView(scene, 0.5 * k, 15 * k));
    }
  }
  dense::DenseMetrics map(dense::DenseParams p, dense::DenseMapper** keep = nullptr) const {
    static std::vector<std::unique_ptr<dense::DenseMapper>> alive;
    auto mapper = std::make_unique<dense::DenseMapper>(denseK(), p);
    for (size_t k = 0; k < views.size(); ++k) {
      const auto rep = mapper->addKeyFrame(input(views[k], k));
      EXPECT_TRUE(rep.accepted) << rep.message;
    }
    const dense::DenseMetrics m =
        dense::evaluateSyntheticMap(*mapper->cloud(), scene, frame_times, keyframe_times, kK);
    if (keep) {
      *keep = mapper.get();
      alive.push_back(std::move(mapper));
    }
    return m;
  }
};

const MappedScene& mappedScene() {
  static const MappedScene s;
  return s;
}

}  // namespace

TEST(DenseMapper, RestorationRemovesTheGhostsOfRawFusion) {
  const MappedScene& s = mappedScene();
  dense::DenseParams raw;
  raw.remove_moving = false;
  raw.carve_cloud = false;
  dense::DenseParams removed_only;
  removed_only.restore = false;
  removed_only.carve_cloud = false;
  const dense::DenseParams full;
  const auto m_raw = s.map(raw), m_removed = s.map(removed_only), m_full = s.map(full);
  for (const auto& [name, m] : {std::pair<const char*, dense::DenseMetrics>{"raw fusion", m_raw},
                                {"moving removed", m_removed},
                                {"removed + restored + carved", m_full}})
    std::printf("%-28s points %7zu ghosts %.4f%%  accuracy mean %.4f m median %.4f m  completeness %.3f (%zu)\n", name,
                m.points, 100 * m.ghost_ratio, m.accuracy_mean_m, m.accuracy_median_m, m.completeness, m.hidden_samples);
  EXPECT_GT(m_raw.ghost_ratio, 0.01);  // the walking person and the box leave trails
  EXPECT_LT(m_full.ghost_ratio, 0.005);
  EXPECT_LT(m_full.accuracy_mean_m, 0.02);
  // Other keyframes see most of the hidden background directly; restoration
  // must not lose any of it.
  EXPECT_GE(m_full.completeness, m_removed.completeness - 0.002);
  EXPECT_GT(m_full.completeness, 0.95);
}

TEST(DenseMapper, BoundsMemoryAndRefusesOnPoseUpdate) {
  const MappedScene& s = mappedScene();
  dense::DenseParams p;
  p.max_image_keyframes = 6;
  p.source_keyframes = 4;
  dense::DenseMapper* mapper = nullptr;
  s.map(p, &mapper);
  EXPECT_EQ(mapper->keyframes(), s.views.size());
  EXPECT_EQ(mapper->keyframesWithImages(), 6u);
  const auto before = mapper->cloud();
  Eigen::Vector3d c0 = Eigen::Vector3d::Zero();
  for (const auto& q : before->points) c0 += Eigen::Vector3d(q.x, q.y, q.z);
  c0 /= before->size();
  // Every keyframe moves by 1 m along x: the re-fused cloud follows.
  std::map<uint64_t, Eigen::Isometry3d> poses;
  for (size_t k = 0; k < s.views.size(); ++k) {
    Eigen::Isometry3d T = s.views[k].T_wc;
    T.translation().x() += 1.0;
    poses[k] = T;
  }
  poses[999] = Eigen::Isometry3d::Identity();
  const auto rep = mapper->updatePoses(poses);
  EXPECT_EQ(rep.updated, s.views.size());
  ASSERT_EQ(rep.unknown_ids.size(), 1u);
  EXPECT_EQ(rep.unknown_ids[0], 999u);
  const auto after = mapper->cloud();
  Eigen::Vector3d c1 = Eigen::Vector3d::Zero();
  for (const auto& q : after->points) c1 += Eigen::Vector3d(q.x, q.y, q.z);
  c1 /= after->size();
  EXPECT_NEAR(c1.x() - c0.x(), 1.0, 0.02);
  EXPECT_NEAR(c1.y() - c0.y(), 0.0, 0.02);
  EXPECT_NEAR(static_cast<double>(after->size()), static_cast<double>(before->size()), 0.05 * before->size());
}

TEST(DenseMapper, OldCloudsAreFrozenIntoOneWithoutChangingTheMap) {
  // Keeping 8 keyframe clouds apart: the other 8 are merged into the frozen
  // cloud. The map is the same as with every cloud kept apart, and a pose
  // update (a loop's correction) moves the frozen keyframes' points too:
  // each frozen point carries the keyframe it came from.
  const MappedScene& s = mappedScene();
  dense::DenseParams all, bounded;
  all.max_cloud_keyframes = 0;
  bounded.max_image_keyframes = 6;
  bounded.source_keyframes = 4;
  bounded.max_cloud_keyframes = 8;
  dense::DenseMapper *whole = nullptr, *mapper = nullptr;
  const auto m_all = s.map(all, &whole);
  const auto m_bounded = s.map(bounded, &mapper);
  std::printf("all clouds apart: points %zu ghosts %.4f%% completeness %.3f; 8 apart, %zu frozen: points %zu ghosts "
              "%.4f%% completeness %.3f\n",
              m_all.points, 100 * m_all.ghost_ratio, m_all.completeness, mapper->keyframesFrozen(), m_bounded.points,
              100 * m_bounded.ghost_ratio, m_bounded.completeness);
  EXPECT_EQ(whole->keyframesFrozen(), 0u);
  EXPECT_EQ(mapper->keyframesFrozen(), s.views.size() - 8);
  EXPECT_EQ(mapper->keyframes(), s.views.size());
  EXPECT_NEAR(static_cast<double>(m_bounded.points), static_cast<double>(m_all.points), 0.03 * m_all.points);
  EXPECT_LT(m_bounded.ghost_ratio, 0.005);
  EXPECT_GT(m_bounded.completeness, m_all.completeness - 0.01);
  // Every keyframe moves by 1 m along x: the 8 kept apart follow, and so
  // do the frozen ones.
  const auto before = mapper->cloud();
  std::map<uint64_t, Eigen::Isometry3d> poses;
  for (size_t k = 0; k < s.views.size(); ++k) {
    Eigen::Isometry3d T = s.views[k].T_wc;
    T.translation().x() += 1.0;
    poses[k] = T;
  }
  const auto rep = mapper->updatePoses(poses);
  EXPECT_EQ(rep.frozen, s.views.size() - 8);
  EXPECT_EQ(rep.frozen_moved, s.views.size() - 8);
  EXPECT_EQ(rep.updated, 8u);
  const auto after = mapper->cloud();
  auto meanX = [](const dense::Cloud& c) {
    double x = 0;
    for (const auto& q : c.points) x += q.x;
    return x / static_cast<double>(c.size());
  };
  const double shift = meanX(*after) - meanX(*before);
  EXPECT_NEAR(shift, 1.0, 0.02);
  // The OctoMap is rebuilt after the move, and frozen keyframes cast no
  // rays there any more: a little less is carved (measured +4.8 %).
  EXPECT_NEAR(static_cast<double>(after->size()), static_cast<double>(before->size()), 0.07 * before->size());
  // One frozen keyframe alone turned by 10 degrees about its own centre:
  // only its points move, and the same update again changes nothing.
  std::map<uint64_t, Eigen::Isometry3d> one;
  Eigen::Isometry3d T = poses.at(0);
  T.linear() = T.linear() * Eigen::AngleAxisd(10 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  one[0] = T;
  EXPECT_EQ(mapper->updatePoses(one).frozen_moved, 1u);
  EXPECT_EQ(mapper->updatePoses(one).frozen_moved, 0u);
}

TEST(DenseMapper, BadKeyFramesAreReportedAndTheMapSurvives) {
  dense::DenseMapper mapper(denseK(), dense::DenseParams{});
  const View v = renderView(mappedScene().scene, 1.0, 30);
  ASSERT_TRUE(mapper.addKeyFrame(input(v, 1)).accepted);
  const size_t points = mapper.cloud()->size();

  dense::DenseKeyFrameInput no_depth = input(v, 2);
  no_depth.depth_m = cv::Mat(v.depth.size(), CV_32FC1, cv::Scalar(0));
  auto rep = mapper.addKeyFrame(no_depth);
  EXPECT_FALSE(rep.accepted);
  EXPECT_NE(rep.message.find("no valid depth"), std::string::npos) << rep.message;

  dense::DenseKeyFrameInput nan_pose = input(v, 3);
  nan_pose.T_wc.translation().x() = std::nan("");
  rep = mapper.addKeyFrame(nan_pose);
  EXPECT_FALSE(rep.accepted);
  EXPECT_NE(rep.message.find("not finite"), std::string::npos) << rep.message;

  dense::DenseKeyFrameInput mm = input(v, 4);
  v.depth.convertTo(mm.depth_m, CV_16UC1, 1000.0);
  rep = mapper.addKeyFrame(mm);
  EXPECT_FALSE(rep.accepted);
  EXPECT_NE(rep.message.find("32FC1"), std::string::npos) << rep.message;

  EXPECT_FALSE(mapper.addKeyFrame(input(v, 1)).accepted);  // repeated id
  EXPECT_EQ(mapper.keyframes(), 1u);
  EXPECT_EQ(mapper.cloud()->size(), points);
  EXPECT_THROW(mapper.save("/proc/geoyolo-not-writable"), Error);
}

TEST(DenseMapper, SavesCloudAndOctoMapThatLoadBack) {
  dense::DenseMapper mapper(denseK(), dense::DenseParams{});
  const View v = renderView(mappedScene().scene, 2.0, 60);
  ASSERT_TRUE(mapper.addKeyFrame(input(v, 7)).accepted);
  const std::string dir = test::makeTempDir("dense_save");
  mapper.save(dir);
  const auto ply = dense::loadCloud(dir + "/static_cloud.ply");
  const auto pcd = dense::loadCloud(dir + "/static_cloud.pcd");
  EXPECT_EQ(ply->size(), mapper.cloud()->size());
  EXPECT_EQ(pcd->size(), ply->size());
  EXPECT_GT(ply->size(), 1000u);
  EXPECT_EQ(ply->points[10].r, mapper.cloud()->points[10].r);
  EXPECT_EQ(pcd->points[10].g, mapper.cloud()->points[10].g);
  EXPECT_FLOAT_EQ(ply->points[10].z, mapper.cloud()->points[10].z);
  octomap::OcTree tree(0.1);
  ASSERT_TRUE(tree.readBinary(dir + "/static_map.bt"));
  EXPECT_NEAR(tree.getResolution(), 0.05, 1e-9);
  EXPECT_GT(tree.getNumLeafNodes(), 100u);
  for (const auto& f : fs::directory_iterator(dir)) EXPECT_NE(f.path().filename().string()[0], '.') << f.path();

  // An empty map is still a valid pair of files; a bad extension is an error.
  dense::saveCloud(dense::Cloud(), dir + "/empty.ply");
  dense::saveCloud(dense::Cloud(), dir + "/empty.pcd");
  EXPECT_EQ(dense::loadCloud(dir + "/empty.pcd")->size(), 0u);
  EXPECT_THROW(dense::saveCloud(*ply, dir + "/cloud.xyz"), Error);
  EXPECT_THROW(dense::loadCloud(dir + "/missing.ply"), Error);
  test::writeText(dir + "/junk.pcd", "not a cloud\n");  // crashes PCL's own reader
  EXPECT_THROW(dense::loadCloud(dir + "/junk.pcd"), Error);
  test::writeText(dir + "/junk.ply", "ply\nformat ascii 1.0\n");
  EXPECT_THROW(dense::loadCloud(dir + "/junk.ply"), Error);
}

// A map saved with its static cloud (--save-map with --dense) and loaded
// again: the new run's dense map starts from the saved cloud, in the saved
// map's frame, and fuses new keyframes on top of it.
TEST(DenseMapper, AStaticCloudSavedWithAMapLoadsBackAndGrowsWithNewKeyFrames) {
  const std::string dir = test::makeTempDir("dense_beside");
  const std::string map_file = dir + "/room.gymap";
  EXPECT_EQ(dense::staticCloudBeside(map_file), map_file + ".static_cloud.pcd");
  const View first = renderView(mappedScene().scene, 2.0, 60);
  size_t saved = 0;
  {
    dense::DenseMapper mapper(denseK(), dense::DenseParams{});
    ASSERT_TRUE(mapper.addKeyFrame(input(first, 1)).accepted);
    saved = mapper.cloud()->size();
    dense::saveCloud(*mapper.cloud(), dense::staticCloudBeside(map_file));
  }
  ASSERT_GT(saved, 1000u);
  dense::DenseMapper reloaded(denseK(), dense::DenseParams{});
  const size_t loaded = reloaded.loadStaticCloud(*dense::loadCloud(dense::staticCloudBeside(map_file)));
  EXPECT_EQ(loaded, saved) << "the saved cloud is on the voxel grid already";
  EXPECT_EQ(reloaded.keyframes(), 0u);
  const auto start = reloaded.cloud();
  // The outlier filter runs on every fused cloud: on the saved one again it
  // takes another few per cent of its edge points.
  EXPECT_NEAR(static_cast<double>(start->size()), static_cast<double>(saved), 0.06 * saved);
  ASSERT_NE(reloaded.octree(), nullptr);
  EXPECT_GT(reloaded.octree()->getNumLeafNodes(), 100u) << "its voxels are occupied";
  // Another view of the room adds what the first did not see.
  const View second = renderView(mappedScene().scene, 0.5, 15);
  ASSERT_TRUE(reloaded.addKeyFrame(input(second, 2)).accepted);
  EXPECT_GT(reloaded.cloud()->size(), start->size() + 500);
}

TEST(DenseConfig, ReadsTheDenseSectionAndRejectsBadValues) {
  const std::string dir = test::makeTempDir("dense_cfg");
  test::writeText(dir + "/ok.yaml", "dense:\n  voxel_m: 0.03\n  lambda_colour: 0.0\n  carve_cloud: false\n");
  const auto p = dense::loadDenseParams(dir + "/ok.yaml");
  EXPECT_DOUBLE_EQ(p.voxel_m, 0.03);
  EXPECT_DOUBLE_EQ(p.restoration.lambda_colour, 0.0);
  EXPECT_FALSE(p.carve_cloud);
  test::writeText(dir + "/bad.yaml", "dense:\n  voxel_m: -1\n");
  EXPECT_THROW(dense::loadDenseParams(dir + "/bad.yaml"), Error);
  test::writeText(dir + "/type.yaml", "dense:\n  restore: maybe\n");
  EXPECT_THROW(dense::loadDenseParams(dir + "/type.yaml"), Error);
  EXPECT_NO_THROW(dense::loadDenseParams(test::configPath("bonn.yaml")));
  auto message = [](const std::string& path) {
    try {
      dense::loadDenseParams(path);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  test::writeText(dir + "/typo.yaml", "dense:\n  voxel: 0.03\n");
  EXPECT_NE(message(dir + "/typo.yaml").find("dense: unknown key 'voxel' (did you mean 'voxel_m'?)"),
            std::string::npos) << message(dir + "/typo.yaml");
  test::writeText(dir + "/range.yaml", "dense:\n  min_depth_m: 0.5\n  max_depth_m: 0.4\n");
  EXPECT_NE(message(dir + "/range.yaml").find("'min_depth_m' must be below 'max_depth_m'"), std::string::npos)
      << message(dir + "/range.yaml");
  test::writeText(dir + "/section.yaml", "dence:\n  voxel_m: 0.03\n");
  EXPECT_NE(message(dir + "/section.yaml").find("unknown section 'dence' (did you mean 'dense'?)"),
            std::string::npos) << message(dir + "/section.yaml");
}

// The runner stopped mid-run by a signal, sent to the binary itself or to
// `scripts/geoyolo run` (which execs it), or by `timeout`: it exits with
// 128 + the signal (timeout: 124) and every output is there and loads
// (trajectories, run.json naming the signal, the sparse and dense maps).
// In a forked child: runs `args` (args[0] a path); never returns.
[[noreturn]] void execArgs(std::vector<std::string> args) {
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  execv(argv[0], argv.data());
  _exit(127);
}

struct StopCase {
  const char* name;
  int sig;            // sent once frame 50 is reported (0: `timeout` sends it)
  bool via_wrapper;   // scripts/geoyolo run instead of geoyolo_run
};

// One synthetic dynamic sequence (240 frames) for the runner's fault tests.
class SyntheticRun : public ::testing::Test {
 protected:
  static const std::string& sequence() {
    static const std::string seq = [] {
      synth::SequenceOptions o;
      o.scenario = "walking_xyz";
      o.frames = 240;
      o.out_dir = test::makeTempDir("stopped_seq") + "/seq";
      synth::generateSequence(o);
      return o.out_dir;
    }();
    return seq;
  }
};

class RunnerStopped : public SyntheticRun, public ::testing::WithParamInterface<StopCase> {};

TEST_P(RunnerStopped, WritesEveryOutputAndExitsWithTheSignal) {
  const StopCase c = GetParam();
  const std::string out = test::makeTempDir(std::string("stopped_") + c.name) + "/out";
  const std::string bin = std::string(GEOYOLO_BIN_DIR) + "/geoyolo_run";
  const std::string wrapper = std::string(GEOYOLO_SCRIPTS_DIR) + "/geoyolo";
  const std::string config = test::configPath("synthetic.yaml");
  const std::string seq = sequence();
  std::vector<std::string> args;
  // `timeout` fires about frame 120 of 240: predicted from the pace of the
  // wrapper runs before (frames 25 to 50), as machines differ (session 17's
  // did 17.7 frames a second, session 18's 50); 4 s when this case runs
  // alone (frames 60-200 on those two).
  static double timeout_s = 0;
  if (c.sig == 0) {
    char seconds[32];
    std::snprintf(seconds, sizeof(seconds), "%.2f", timeout_s > 0 ? std::max(timeout_s, 1.0) : 4.0);
    args = {"/usr/bin/timeout", "-s", "TERM", seconds};
  }
  if (c.via_wrapper || c.sig == 0) {
    args.insert(args.end(), {"/bin/bash", wrapper, "run", seq, "--config", config, "--out", out});
  } else {
    args.insert(args.end(), {bin, seq, "--config", config, "--out", out, "--dense"});
  }
  int pipe_fd[2];
  ASSERT_EQ(pipe(pipe_fd), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    dup2(pipe_fd[1], STDOUT_FILENO);
    close(pipe_fd[0]);
    // The wrapper runs the binaries of this build as they are (no catkin_make
    // from inside the tests).
    setenv("GEOYOLO_NO_BUILD", "1", 1);
    setenv("GEOYOLO_WS", (std::filesystem::path(GEOYOLO_BIN_DIR) / "../../..").lexically_normal().c_str(), 1);
    execArgs(args);
  }
  close(pipe_fd[1]);
  FILE* child_out = fdopen(pipe_fd[0], "r");
  char line[512];
  bool signalled = c.sig == 0, frame50 = false;
  const auto started = std::chrono::steady_clock::now();
  double t25 = -1;
  auto since = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count(); };
  while (std::fgets(line, sizeof(line), child_out)) {
    if (std::strncmp(line, "frame 25/", 9) == 0) t25 = since();
    if (std::strncmp(line, "frame 50/", 9) == 0 && !frame50) {
      frame50 = true;
      const double t50 = since();
      if (c.via_wrapper && c.sig != 0 && t25 > 0) timeout_s = std::max(timeout_s, t50 + 70 * (t50 - t25) / 25);
    }
    if (!signalled && frame50) {
      kill(pid, c.sig);  // the wrapper's pid is the runner's after exec
      signalled = true;
    }
  }
  std::fclose(child_out);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(frame50) << "the run never reported frame 50";
  ASSERT_TRUE(WIFEXITED(status)) << "killed by signal " << (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  EXPECT_EQ(WEXITSTATUS(status), c.sig ? 128 + c.sig : 124) << "exit code: 128 + the signal (timeout: 124)";
  std::ifstream run_json(out + "/run.json");
  const std::string json((std::istreambuf_iterator<char>(run_json)), std::istreambuf_iterator<char>());
  EXPECT_NE(json.find("\"interrupted\": true"), std::string::npos) << json;
  const std::string signame = std::string("\"signal\": \"SIG") + sigabbrev_np(c.sig ? c.sig : SIGTERM) + "\"";
  EXPECT_NE(json.find(signame), std::string::npos) << json;
  std::ifstream traj(out + "/trajectory.txt");
  size_t poses = 0;
  for (std::string l; std::getline(traj, l);) poses += !l.empty() && l[0] != '#';
  // The default timing (keyframe masks 5 frames late) builds the map from a
  // segmented frame: the frames before its masks come are not tracked.
  EXPECT_GE(poses, 44u);
  EXPECT_LT(poses, 240u) << "the run was stopped early";
  const auto cloud = dense::loadCloud(out + "/static_cloud.ply");
  EXPECT_GT(cloud->size(), 1000u);
  EXPECT_EQ(dense::loadCloud(out + "/static_cloud.pcd")->size(), cloud->size());
  octomap::OcTree tree(0.05);
  EXPECT_TRUE(tree.readBinary(out + "/static_map.bt"));
  EXPECT_GT(tree.size(), 100u);
  for (const char* f : {"keyframe_trajectory.txt", "online_trajectory.txt", "timing.csv", "map_points.ply"}) {
    EXPECT_GT(std::filesystem::file_size(out + "/" + f), 0u) << f;
  }
  for (const auto& e : std::filesystem::directory_iterator(out)) {
    EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos) << "a temporary file was left: " << e.path();
  }
}

INSTANTIATE_TEST_SUITE_P(Signals, RunnerStopped,
                         ::testing::Values(StopCase{"int", SIGINT, false}, StopCase{"term", SIGTERM, false},
                                           StopCase{"hup", SIGHUP, false}, StopCase{"wrapper_int", SIGINT, true},
                                           StopCase{"wrapper_term", SIGTERM, true},
                                           StopCase{"wrapper_hup", SIGHUP, true}, StopCase{"timeout", 0, true}),
                         [](const ::testing::TestParamInfo<StopCase>& i) { return std::string(i.param.name); });

// Runs `args` (args[0] a path), its stdout and stderr into `output`;
// returns the exit status (-1: killed by a signal).
int runCapturing(std::vector<std::string> args, std::string& output) {
  int pipe_fd[2];
  if (pipe(pipe_fd) != 0) return -1;
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(pipe_fd[1], STDOUT_FILENO);
    dup2(pipe_fd[1], STDERR_FILENO);
    close(pipe_fd[0]);
    execArgs(args);
  }
  close(pipe_fd[1]);
  char buf[4096];
  for (ssize_t k; (k = read(pipe_fd[0], buf, sizeof(buf))) > 0;) output.append(buf, static_cast<size_t>(k));
  close(pipe_fd[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// The sequence of SyntheticRun, hard-linked into `dir` (its files can then
// be replaced or removed one by one), with its list of colour images.
std::vector<std::string> linkSequence(const std::string& from, const std::string& dir) {
  std::filesystem::copy(from, dir, std::filesystem::copy_options::recursive |
                                       std::filesystem::copy_options::create_hard_links);
  std::vector<std::string> rgb;
  std::ifstream list(dir + "/rgb.txt");
  for (std::string l; std::getline(list, l);) {
    if (l.empty() || l[0] == '#') continue;
    rgb.push_back(dir + "/" + l.substr(l.find(' ') + 1));
  }
  return rgb;
}

std::string readRunJson(const std::string& out) {
  std::ifstream f(out + "/run.json");
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

size_t countPoses(const std::string& path) {
  std::ifstream traj(path);
  size_t poses = 0;
  for (std::string l; std::getline(traj, l);) poses += !l.empty() && l[0] != '#';
  return poses;
}

// A truncated image mid-run is skipped with a warning and the run goes on;
// a run of unreadable frames (the rest of the recording gone) stops it, and
// the outputs of the frames before are written, with the reason in run.json.
TEST_F(SyntheticRun, ABadFrameIsSkippedAndARunOfThemStopsTheRunWithItsOutputs) {
  const std::string dir = test::makeTempDir("bad_frames");
  const std::vector<std::string> rgb = linkSequence(sequence(), dir + "/seq");
  ASSERT_EQ(rgb.size(), 240u);
  const std::string bin = std::string(GEOYOLO_BIN_DIR) + "/geoyolo_run";
  const std::string config = test::configPath("synthetic.yaml");

  std::filesystem::remove(rgb[30]);
  test::writeText(rgb[30], "\x89PNG\r\n\x1a\n truncated");
  std::string log;
  EXPECT_EQ(runCapturing({bin, dir + "/seq", "--config", config, "--out", dir + "/one"}, log), 0) << log;
  EXPECT_NE(log.find("frame 30 skipped"), std::string::npos) << log;
  std::string json = readRunJson(dir + "/one");
  EXPECT_NE(json.find("\"bad_frames\": 1, \"stopped\": \"\""), std::string::npos) << json;
  EXPECT_GE(countPoses(dir + "/one/trajectory.txt"), 220u) << "the frames after the bad one are tracked";

  for (size_t i = 100; i < rgb.size(); ++i) std::filesystem::remove(rgb[i]);
  log.clear();
  EXPECT_EQ(runCapturing({bin, dir + "/seq", "--config", config, "--out", dir + "/rest"}, log), 1) << log;
  EXPECT_NE(log.find("stopped: 10 frames in a row could not be read"), std::string::npos) << log;
  json = readRunJson(dir + "/rest");
  EXPECT_NE(json.find("\"bad_frames\": 11, \"stopped\": \"10 frames in a row"), std::string::npos) << json;
  const size_t poses = countPoses(dir + "/rest/trajectory.txt");
  EXPECT_GE(poses, 85u);
  EXPECT_LT(poses, 100u);
  EXPECT_GT(std::filesystem::file_size(dir + "/rest/keyframe_trajectory.txt"), 0u);
}

// --mapping-frames: the split graph's local mapping, busy some frames per
// keyframe (the live graph's lag, deterministic). Its answers come late, so
// it is idle less often and fewer keyframes are made than in lockstep; every
// frame is still tracked. It needs the replicated mapping whose answers it times.
TEST_F(SyntheticRun, LocalMappingBusyFramesPerKeyframeIsTheSplitGraphsLag) {
  const std::string dir = test::makeTempDir("mapping_frames");
  const std::string bin = std::string(GEOYOLO_BIN_DIR) + "/geoyolo_run";
  const std::string config = test::configPath("synthetic.yaml");
  std::string log;
  ASSERT_EQ(runCapturing({bin, sequence(), "--config", config, "--out", dir + "/lockstep", "--max-frames", "120"}, log), 0)
      << log;
  ASSERT_EQ(runCapturing({bin, sequence(), "--config", config, "--out", dir + "/late", "--max-frames", "120",
                          "--mapping-frames", "8"},
                         log),
            0)
      << log;
  auto keyframes = [](const std::string& json) {
    const size_t at = json.find("\"keyframes\": ");
    return at == std::string::npos ? -1 : std::stoi(json.substr(at + 14));
  };
  const std::string lockstep = readRunJson(dir + "/lockstep"), late = readRunJson(dir + "/late");
  std::printf("keyframes in 120 frames: %d lockstep, %d with local mapping busy 8 frames per keyframe\n",
              keyframes(lockstep), keyframes(late));
  // Measured: 5 and 2; 116 of 120 frames tracked in both (the first wait for their masks).
  EXPECT_GE(keyframes(late), 2);
  EXPECT_LT(keyframes(late), keyframes(lockstep));
  EXPECT_GE(countPoses(dir + "/late/trajectory.txt"), 110u);
  EXPECT_EQ(countPoses(dir + "/late/trajectory.txt"), countPoses(dir + "/lockstep/trajectory.txt"));
  log.clear();
  EXPECT_EQ(runCapturing({bin, sequence(), "--config", config, "--out", dir + "/bad", "--mapping", "threaded",
                          "--mapping-frames", "4"},
                         log),
            1)
      << log;
  EXPECT_NE(log.find("--mapping-frames needs --mapping replicated"), std::string::npos) << log;
}

// An output folder that cannot be written is found before the first frame.
TEST_F(SyntheticRun, AnUnwritableOutputFolderIsFoundBeforeTheFirstFrame) {
  std::string log;
  const std::string bin = std::string(GEOYOLO_BIN_DIR) + "/geoyolo_run";
  // /sys exists and is a folder, but not even root can create a file in it.
  EXPECT_EQ(runCapturing({bin, sequence(), "--config", test::configPath("synthetic.yaml"), "--out", "/sys"}, log), 1)
      << log;
  EXPECT_NE(log.find("output folder /sys is not writable"), std::string::npos) << log;
  EXPECT_EQ(log.find("frame 25/"), std::string::npos) << "no frame was processed: " << log;
}

// Point picking (docs/architecture.md 9): a click snaps to the nearest map point within
// the radius, and the distances are those between the snapped points.
TEST(PointPicking, SnapsToTheNearestCloudPointAndMeasuresBetweenPicks) {
  dense::PointPicker::Cloud grid;  // a 1 x 1 m plane at z = 1, 2 cm spacing
  for (int i = 0; i <= 50; ++i) {
    for (int j = 0; j <= 50; ++j) {
      pcl::PointXYZRGB p;
      p.x = 0.02f * i, p.y = 0.02f * j, p.z = 1.0f;
      p.r = static_cast<uint8_t>(i), p.g = static_cast<uint8_t>(j), p.b = 7;
      grid.push_back(p);
    }
  }
  pcl::PointXYZRGB nan_point;
  nan_point.x = nan_point.y = nan_point.z = std::numeric_limits<float>::quiet_NaN();
  grid.push_back(nan_point);
  dense::PointPicker picker(0.05);
  picker.setCloud(grid);
  EXPECT_EQ(picker.cloudSize(), 51u * 51u) << "non-finite points are not pickable";

  // 1.4 cm from (0.02, 0, 1), 1.8 cm from (0, 0, 1).
  const dense::Pick a = picker.pick({0.013, 0.007, 1.01});
  EXPECT_TRUE(a.snapped);
  EXPECT_NEAR((a.point - Eigen::Vector3d(0.02, 0.0, 1.0)).norm(), 0.0, 1e-6);
  EXPECT_NEAR(a.snap_distance_m, std::sqrt(0.007 * 0.007 * 2 + 0.01 * 0.01), 1e-6);
  EXPECT_EQ(a.r, 1);
  EXPECT_EQ(a.g, 0);
  EXPECT_EQ(a.index, 1);
  EXPECT_EQ(a.to_previous_m, 0.0);

  const dense::Pick b = picker.pick({0.62, 0.401, 1.003});  // snaps to (0.62, 0.40, 1)
  EXPECT_TRUE(b.snapped);
  EXPECT_NEAR(b.to_previous_m, std::hypot(0.6, 0.4), 1e-6);
  // A click 0.3 m off the plane is not on the map: it stays where it is.
  const dense::Pick c = picker.pick({0.62, 0.40, 1.3});
  EXPECT_FALSE(c.snapped);
  EXPECT_EQ(c.point, Eigen::Vector3d(0.62, 0.40, 1.3));
  EXPECT_NEAR(c.to_previous_m, 0.3, 1e-6);
  EXPECT_NEAR(c.path_length_m, std::hypot(0.6, 0.4) + 0.3, 1e-6);
  EXPECT_NEAR(c.to_first_m, std::sqrt(0.6 * 0.6 + 0.4 * 0.4 + 0.3 * 0.3), 1e-6);

  EXPECT_THROW(picker.pick({0.1, std::numeric_limits<double>::quiet_NaN(), 1.0}), Error);
  ASSERT_EQ(picker.picks().size(), 3u) << "a refused click leaves the picks alone";
  const std::string csv = picker.csv();
  EXPECT_EQ(csv.rfind("measurement,index,x_m,y_m,z_m,snapped", 0), 0u) << csv;
  EXPECT_NE(csv.find("\n1,2,0.6200,0.4000,1.0000,1,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("\n1,3,0.6200,0.4000,1.3000,0,"), std::string::npos) << csv;

  picker.reset();  // a new measurement; the first one stays in the CSV
  EXPECT_TRUE(picker.picks().empty());
  EXPECT_EQ(picker.measurement(), 2);
  const dense::Pick e = picker.pick({0.5, 0.5, 1.0});
  EXPECT_EQ(e.index, 1);
  EXPECT_EQ(e.to_previous_m, 0.0);
  const std::string csv2 = picker.csv();
  EXPECT_NE(csv2.find("\n1,3,0.6200,0.4000,1.3000,0,"), std::string::npos) << csv2;
  EXPECT_NE(csv2.find("\n2,1,0.5000,0.5000,1.0000,1,"), std::string::npos) << csv2;

  // A later session keeps this file's measurements and numbers on after them.
  dense::PointPicker later(0.05);
  later.setCloud(grid);
  later.keepEarlier(csv2);
  EXPECT_EQ(later.measurement(), 3);
  later.pick({0.02, 0.0, 1.0});
  const std::string csv3 = later.csv();
  EXPECT_EQ(csv3.rfind(csv2, 0), 0u) << "the earlier rows come first, unchanged:\n" << csv3;
  EXPECT_NE(csv3.find("\n3,1,0.0200,0.0000,1.0000,1,"), std::string::npos) << csv3;
  EXPECT_THROW(later.keepEarlier("x,y,z\n1,2,3\n"), Error) << "a file of another kind is not taken over";
  dense::PointPicker empty_file(0.05);
  empty_file.keepEarlier(dense::PointPicker(0.05).csv());  // a header and no rows
  EXPECT_EQ(empty_file.measurement(), 1);

  dense::PointPicker no_cloud(0.05);
  const dense::Pick d = no_cloud.pick({1, 2, 3});
  EXPECT_FALSE(d.snapped);
  EXPECT_EQ(d.point, Eigen::Vector3d(1, 2, 3));
  no_cloud.setCloud(dense::PointPicker::Cloud{});
  EXPECT_FALSE(no_cloud.pick({1, 2, 3}).snapped);
  EXPECT_THROW(dense::PointPicker(-0.01), Error);
  EXPECT_THROW(dense::PointPicker(std::numeric_limits<double>::infinity()), Error);
}

// On a real fused static map of the synthetic room, clicks that land 3 cm in
// front of a surface (as on a rendered splat) snap onto the surface, and the
// distances between picks are the true ones.
TEST(PointPicking, MeasuresTrueDistancesOnAFusedStaticMap) {
  const SyntheticScene scene(synth::SceneContent::kWalking, synth::CameraMotion::kXyz, 1);
  dense::DenseMapper mapper(denseK(), dense::DenseParams{});
  std::vector<View> views;
  for (int k = 0; k < 6; ++k) {
    views.push_back(renderView(scene, 3.0 + 0.5 * k, static_cast<uint32_t>(90 + 15 * k)));
    ASSERT_TRUE(mapper.addKeyFrame(input(views.back(), static_cast<uint64_t>(k + 1))).accepted);
  }
  dense::PointPicker picker(0.05);
  picker.setCloud(*mapper.cloud());
  ASSERT_GT(picker.cloudSize(), 10000u);
  std::vector<synth::Box> still;
  for (const auto& b : scene.boxesAt(3.0))
    if (b.instance != SyntheticScene::kWalkingPerson && b.instance != SyntheticScene::kCarriedBox) still.push_back(b);
  auto offSurface = [&](const Eigen::Vector3d& p) {
    double d = std::numeric_limits<double>::infinity();
    for (const auto& b : still) d = std::min(d, dense::distanceToBoxSurface(b, p));
    return d;
  };
  // True surface points: the background render of the first view at pixels
  // spread over the image (walls, floor, furniture), within the map's 4 m.
  const View& v = views.front();
  std::vector<Eigen::Vector3d> truth;
  double click_off = 0, pick_off = 0, worst_pick_off = 0, worst_distance_error = 0;
  for (int y = 30; y < v.truth_depth.rows; y += 60) {
    for (int x = 40; x < v.truth_depth.cols; x += 80) {
      const float z = v.truth_depth.at<float>(y, x);
      if (!(z > 0.5f && z < 3.8f)) continue;
      const Eigen::Vector3d ray((x - kK.cx) / kK.fx, (y - kK.cy) / kK.fy, 1.0);
      const Eigen::Vector3d on_surface = v.T_wc * (ray * z);
      const Eigen::Vector3d clicked = v.T_wc * (ray * z - ray.normalized() * 0.03);
      const dense::Pick p = picker.pick(clicked);
      ASSERT_TRUE(p.snapped) << "pixel " << x << "," << y << " at " << z << " m";
      click_off += offSurface(clicked);
      pick_off += offSurface(p.point);
      worst_pick_off = std::max(worst_pick_off, offSurface(p.point));
      if (!truth.empty())
        worst_distance_error =
            std::max(worst_distance_error, std::abs(p.to_previous_m - (on_surface - truth.back()).norm()));
      truth.push_back(on_surface);
    }
  }
  ASSERT_GE(truth.size(), 20u);
  const double n = static_cast<double>(truth.size());
  std::printf("%zu picks: off the true surface: clicks %.4f m, picks %.4f m mean (worst %.4f); worst error of a "
              "measured distance %.4f m\n",
              truth.size(), click_off / n, pick_off / n, worst_pick_off, worst_distance_error);
  EXPECT_LT(pick_off / n, 0.5 * click_off / n);
  EXPECT_LT(worst_pick_off, 0.03);  // 2 cm voxel centroids, sensor noise up to 3.8 m, edges
  EXPECT_LT(worst_distance_error, 0.04);
}
