// SPDX-License-Identifier: GPL-3.0-or-later
// Place recognition: the binary-word vocabulary and the keyframe database (issue 17).
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <unordered_set>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/eval/trajectory_eval.h"
#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/io/tum_dataset.h"
#include "geoyolo_slam/mapping/map_file.h"
#include "geoyolo_slam/mapping/map_sync.h"
#include "geoyolo_slam/mapping/mapping_server.h"
#include "geoyolo_slam/place/keyframe_database.h"
#include "geoyolo_slam/place/vocabulary.h"
#include "geoyolo_slam/synth/renderer.h"
#include "geoyolo_slam/synth/sequence.h"
#include "geoyolo_slam/synth/scene.h"
#include "geoyolo_slam/system/slam_config.h"
#include "geoyolo_slam/system/slam_system.h"
#include "test_support.h"

using namespace geoyolo;
namespace fs = std::filesystem;

namespace {

/// Noisy copies of `prototypes` random descriptors: `per_image` rows per
/// image, each a prototype with `flips` random bits flipped. Returns the
/// images and, per row, its prototype.
std::vector<cv::Mat> noisyCopies(int images, int per_image, int prototypes, int flips, uint32_t seed,
                                 std::vector<std::vector<int>>* origin = nullptr) {
  std::mt19937 gen(seed);
  std::vector<std::array<uint8_t, 32>> protos(static_cast<size_t>(prototypes));
  for (auto& p : protos) {
    for (auto& b : p) b = static_cast<uint8_t>(gen());
  }
  std::vector<cv::Mat> out;
  if (origin) origin->clear();
  for (int i = 0; i < images; ++i) {
    cv::Mat m(per_image, 32, CV_8UC1);
    std::vector<int> from;
    for (int r = 0; r < per_image; ++r) {
      const int k = static_cast<int>(gen() % static_cast<uint32_t>(prototypes));
      from.push_back(k);
      std::memcpy(m.ptr(r), protos[static_cast<size_t>(k)].data(), 32);
      for (int f = 0; f < flips; ++f) {
        const uint32_t bit = gen() % 256;
        m.ptr(r)[bit / 8] ^= static_cast<uint8_t>(1u << (bit % 8));
      }
    }
    out.push_back(m);
    if (origin) origin->push_back(from);
  }
  return out;
}

cv::Mat orbOf(const std::string& path, features::OrbExtractor& extractor) {
  const cv::Mat grey = cv::imread(path, cv::IMREAD_GRAYSCALE);
  if (grey.empty()) throw Error("cannot read " + path);
  std::vector<cv::KeyPoint> kps;
  cv::Mat d;
  extractor.extract(grey, kps, d);
  return d;
}

place::VocabularyParams shape(int branching, int levels) {
  place::VocabularyParams p;
  p.branching = branching;
  p.levels = levels;
  return p;
}

std::string scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("geoyolo_place_" + std::to_string(::getpid()));
  fs::create_directories(p);
  return (p / name).string();
}

}  // namespace

TEST(Vocabulary, ClustersNoisyCopiesOfTheSameDescriptorIntoOneWord) {
  // 40 prototypes, each seen with 12 of 256 bits flipped (ORB matches of one
  // corner across views differ by a few tens of bits).
  std::vector<std::vector<int>> origin;
  const auto images = noisyCopies(60, 200, 40, 12, 7, &origin);
  place::VocabularyParams p = shape(8, 3);
  const place::Vocabulary voc = place::Vocabulary::train(images, p);
  EXPECT_GT(voc.size(), 40u);
  EXPECT_LE(voc.size(), 512u);
  // The word each prototype's copies fall into most often, and how often.
  std::vector<std::map<uint32_t, int>> words(40);
  size_t rows = 0;
  for (size_t i = 0; i < images.size(); ++i) {
    for (int r = 0; r < images[i].rows; ++r, ++rows) words[origin[i][r]][voc.wordOf(images[i].ptr(r))]++;
  }
  size_t in_main = 0;
  std::set<uint32_t> main_words;
  for (const auto& w : words) {
    const auto best = std::max_element(w.begin(), w.end(), [](auto& a, auto& b) { return a.second < b.second; });
    in_main += best->second;
    main_words.insert(best->first);
  }
  EXPECT_GT(double(in_main) / rows, 0.9);  // a copy lands in its prototype's word
  EXPECT_EQ(main_words.size(), 40u);       // and no two prototypes share one
}

TEST(Vocabulary, TrainingIsDeterministicForASeed) {
  const auto images = noisyCopies(30, 150, 25, 20, 3);
  place::VocabularyParams p = shape(6, 3);
  const uint64_t a = place::Vocabulary::train(images, p).checksum();
  const uint64_t b = place::Vocabulary::train(images, p).checksum();
  EXPECT_EQ(a, b);
  p.seed = 2;
  EXPECT_NE(place::Vocabulary::train(images, p).checksum(), a);
}

TEST(Vocabulary, ScoreIsOneForTheSameVectorAndSymmetric) {
  const auto images = noisyCopies(20, 300, 60, 10, 11);
  place::VocabularyParams p = shape(8, 3);
  const place::Vocabulary voc = place::Vocabulary::train(images, p);
  place::BowVector a, b, empty;
  voc.transform(images[0], a);
  voc.transform(images[1], b);
  double sum = 0;
  for (const auto& [w, v] : a) sum += v;
  EXPECT_NEAR(sum, 1.0, 1e-9);
  EXPECT_NEAR(place::Vocabulary::score(a, a), 1.0, 1e-9);
  EXPECT_NEAR(place::Vocabulary::score(a, b), place::Vocabulary::score(b, a), 1e-12);
  EXPECT_GT(place::Vocabulary::score(a, b), 0.0);
  EXPECT_LT(place::Vocabulary::score(a, b), 1.0);
  EXPECT_EQ(place::Vocabulary::score(a, empty), 0.0);
  // Features left out (use[i] = 0) do not count.
  std::vector<uint8_t> none(static_cast<size_t>(images[0].rows), 0);
  voc.transform(images[0], b, nullptr, 2, &none);
  EXPECT_TRUE(b.empty());
}

TEST(Vocabulary, SavesAndLoadsAndRefusesABadFile) {
  const auto images = noisyCopies(20, 200, 30, 15, 5);
  place::VocabularyParams p = shape(6, 3);
  const place::Vocabulary voc = place::Vocabulary::train(images, p);
  const std::string path = scratch("voc.bin");
  voc.save(path);
  const place::Vocabulary back = place::Vocabulary::load(path);
  EXPECT_EQ(back.checksum(), voc.checksum());
  EXPECT_EQ(back.size(), voc.size());
  for (int r = 0; r < images[3].rows; ++r) EXPECT_EQ(back.wordOf(images[3].ptr(r)), voc.wordOf(images[3].ptr(r)));

  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto writeAndLoad = [&](const std::string& content) {
    const std::string bad = scratch("bad.bin");
    std::ofstream(bad, std::ios::binary) << content;
    try {
      place::Vocabulary::load(bad);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("loaded");
  };
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x40;
  EXPECT_NE(writeAndLoad(flipped).find("checksum"), std::string::npos) << writeAndLoad(flipped);
  EXPECT_NE(writeAndLoad(bytes.substr(0, bytes.size() - 9)).find("truncated"), std::string::npos);
  EXPECT_NE(writeAndLoad("P5 not a vocabulary").find("not a GeoYOLO vocabulary"), std::string::npos);
  std::string other_version = bytes;
  other_version[8] = 9;
  EXPECT_NE(writeAndLoad(other_version).find("version 9"), std::string::npos);
  EXPECT_THROW(place::Vocabulary::load(scratch("missing.bin")), Error);
  EXPECT_THROW(place::Vocabulary::train({}, p), Error);
  EXPECT_THROW(place::Vocabulary::train({cv::Mat(3, 16, CV_8UC1)}, p), Error);
}

TEST(KeyFrameDatabase, FindsTheNearestViewOfRealFramesAndLeavesOutTheExcluded) {
  // Bonn crowd frames 0-299: a vocabulary from every 10th frame; the
  // database holds every 30th; each query frame (15 frames after a
  // database frame, never trained on) must find that frame first.
  GEOYOLO_REQUIRE_SHARED("data/rgbd_bonn_crowd_300/rgb.txt");
  const std::string dir = test::sharedDir() + "/data/rgbd_bonn_crowd_300";
  std::vector<std::string> rgb;
  for (const auto& e : fs::directory_iterator(dir + "/rgb")) rgb.push_back(e.path().string());
  std::sort(rgb.begin(), rgb.end());
  ASSERT_GE(rgb.size(), 300u);
  features::OrbExtractor extractor;
  std::vector<cv::Mat> training;
  for (size_t i = 0; i < 300; i += 10) training.push_back(orbOf(rgb[i], extractor));
  place::VocabularyParams p = shape(10, 4);
  const place::Vocabulary voc = place::Vocabulary::train(training, p);
  place::KeyFrameDatabase db(voc.size());
  for (size_t i = 0; i < 300; i += 30) {
    place::BowVector bow;
    voc.transform(orbOf(rgb[i], extractor), bow);
    db.add(i, bow);
  }
  EXPECT_EQ(db.size(), 10u);
  int right = 0;
  double best_sum = 0, last_sum = 0;
  for (size_t i = 0; i + 15 < 300; i += 30) {
    place::BowVector q;
    voc.transform(orbOf(rgb[i + 15], extractor), q);
    place::KeyFrameDatabase::Query all;
    all.min_common_ratio = 0;
    const auto c = db.query(q, all);
    ASSERT_EQ(c.size(), 10u);
    best_sum += c.front().score, last_sum += c.back().score;
    // Frame i + 15 lies between database frames i and i + 30.
    right += c.front().id == i || c.front().id == i + 30;
    std::unordered_set<uint64_t> exclude = {c.front().id};
    place::KeyFrameDatabase::Query without;
    without.exclude = &exclude;
    for (const auto& other : db.query(q, without)) EXPECT_NE(other.id, c.front().id);
  }
  std::printf("%zu words; query frames 15 after a database frame: %d of 10 found a neighbour first; "
              "mean score best %.3f, worst %.3f\n", voc.size(), right, best_sum / 10, last_sum / 10);
  EXPECT_GE(right, 8);  // of 10 (measured 9: chance is 2)
  EXPECT_GT(best_sum, 1.5 * last_sum);
  db.erase(0);
  EXPECT_EQ(db.size(), 9u);
  EXPECT_EQ(db.bow(0), nullptr);
  place::BowVector q;
  voc.transform(orbOf(rgb[0], extractor), q);
  for (const auto& c : db.query(q, {})) EXPECT_NE(c.id, 0u);
  place::BowVector beyond = {{static_cast<uint32_t>(voc.size()), 1.0}};
  EXPECT_THROW(db.add(99, beyond), Error);
}

TEST(KeyFrameDatabase, OnlyStaticEvidenceCounts) {
  // A keyframe's features on a moving object, or on a point believed moving,
  // stay out of its place vector.
  features::FeatureSet fs;
  fs.keypoints.resize(4);
  fs.points.resize(4);
  fs.descriptors = cv::Mat::zeros(4, 32, CV_8UC1);
  fs.depth.assign(4, 1.f);
  fs.u_right.assign(4, 0.f);
  fs.instance.assign(4, 0);
  fs.excluded = {0, 1, 0, 0};
  std::vector<map::MapPointPtr> points(4);
  map::KeyFrame kf(1, 1, 0.0, fs, points, Eigen::Isometry3d::Identity());
  auto still = std::make_shared<map::MapPoint>(1, Eigen::Vector3d(0, 0, 1), &kf);
  auto walking = std::make_shared<map::MapPoint>(2, Eigen::Vector3d(0, 0, 1), &kf);
  still->setMovingBelief(0.1, false);
  walking->setMovingBelief(0.9, true);
  kf.setMapPoint(2, walking);
  kf.setMapPoint(3, still);
  EXPECT_EQ(place::staticFeatures(kf), (std::vector<uint8_t>{1, 0, 0, 1}));
}

namespace {

/// Frames of a synthetic scenario rendered with the sensor model (in parallel),
/// by index; the stamps are index / 30 s.
struct RenderedFrames {
  std::map<int, std::pair<cv::Mat, cv::Mat>> frames;  ///< index -> (bgr, depth in metres)
  std::map<int, Eigen::Isometry3d> truth;             ///< index -> T_wc
};

RenderedFrames renderFrames(synth::SceneContent content, synth::CameraMotion motion, const std::vector<int>& indices) {
  const synth::SyntheticScene scene(content, motion, 1);
  const camera::Intrinsics K;  // config/synthetic.yaml holds the same
  std::vector<cv::Mat> bgr(indices.size()), depth(indices.size());
  cv::parallel_for_(cv::Range(0, static_cast<int>(indices.size())), [&](const cv::Range& r) {
    for (int k = r.start; k < r.end; ++k) {
      const double t = indices[static_cast<size_t>(k)] / 30.0;
      const synth::RenderedView v = synth::renderView(scene.boxesAt(t), scene.cameraPose(t), K);
      synth::applySensorModel(v, {}, 1, static_cast<uint32_t>(indices[static_cast<size_t>(k)]),
                              bgr[static_cast<size_t>(k)], depth[static_cast<size_t>(k)]);
    }
  });
  RenderedFrames out;
  for (size_t k = 0; k < indices.size(); ++k) {
    out.frames[indices[k]] = {bgr[k], depth[k]};
    out.truth[indices[k]] = scene.cameraPose(indices[k] / 30.0);
  }
  return out;
}

/// sitting_loop, frames 0-449 (a turn and 30 frames), rendered once for the tests below.
const RenderedFrames& sittingLoop() {
  static const RenderedFrames frames = [] {
    std::vector<int> indices;
    for (int i = 0; i < 450; ++i) indices.push_back(i);
    return renderFrames(synth::SceneContent::kSitting, synth::CameraMotion::kLoop, indices);
  }();
  return frames;
}

/// The built vocabulary, or "" (the test is then skipped, or fails in CI).
#define GEOYOLO_REQUIRE_VOCABULARY(path)                                              \
  do {                                                                                \
    if ((path).empty()) {                                                             \
      if (std::getenv("GEOYOLO_REQUIRE_SHARED")) FAIL() << "no built vocabulary";     \
      GTEST_SKIP() << "this build trained no vocabulary (no ../shared/data)";         \
    }                                                                                 \
  } while (0)
std::string builtVocabulary() {
  const std::string built = system::builtVocabularyPath();
  return !built.empty() && fs::exists(built) ? built : "";
}

}  // namespace

TEST(LoopDetection, FindsTheRevisitAfterATurnAndNoLoopBeforeIt) {
  const std::string built = builtVocabulary();
  GEOYOLO_REQUIRE_VOCABULARY(built);
  const RenderedFrames& r = sittingLoop();
  // split: local mapping on its own replica (the local_mapping node's
  // MappingServer), where the split graph detects loops.
  auto run = [&](int frames, bool split) {
    system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
    config.vocabulary = built;
    config.loop.enabled = true;
    config.loop.correct = false;
    system::SlamSystem slam(config, split ? system::MappingMode::kRemote : system::MappingMode::kLockstep);
    std::unique_ptr<mapping::MappingServer> server;
    if (split) {
      server = std::make_unique<mapping::MappingServer>(slam.camera(), config.orb, config.mapping);
      server->enableLoopDetection(std::make_shared<const place::Vocabulary>(place::Vocabulary::load(built)),
                                  config.loop);
      slam.setRemoteMapping([&](const mapping::KeyFramePacket& p) { slam.applyMapUpdate(server->process(p)); }, true);
    }
    for (int i = 0; i < frames; ++i) {
      const auto& [bgr, depth] = r.frames.at(i);
      slam.processFrame(bgr, depth, 1700000000.0 + i / 30.0);
    }
    slam.finish();
    return split ? server->takeLoops() : slam.loops();
  };
  // A turn is 420 frames: up to frame 299 (257 degrees) no view has seen
  // its place before, beyond frame 360 the first frames' place comes back.
  const auto before = run(300, false);
  EXPECT_EQ(before.size(), 0u) << "a loop where the camera has not come back";
  const auto lockstep = run(450, false), split = run(450, true);
  ASSERT_GE(lockstep.size(), 1u) << "no loop in the 90 frames that look at the start again";
  ASSERT_GE(split.size(), 1u) << "the split graph's local mapping found no loop";
  std::vector<mapping::LoopEvent> loops = lockstep;
  loops.insert(loops.end(), split.begin(), split.end());
  for (const auto& l : loops) {
    const int a = static_cast<int>(std::lround((l.keyframe_stamp - 1700000000.0) * 30));
    const int b = static_cast<int>(std::lround((l.candidate_stamp - 1700000000.0) * 30));
    const Eigen::Isometry3d Ta = r.truth.at(a), Tb = r.truth.at(b);
    const double axes_deg = std::acos(std::clamp(Ta.rotation().col(2).dot(Tb.rotation().col(2)), -1.0, 1.0)) * 180 / M_PI;
    const double apart = (Ta.translation() - Tb.translation()).norm();
    std::printf("loop: frame %d sees frame %d (truth: %.2f m apart, axes %.0f degrees apart), %d inliers, "
                "correction %.3f m\n", a, b, apart, axes_deg, l.inliers, l.correctionMetres());
    // A true revisit: the two views overlap (62 degrees wide) from nearby.
    EXPECT_GE(a, 360);
    EXPECT_LT(axes_deg, 40.0);
    EXPECT_LT(apart, 0.5);
    EXPECT_GE(l.inliers, mapping::LoopParams().min_projected);
  }
}

TEST(Relocalization, TheKeyFrameDatabaseFindsAPlaceLeftLongAgo) {
  // The loop camera turns once in 420 frames. Tracked over frames 0-149
  // (0-129 degrees, about 10 keyframes), then nothing for 270 frames (no
  // colour, no depth), then back at 0 degrees: only the keyframes of the
  // first 60 frames see that place (the view is 62 degrees wide).
  // Relocalization tries the 3 newest keyframes here (20 by default: a map
  // this small would have them all), made at frames 73, 96 and 129 (63-111
  // degrees); only the keyframe database finds the older ones.
  const std::string built = builtVocabulary();
  GEOYOLO_REQUIRE_VOCABULARY(built);
  const RenderedFrames& r = sittingLoop();
  auto seen = [](int i) { return i < 150 || i >= 420; };
  const cv::Mat blank_bgr(480, 640, CV_8UC3, cv::Scalar::all(0)), blank_depth(480, 640, CV_32F, cv::Scalar(0));

  struct Outcome {
    size_t relocalizations = 0, from_database = 0, restarts = 0, keyframes = 0;
    int first_tracked_after_gap = -1;
    double max_error_after_gap = 0;  ///< m, against the truth relative to frame 0
  };
  auto run = [&](bool with_vocabulary) {
    system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
    config.vocabulary = with_vocabulary ? built : "";
    config.tracking.relocalization_candidates = 3;
    config.loop.enabled = false;  // relocalization alone
    system::SlamSystem slam(config, system::MappingMode::kLockstep);
    Outcome o;
    const Eigen::Isometry3d T_0w = r.truth.at(0).inverse();
    for (int i = 0; i < 450; ++i) {
      const auto it = r.frames.find(i);
      const bool blank = !seen(i);
      const auto res = slam.processFrame(blank ? blank_bgr : it->second.first, blank ? blank_depth : it->second.second,
                                         1700000000.0 + i / 30.0);
      if (i >= 420 && res.tracked) {
        if (o.first_tracked_after_gap < 0) o.first_tracked_after_gap = i;
        const double e = (res.T_wc.translation() - (T_0w * r.truth.at(i)).translation()).norm();
        o.max_error_after_gap = std::max(o.max_error_after_gap, e);
      }
    }
    o.relocalizations = slam.tracker().relocalizations();
    o.from_database = slam.tracker().databaseRelocalizations();
    o.restarts = slam.tracker().restarts();
    o.keyframes = slam.map().numActiveKeyFrames();
    return o;
  };
  const Outcome with = run(true), without = run(false);
  std::printf("after 270 blank frames: with the database %zu relocalizations (%zu found by it), first tracked frame "
              "%d, max error %.3f m, %zu new maps; without %zu relocalizations, first tracked %d, max error %.3f m, "
              "%zu new maps; %zu / %zu keyframes\n",
              with.relocalizations, with.from_database, with.first_tracked_after_gap, with.max_error_after_gap,
              with.restarts, without.relocalizations, without.first_tracked_after_gap, without.max_error_after_gap,
              without.restarts, with.keyframes, without.keyframes);
  EXPECT_GE(with.from_database, 1u);
  EXPECT_EQ(with.restarts, 0u);
  EXPECT_GE(with.first_tracked_after_gap, 420);
  EXPECT_LE(with.first_tracked_after_gap, 422);
  EXPECT_LT(with.max_error_after_gap, 0.05);
  // The recent keyframes alone do not see that place: no relocalization, a
  // new map placed where the camera was last seen, half a metre and 130
  // degrees away.
  EXPECT_EQ(without.from_database, 0u);
  EXPECT_TRUE(without.restarts >= 1 || without.first_tracked_after_gap < 0 || without.max_error_after_gap > 0.2);
}

namespace {

/// Runs sitting_loop frames [first, last] through `slam` (stamps index / 30 s
/// after 1700000000); returns the position of each tracked frame.
std::map<int, Eigen::Vector3d> feedLoop(system::SlamSystem& slam, int first, int last) {
  const RenderedFrames& r = sittingLoop();
  std::map<int, Eigen::Vector3d> position;
  for (int i = first; i <= last; ++i) {
    const auto& [bgr, depth] = r.frames.at(i);
    const auto res = slam.processFrame(bgr, depth, 1700000000.0 + i / 30.0);
    if (res.tracked) position[i] = res.T_wc.translation();
  }
  slam.finish();
  return position;
}

/// Per frame, the distance from the truth relative to frame 0 (the first
/// run's map frame), or from `other`'s positions where it has the frame.
std::map<int, double> errorsOf(const std::map<int, Eigen::Vector3d>& positions,
                               const std::map<int, Eigen::Vector3d>* other = nullptr) {
  const RenderedFrames& r = sittingLoop();
  const Eigen::Isometry3d T_0w = r.truth.at(0).inverse();
  std::map<int, double> error;
  for (const auto& [i, p] : positions) {
    if (!other) error[i] = (p - (T_0w * r.truth.at(i)).translation()).norm();
    else if (other->count(i)) error[i] = (p - other->at(i)).norm();
  }
  return error;
}

system::SlamConfig loopConfig(const std::string& vocabulary) {
  system::SlamConfig config = system::loadSlamConfig(test::configPath("synthetic.yaml"));
  config.vocabulary = vocabulary;
  return config;
}

double median(const std::map<int, double>& e) {
  std::vector<double> v;
  for (const auto& [i, x] : e) v.push_back(x);
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

double worst(const std::map<int, double>& e) {
  double w = 0;
  for (const auto& [i, v] : e) w = std::max(w, v);
  return w;
}

}  // namespace

TEST(SavedMap, ASecondRunRelocalizesInItAndGoesOnInTheSameFrame) {
  const std::string built = builtVocabulary();
  GEOYOLO_REQUIRE_VOCABULARY(built);
  const std::string path = scratch("half_turn.gymap");
  // The first run maps half a turn (frames 0-209, 0-180 degrees) and saves.
  system::SlamSystem first(loopConfig(built), system::MappingMode::kLockstep);
  const auto first_error = errorsOf(feedLoop(first, 0, 209));
  ASSERT_GT(first_error.size(), 200u);
  std::map<int, Eigen::Vector3d> first_positions;  // final: after local BA, as the map was saved
  for (const auto& p : first.frameTrajectory())
    first_positions[static_cast<int>(std::lround((p.stamp - 1700000000.0) * 30))] = p.pose.translation();
  const size_t bytes = first.saveMap(path);
  EXPECT_EQ(bytes, fs::file_size(path));
  const size_t saved_keyframes = first.map().numActiveKeyFrames(), saved_points = first.map().mapPoints().size();

  // What the file holds is the map: rebuilt from it, it equals the first
  // run's, keyframe by keyframe and point by point (poses, associations,
  // covisibility, spanning tree, descriptors, counters, beliefs).
  {
    const mapping::MapFile file = mapping::loadMapFile(path);
    EXPECT_EQ(file.snapshot.keyframes.size(), first.map().allKeyFrames().size());
    map::Map rebuilt;
    std::lock_guard<std::mutex> a(first.map().mutex()), b(rebuilt.mutex());
    mapping::loadMapSnapshot(file.snapshot, rebuilt, first.camera());
    EXPECT_EQ(mapping::replicaDifference(first.map(), rebuilt, file.snapshot.newestKeyFrame()), "");
  }

  // Localization only, from frame 40 (a place the first run saw at its
  // start): relocalized at once, in the first run's frame, nothing added.
  system::SlamSystem localize(loopConfig(built), system::MappingMode::kLockstep);
  const auto loaded = localize.loadMap(path, true);
  EXPECT_EQ(loaded.keyframes, saved_keyframes);
  EXPECT_EQ(loaded.points, saved_points);
  const auto localized = errorsOf(feedLoop(localize, 40, 160));
  ASSERT_FALSE(localized.empty());
  std::printf("saved map: %zu keyframes, %zu points, %zu bytes; localization only: frames 40-160, first tracked %d, "
              "%zu tracked, max error %.3f m (the first run: %.3f m)\n",
              saved_keyframes, saved_points, bytes, localized.begin()->first, localized.size(), worst(localized),
              worst(first_error));
  EXPECT_LE(localized.begin()->first, 41);
  EXPECT_GE(localized.size(), 115u);
  EXPECT_LT(worst(localized), 0.03);
  EXPECT_EQ(localize.map().numActiveKeyFrames(), saved_keyframes);
  EXPECT_EQ(localize.map().mapPoints().size(), saved_points);

  // Mapping on into it, from frame 180 to 299 (100 degrees beyond where it
  // ended): keyframes are added with new ids, and the poses go on from the
  // first run's (its drift included: 4-6 cm by then on this loop).
  system::SlamSystem extend(loopConfig(built), system::MappingMode::kLockstep);
  extend.loadMap(path, false);
  const auto extended_positions = feedLoop(extend, 180, 299);
  const auto extended = errorsOf(extended_positions);
  const auto from_first = errorsOf(extended_positions, &first_positions);  // frames 180-209
  ASSERT_FALSE(extended.empty());
  ASSERT_GE(from_first.size(), 25u);
  std::printf("mapping on: frames 180-299, first tracked %d, %zu tracked, max error %.3f m, over 180-209 %.4f m "
              "(median) and %.4f m (max) from the first run's poses, keyframes %zu -> %zu\n",
              extended.begin()->first, extended.size(), worst(extended), median(from_first), worst(from_first),
              saved_keyframes,
              extend.map().numActiveKeyFrames());
  EXPECT_LE(extended.begin()->first, 181);
  EXPECT_GE(extended.size(), 115u);
  EXPECT_LT(median(from_first), 0.008);  // measured 0.0066 (0.0030 with Ceres' function tolerance 1e-6)
  // The worst is the first run's own jitter between two keyframes: 0.042 m
  // at frame 195, where its online error is 0.037 m against 0.02 around it
  // (with the tolerance 1e-6: 0.018 m at frame 196, but the first run's
  // worst error 0.058 m against 0.042 now, the extension's 0.071 against 0.050).
  EXPECT_LT(worst(from_first), 0.05);
  EXPECT_LT(worst(extended), worst(first_error) + 0.03);
  EXPECT_GT(extend.map().numActiveKeyFrames(), saved_keyframes + 3);
  std::set<uint64_t> ids;
  for (const auto& kf : extend.map().allKeyFrames()) EXPECT_TRUE(ids.insert(kf->id()).second) << "keyframe id " << kf->id() << " twice";

  // The split graph: tracking loads the file into its replica, local mapping
  // loads tracking's snapshot (as the local_mapping node does when the first
  // keyframe does not follow its own), and the replicas stay equal.
  system::SlamSystem split(loopConfig(built), system::MappingMode::kRemote);
  const system::SlamConfig config = loopConfig(built);
  mapping::MappingServer server(split.camera(), config.orb, config.mapping);
  split.setRemoteMapping([&](const mapping::KeyFramePacket& p) { split.applyMapUpdate(server.process(p)); }, true);
  split.loadMap(path, false);
  server.load(split.mapSnapshot());
  const auto split_error = errorsOf(feedLoop(split, 180, 299));
  std::printf("split mapping on: %zu tracked, max error %.3f m, keyframes %zu\n", split_error.size(), worst(split_error),
              split.map().numActiveKeyFrames());
  EXPECT_GE(split_error.size(), 115u);
  EXPECT_LT(worst(split_error), worst(first_error) + 0.03);
  EXPECT_GT(split.map().numActiveKeyFrames(), saved_keyframes + 3);
  {
    std::lock_guard<std::mutex> a(split.map().mutex()), b(server.map().mutex());
    EXPECT_EQ(mapping::replicaDifference(split.map(), server.map(), split.lastKeyFrameAnswered(), false), "");
  }
}

TEST(SavedMap, RefusesACorruptTruncatedForeignOrMismatchedFile) {
  const std::string built = builtVocabulary();
  GEOYOLO_REQUIRE_VOCABULARY(built);
  const std::string path = scratch("short.gymap");
  {
    system::SlamSystem slam(loopConfig(built), system::MappingMode::kLockstep);
    EXPECT_THROW(slam.saveMap(path), Error) << "nothing to save before the first frame";
    feedLoop(slam, 0, 30);
    slam.saveMap(path);
  }
  const std::string good = test::readText(path);
  ASSERT_GT(good.size(), 1000u);
  auto expectRefused = [&](const std::string& bytes, const std::string& why, const std::string& what) {
    const std::string bad = scratch("bad.gymap");
    test::writeText(bad, bytes);
    system::SlamSystem slam(loopConfig(built), system::MappingMode::kLockstep);
    try {
      slam.loadMap(bad, false);
      ADD_FAILURE() << what << ": loaded";
    } catch (const Error& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(bad), std::string::npos) << what << ": " << msg;
      EXPECT_NE(msg.find(why), std::string::npos) << what << ": " << msg;
    }
    EXPECT_TRUE(slam.map().allKeyFrames().empty()) << what << ": the map was touched";
  };
  std::string flipped = good;
  flipped[flipped.size() / 2] = static_cast<char>(flipped[flipped.size() / 2] ^ 0x10);
  expectRefused(flipped, "checksum mismatch", "one bit flipped");
  expectRefused(good.substr(0, good.size() - 100), "truncated", "truncated");
  expectRefused(good + "x", "trailing", "a byte appended");
  expectRefused("GYVOCAB\n" + good.substr(8), "not a GeoYOLO map file", "a vocabulary's magic");
  std::string version = good;
  version[8] = 9;
  expectRefused(version, "version 9", "another format version");
  expectRefused("", "not a GeoYOLO map file", "empty");

  // Another camera: the saved features would not fit this run's.
  system::SlamConfig other = loopConfig(built);
  other.camera.fx += 5;
  system::SlamSystem slam(other, system::MappingMode::kLockstep);
  try {
    slam.loadMap(path, false);
    ADD_FAILURE() << "a map from another camera loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("another camera"), std::string::npos) << e.what();
  }
  EXPECT_THROW(slam.loadMap(scratch("no_such.gymap"), false), Error);
  // Without a vocabulary it loads, and says so.
  system::SlamSystem plain(loopConfig(""), system::MappingMode::kLockstep);
  EXPECT_NE(plain.loadMap(path, true).note.find("no vocabulary"), std::string::npos);
  // Only into a system that has not started.
  system::SlamSystem started(loopConfig(built), system::MappingMode::kLockstep);
  feedLoop(started, 0, 5);
  EXPECT_THROW(started.loadMap(path, false), Error);
}

TEST(LoopCorrection, ClosingTheTurnLowersTheTrajectoryError) {
  // sitting_loop, frames 0-449: the revisit of the start is seen from frame
  // ~400 on. The same run with and without the correction; ATE of every
  // frame (SE(3) alignment) against the truth.
  const std::string built = builtVocabulary();
  GEOYOLO_REQUIRE_VOCABULARY(built);
  const RenderedFrames& r = sittingLoop();
  io::Trajectory truth;
  for (const auto& [i, T] : r.truth) truth.push_back({1700000000.0 + i / 30.0, T});
  int global_ba_iterations = -1;
  auto run = [&](bool correct, bool global_ba, size_t& loops) {
    system::SlamConfig config = loopConfig(built);
    config.loop.correct = correct;
    config.loop.global_ba = global_ba;
    system::SlamSystem slam(config, system::MappingMode::kLockstep);
    feedLoop(slam, 0, 449);
    loops = slam.loops().size();
    if (global_ba && !slam.loopCorrections().empty()) global_ba_iterations = slam.loopCorrections().front().global_ba_iterations;
    return eval::evaluateTrajectory(truth, slam.frameTrajectory(), {}).ate.rmse;
  };
  size_t loops_on = 0, loops_off = 0, loops_gba = 0;
  const double on = run(true, false, loops_on), off = run(false, false, loops_off);
  const double gba = run(true, true, loops_gba);
  std::printf("sitting_loop 450 frames: ATE %.4f m with the loop corrected (%zu loops), %.4f m without (%zu loops), "
              "%.4f m corrected and then a global BA (%d iterations)\n",
              on, loops_on, off, loops_off, gba, global_ba_iterations);
  ASSERT_GE(loops_on, 1u);
  // Measured 0.0135 against 0.0199 m (session 27, frames held in the pass at
  // the end; 0.0143 against 0.0200 with session 26's inlier-share guard);
  // before that pass, 0.0142 against 0.0208 (session 17: 0.0159 against 0.0313).
  EXPECT_LT(on, 0.75 * off);
  ASSERT_GE(loops_gba, 1u);
  EXPECT_GT(global_ba_iterations, 0);
  EXPECT_LT(gba, on);  // measured 0.0118

  // The split graph: local mapping corrects its replica, and the map update
  // carries the correction to tracking's; the replicas stay equal.
  system::SlamConfig config = loopConfig(built);
  config.loop.global_ba = true;  // its poses and points go out in the loop's whole-map update too
  config.loop.global_ba_thread = false;  // lockstep: in local mapping's thread, before the answer
  system::SlamSystem split(config, system::MappingMode::kRemote);
  mapping::MappingServer server(split.camera(), config.orb, config.mapping);
  server.enableLoopDetection(std::make_shared<const place::Vocabulary>(place::Vocabulary::load(built)), config.loop);
  size_t whole_map_updates = 0, loop_update_keyframes = 0, loop_update_points = 0, active_then = 0;
  split.setRemoteMapping(
      [&](const mapping::KeyFramePacket& p) {
        const mapping::MapUpdatePacket u = server.process(p);
        if (u.whole_map) {
          ++whole_map_updates;
          loop_update_keyframes = u.keyframes.size();
          loop_update_points = u.points.size();
          std::lock_guard<std::mutex> lock(server.map().mutex());
          active_then = server.map().numActiveKeyFrames();
        }
        split.applyMapUpdate(u);
      },
      true);
  feedLoop(split, 0, 449);
  const double split_ate = eval::evaluateTrajectory(truth, split.frameTrajectory(), {}).ate.rmse;
  std::printf("split graph: ATE %.4f m, %zu loops corrected; the loop's update: %zu keyframes (%zu active), %zu points\n",
              split_ate, server.corrections().size(), loop_update_keyframes, active_then, loop_update_points);
  ASSERT_GE(server.corrections().size(), 1u);
  EXPECT_EQ(whole_map_updates, server.corrections().size());
  EXPECT_EQ(loop_update_keyframes, active_then) << "the loop's update carries every keyframe";
  EXPECT_TRUE(server.corrections().front().applied);
  EXPECT_LT(split_ate, 0.7 * off);
  {
    std::lock_guard<std::mutex> a(split.map().mutex()), b(server.map().mutex());
    EXPECT_EQ(mapping::replicaDifference(split.map(), server.map(), split.lastKeyFrameAnswered(), false), "");
  }
}

TEST(LoopDetection, TheSamePersonInFrontOfEveryWallMakesNoLoop) {
  // companion_loop: a person walks 0.8 m ahead of the loop camera, so every
  // view has the same person in front of another wall. Frames 0-299 (257
  // degrees of the turn) never come back to a place. The runner as a user
  // runs it (ground-truth masks, keyframe timing): the person is left out
  // of the keyframe database, so what the database proposes across walls
  // is refused by verification, and no loop is accepted.
  const std::string built = builtVocabulary();
  GEOYOLO_REQUIRE_VOCABULARY(built);
  synth::SequenceOptions o;
  o.scenario = "companion_loop";
  o.frames = 300;
  o.out_dir = test::makeTempDir("companion") + "/seq";
  synth::generateSequence(o);
  const std::string out = o.out_dir + "_run";
  const std::string cmd = std::string(GEOYOLO_BIN_DIR) + "/geoyolo_run " + o.out_dir + " --config " +
                          test::configPath("synthetic.yaml") + " --out " + out + " --quiet > " + out + ".log 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << test::readText(out + ".log");
  const std::string json = test::readText(out + "/run.json");
  ASSERT_FALSE(json.empty());
  EXPECT_NE(json.find("\"loops\": []"), std::string::npos) << "a loop was accepted: " << json;
  // The database did propose keyframes of other walls, consistently over
  // keyframes: verification is what refused them.
  size_t consistent = 0, verified = 0;
  std::istringstream csv(test::readText(out + "/loop_candidates.csv"));
  for (std::string line; std::getline(csv, line);) {
    consistent += line.find(",consistent") != std::string::npos;
    verified += line.find(",verified") != std::string::npos;
  }
  std::printf("companion_loop 300 frames: %zu consistent candidates refused, %zu verified\n", consistent, verified);
  EXPECT_GT(consistent, 10u);
  EXPECT_EQ(verified, 0u);
}
