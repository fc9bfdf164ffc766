// SPDX-License-Identifier: GPL-3.0-or-later
// YOLOv8-seg through OpenCV DNN on the shared test images and TUM frames,
// depth completion inside masks, class groups, bad models and images, and
// the export-model fix on a graph with the failing pattern.
#include <gtest/gtest.h>

#include <cstdlib>
#include <deque>
#include <filesystem>
#include <fstream>
#include <opencv2/dnn.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <map>
#include <random>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/detection/mask_source.h"
#include "geoyolo_slam/detection/yolo_segmenter.h"
#include "geoyolo_slam/eval/trajectory_eval.h"
#include "geoyolo_slam/io/tum_dataset.h"
#include "geoyolo_slam/synth/sequence.h"
#include "geoyolo_slam/system/frame_pipeline.h"
#include "geoyolo_slam/system/slam_config.h"
#include "geoyolo_slam/system/slam_system.h"
#include "geoyolo_slam/io/depth.h"
#include "test_support.h"

using namespace geoyolo;
namespace fs = std::filesystem;

namespace {
std::string model(int size) { return test::sharedDir() + "/models/yolov8n-seg-" + std::to_string(size) + ".onnx"; }

detection::YoloSegmenter& segmenter640() {
  static detection::YoloSegmenter s({model(640), 640});
  return s;
}

int countClass(const detection::Segmentation& seg, const std::string& name, float min_score) {
  int n = 0;
  for (const auto& i : seg.instances) n += (i.class_name == name && i.score >= min_score) ? 1 : 0;
  return n;
}

// The mask must sit inside its box, fill a plausible part of it, and be centred in it.
void expectMaskFitsBox(const detection::Segmentation& seg, const detection::Instance& inst) {
  const cv::Mat mask = seg.labels == inst.id;
  ASSERT_EQ(cv::countNonZero(mask), static_cast<int>(inst.area));
  const cv::Rect bb = cv::boundingRect(mask);
  EXPECT_EQ((bb & inst.box), bb) << inst.class_name << " mask leaves its box";
  const double fill = inst.area / static_cast<double>(inst.box.area());
  EXPECT_GT(fill, 0.2) << inst.class_name;
  const cv::Moments m = cv::moments(mask, true);
  const cv::Point2d c(m.m10 / m.m00, m.m01 / m.m00);
  EXPECT_LT(std::abs(c.x - (inst.box.x + inst.box.width / 2.0)), 0.25 * inst.box.width) << inst.class_name;
  EXPECT_LT(std::abs(c.y - (inst.box.y + inst.box.height / 2.0)), 0.25 * inst.box.height) << inst.class_name;
}
}  // namespace

TEST(YoloSegmenter, BusImageHasTheBusAndFourPersons) {
  GEOYOLO_REQUIRE_SHARED("models/yolov8n-seg-640.onnx");
  const cv::Mat img = cv::imread(test::sharedDir() + "/images/bus.jpg");
  ASSERT_FALSE(img.empty());
  const detection::Segmentation seg = segmenter640().segment(img);
  EXPECT_EQ(countClass(seg, "bus", 0.8f), 1);
  EXPECT_GE(countClass(seg, "person", 0.25f), 4);
  ASSERT_EQ(seg.labels.size(), img.size());
  for (const auto& inst : seg.instances) {
    if (inst.class_name == "bus" || inst.class_name == "person") expectMaskFitsBox(seg, inst);
    if (inst.class_name == "person") EXPECT_EQ(inst.group, detection::ClassGroup::kPriorDynamic);
  }
  for (size_t i = 1; i < seg.instances.size(); ++i) EXPECT_GE(seg.instances[i - 1].score, seg.instances[i].score);
}

TEST(YoloSegmenter, ZidaneHasTwoPersonsAtBothSizes) {
  GEOYOLO_REQUIRE_SHARED("models/yolov8n-seg-320.onnx");
  const cv::Mat img = cv::imread(test::sharedDir() + "/images/zidane.jpg");
  EXPECT_EQ(countClass(segmenter640().segment(img), "person", 0.5f), 2);
  detection::YoloSegmenter s320({model(320), 320});
  EXPECT_EQ(countClass(s320.segment(img), "person", 0.5f), 2);
}

// The input size comes from the ONNX file itself (the graph's first input,
// 1x3xSxS), so `--model yolov8n-seg-640.onnx` needs no size flag.
TEST(YoloSegmenter, ReadsTheInputSizeFromTheModel) {
  GEOYOLO_REQUIRE_SHARED("models/yolov8n-seg-320.onnx");
  EXPECT_EQ(detection::onnxSquareInputSize(model(320)), 320);
  EXPECT_EQ(detection::onnxSquareInputSize(model(640)), 640);
  detection::SegmenterParams p;
  p.model_path = model(640);
  EXPECT_EQ(detection::YoloSegmenter(p).params().input_size, 640);
  const std::string dir = test::makeTempDir("onnx");
  test::writeText(dir + "/text.onnx", "this is not an onnx file");
  EXPECT_EQ(detection::onnxSquareInputSize(dir + "/text.onnx"), 0);
  EXPECT_EQ(detection::onnxSquareInputSize(dir + "/missing.onnx"), 0);
  // A truncated copy of a real model: no crash, no size.
  std::ifstream in(model(320), std::ios::binary);
  std::string head(64, '\0');
  in.read(&head[0], static_cast<std::streamsize>(head.size()));
  test::writeText(dir + "/truncated.onnx", head);
  EXPECT_EQ(detection::onnxSquareInputSize(dir + "/truncated.onnx"), 0);
  // A hand-made graph input with a symbolic batch and a 1x3x256x256 image.
  auto field = [](int number, const std::string& bytes) {
    std::string out(1, static_cast<char>(number << 3 | 2));
    out += static_cast<char>(bytes.size());  // every length here is below 128
    return out + bytes;
  };
  auto dim = [&](int v) {  // Dimension.dim_value, varint 256 = 0x80 0x02
    std::string varint = v < 128 ? std::string(1, static_cast<char>(v)) : std::string("\x80\x02", 2);
    return field(1, std::string(1, '\x08') + varint);
  };
  const std::string shape = field(1, field(2, "N")) + dim(3) + dim(256) + dim(256);
  const std::string input = field(1, "images") + field(2, field(1, field(2, shape)));
  test::writeText(dir + "/made.onnx", field(7, field(11, input)));
  EXPECT_EQ(detection::onnxSquareInputSize(dir + "/made.onnx"), 256);
  const std::string dynamic = field(1, field(2, "N")) + dim(3) + field(1, field(2, "H")) + field(1, field(2, "W"));
  test::writeText(dir + "/dynamic.onnx", field(7, field(11, field(2, field(1, field(2, dynamic))))));
  EXPECT_EQ(detection::onnxSquareInputSize(dir + "/dynamic.onnx"), 0);
}

TEST(YoloSegmenter, BothSeatedPersonsInTumSittingFrames) {
  GEOYOLO_REQUIRE_SHARED("data/tum_fr3_sitting_xyz_rgb20/rgb");
  int frames = 0, both = 0;
  for (const auto& e : fs::directory_iterator(test::sharedDir() + "/data/tum_fr3_sitting_xyz_rgb20/rgb")) {
    const cv::Mat img = cv::imread(e.path().string());
    ASSERT_FALSE(img.empty());
    ++frames;
    both += countClass(segmenter640().segment(img), "person", 0.25f) >= 2 ? 1 : 0;
  }
  EXPECT_EQ(frames, 20);
  EXPECT_GE(both, 18);
}

TEST(YoloSegmenter, BadModelsAndImagesGiveClearErrors) {
  GEOYOLO_REQUIRE_SHARED("models/yolov8n-seg-320.onnx");
  auto message = [](auto&& fn) {
    try {
      fn();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message([] { detection::YoloSegmenter s({"/nonexistent/model.onnx", 640}); }).find("model file not found"),
            std::string::npos);
  const std::string dir = test::makeTempDir("det");
  test::writeText(dir + "/corrupt.onnx", "this is not an onnx file");
  EXPECT_NE(message([&] { detection::YoloSegmenter s({dir + "/corrupt.onnx", 640}); }).find("cannot load model"),
            std::string::npos);
  // The 320 model asked to run at 640: the size is read from the file, and a
  // size that disagrees names both (it failed in forward() before).
  const std::string wrong = message([] { detection::YoloSegmenter s({model(320), 640}); });
  EXPECT_NE(wrong.find("was exported for a 320x320 input, not 640"), std::string::npos) << wrong;
  EXPECT_NE(message([] { segmenter640().segment(cv::Mat()); }).find("empty image"), std::string::npos);
  EXPECT_NE(message([] { segmenter640().segment(cv::Mat(480, 640, CV_8UC1, cv::Scalar(9))); }).find("BGR8"),
            std::string::npos);
}

TEST(ClassGroups, DefaultsAndYaml) {
  const detection::ClassGroups d;
  EXPECT_EQ(d.groupOf("person"), detection::ClassGroup::kPriorDynamic);
  EXPECT_EQ(d.groupOf("chair"), detection::ClassGroup::kMovable);
  EXPECT_EQ(d.groupOf("tv"), detection::ClassGroup::kStatic);
  const auto y = detection::ClassGroups::fromYaml(test::configPath("classes.yaml"));
  EXPECT_EQ(y.groupOf("dog"), detection::ClassGroup::kPriorDynamic);
  EXPECT_EQ(y.groupOf("laptop"), detection::ClassGroup::kMovable);
  const std::string dir = test::makeTempDir("cls");
  test::writeText(dir + "/bad.yaml", "prior_dynamic: [person, unicorn]\n");
  EXPECT_THROW(detection::ClassGroups::fromYaml(dir + "/bad.yaml"), Error);
  EXPECT_EQ(detection::cocoClassNames().size(), 80u);
}

TEST(DepthCompletion, FillsHolesFromTheSameInstanceWithinTwoCentimetres) {
  // Two instances side by side at different depths (a sloped plane each), 15 %
  // random holes plus a hole stripe along their common border.
  cv::Mat truth(120, 160, CV_32FC1), labels(120, 160, CV_16UC1, cv::Scalar(0));
  for (int r = 0; r < truth.rows; ++r) {
    for (int c = 0; c < truth.cols; ++c) {
      const bool left = c < 80;
      truth.at<float>(r, c) = left ? 1.5f + 0.002f * r : 3.0f + 0.001f * c;
      if (r >= 10 && r < 110 && c >= 10 && c < 150) labels.at<uint16_t>(r, c) = left ? 1 : 2;
    }
  }
  cv::Mat depth = truth.clone();
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(0, 1);
  for (int r = 0; r < depth.rows; ++r) {
    for (int c = 0; c < depth.cols; ++c) {
      if (u(rng) < 0.15f || (c >= 77 && c <= 82)) depth.at<float>(r, c) = 0;
    }
  }
  const cv::Mat before = depth.clone();
  const auto stats = detection::completeDepthInMasks(depth, labels);
  EXPECT_GT(stats.holes_in_masks, 1000u);
  EXPECT_GT(stats.filledFraction(), 0.99);
  double worst = 0;
  for (int r = 0; r < depth.rows; ++r) {
    for (int c = 0; c < depth.cols; ++c) {
      if (labels.at<uint16_t>(r, c) == 0) {
        EXPECT_EQ(depth.at<float>(r, c), before.at<float>(r, c)) << "outside the masks nothing changes";
      } else if (before.at<float>(r, c) == 0 && depth.at<float>(r, c) > 0) {
        worst = std::max(worst, static_cast<double>(std::abs(depth.at<float>(r, c) - truth.at<float>(r, c))));
      }
    }
  }
  EXPECT_LT(worst, 0.02) << "a fill took depth from the other instance";
}

TEST(DepthCompletion, RealTumFrameWithYoloMasks) {
  GEOYOLO_REQUIRE_SHARED("data/tum_single_frame/TUM_depth.png");
  const cv::Mat img = cv::imread(test::sharedDir() + "/data/tum_single_frame/TUM_color.png");
  const cv::Mat raw = cv::imread(test::sharedDir() + "/data/tum_single_frame/TUM_depth.png", cv::IMREAD_UNCHANGED);
  cv::Mat depth = io::decodeDepth(raw, camera::DepthSpec{}, "TUM_depth.png");
  const auto seg = segmenter640().segment(img);
  ASSERT_FALSE(seg.instances.empty());
  const auto stats = detection::completeDepthInMasks(depth, seg.labels);
  std::printf("tum_single_frame: %zu instances, %zu in-mask holes, %.1f %% filled\n", seg.instances.size(),
              stats.holes_in_masks, 100 * stats.filledFraction());
  EXPECT_GT(stats.filledFraction(), 0.5);
}

TEST(DepthCompletion, BonnFramesWithYoloMasksRefillHiddenDepth) {
  // Real Bonn frames with people (after frame 200) and YOLO-320 masks: the
  // real holes inside masks are counted, and 10 % of the valid depths inside
  // the person masks are hidden and must come back close to their values.
  GEOYOLO_REQUIRE_SHARED("data/rgbd_bonn_crowd_300/rgb.txt");
  GEOYOLO_REQUIRE_SHARED("models/yolov8n-seg-320.onnx");
  static detection::YoloSegmenter yolo({model(320), 320});
  const io::TumDatasetReader reader(test::sharedDir() + "/data/rgbd_bonn_crowd_300", io::TumDatasetReader::Options{});
  ASSERT_GT(reader.size(), 290u);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0, 1);
  detection::DepthCompletionStats real;
  std::vector<float> errors;
  size_t hidden = 0;
  for (size_t i = 210; i < 300; i += 20) {
    const io::RgbdFrame f = reader.load(i);
    const auto seg = yolo.segment(f.bgr);
    cv::Mat depth = f.depth_m.clone();
    const auto s = detection::completeDepthInMasks(depth, seg.labels);
    real.holes_in_masks += s.holes_in_masks, real.filled += s.filled;
    cv::Mat persons = cv::Mat::zeros(seg.labels.size(), CV_8U);
    for (const auto& in : seg.instances) {
      if (in.class_name == "person") persons.setTo(255, seg.labels == in.id);
    }
    cv::Mat test = f.depth_m.clone();
    std::vector<std::pair<cv::Point, float>> truth;
    for (int r = 0; r < test.rows; ++r) {
      for (int c = 0; c < test.cols; ++c) {
        if (persons.at<uint8_t>(r, c) && test.at<float>(r, c) > 0 && u(rng) < 0.1f) {
          truth.push_back({{c, r}, test.at<float>(r, c)});
          test.at<float>(r, c) = 0;
        }
      }
    }
    detection::completeDepthInMasks(test, seg.labels);
    hidden += truth.size();
    for (const auto& [p, z] : truth) {
      if (test.at<float>(p) > 0) errors.push_back(std::abs(test.at<float>(p) - z));
    }
  }
  ASSERT_GT(hidden, 5000u) << "people are in these frames";
  std::sort(errors.begin(), errors.end());
  const double refilled = static_cast<double>(errors.size()) / static_cast<double>(hidden);
  const float median = errors[errors.size() / 2], p90 = errors[errors.size() * 9 / 10];
  std::printf("bonn frames 210-290: real in-mask holes %zu, %.1f %% filled; hidden person depths %zu, %.1f %% refilled, "
              "error median %.3f m, p90 %.3f m\n",
              real.holes_in_masks, 100 * real.filledFraction(), hidden, 100 * refilled, median, p90);
  EXPECT_GT(refilled, 0.99);
  EXPECT_LT(median, 0.02);
  EXPECT_LT(p90, 0.03);
  EXPECT_GT(real.filledFraction(), 0.3);
}

TEST(ExportModel, ExpandsTheStrideConstantSoOpenCvRunsIt) {
  const std::string dir = test::makeTempDir("export");
  const std::string cmd = "/usr/bin/python3 " + std::string(GEOYOLO_SCRIPTS_DIR) + "/export_model.py --self-test " + dir;
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const int n = 84;
  cv::Mat a(std::vector<int>{1, 4, 1, n}, CV_32F), b(std::vector<int>{1, 112, 1, n}, CV_32F),
      p(std::vector<int>{1, 32, 16, 16}, CV_32F);
  cv::randu(a, 0, 1), cv::randu(b, 0, 1), cv::randu(p, -1, 1);
  auto run = [&](const std::string& file, std::vector<cv::Mat>& outs) {
    cv::dnn::Net net = cv::dnn::readNetFromONNX(file);
    net.setInput(a, "a");
    net.setInput(b, "b");
    net.setInput(p, "p");
    net.forward(outs, std::vector<cv::String>{"output0", "output1"});
  };
  std::vector<cv::Mat> outs;
  // The plain pattern reproduces OpenCV 4.6's failure...
  EXPECT_THROW(run(dir + "/pattern.onnx", outs), cv::Exception);
  // ...the exported graph runs and computes stride * box.
  ASSERT_NO_THROW(run(dir + "/pattern_fixed.onnx", outs));
  ASSERT_EQ(outs[0].size[1], 116);
  for (int j = 0; j < n; ++j) {
    const float stride = 8.0f * static_cast<float>(j % 3 + 1);
    EXPECT_FLOAT_EQ(outs[0].ptr<float>()[2 * n + j], a.ptr<float>()[2 * n + j] * stride);
  }
}

TEST(MaskSources, OracleReadsTheGeneratorsGroundTruth) {
  const std::string dir = test::makeTempDir("oracle");
  synth::SequenceOptions o;
  o.scenario = "walking_static";
  o.frames = 140;  // the carried box starts moving at 3 s
  o.out_dir = dir;
  synth::generateSequence(o);
  detection::OracleMaskSource oracle(dir);
  const std::string first = dir + "/rgb/" + synth::formatStamp(o.start_stamp) + ".png";
  const detection::Segmentation seg = oracle.masksFor(cv::Mat(), first);
  std::map<uint16_t, detection::Instance> by_id;
  for (const auto& i : seg.instances) by_id[i.id] = i;
  ASSERT_TRUE(by_id.count(synth::SyntheticScene::kSeatedPerson));
  EXPECT_EQ(by_id[synth::SyntheticScene::kSeatedPerson].class_name, "person");
  EXPECT_EQ(by_id[synth::SyntheticScene::kSeatedPerson].group, detection::ClassGroup::kPriorDynamic);
  EXPECT_EQ(static_cast<int>(by_id[synth::SyntheticScene::kSeatedPerson].area),
            cv::countNonZero(seg.labels == synth::SyntheticScene::kSeatedPerson));
  const auto flags0 = oracle.movingFlags(first);
  EXPECT_TRUE(flags0.at(synth::SyntheticScene::kWalkingPerson));
  EXPECT_FALSE(flags0.at(synth::SyntheticScene::kSeatedPerson));
  const std::string later = dir + "/rgb/" + synth::formatStamp(o.start_stamp + 135 / 30.0) + ".png";
  EXPECT_TRUE(oracle.movingFlags(later).at(synth::SyntheticScene::kCarriedBox));
  EXPECT_THROW(oracle.masksFor(cv::Mat(), dir + "/rgb/999.png"), Error);
  EXPECT_THROW(detection::OracleMaskSource("/nonexistent/seq"), Error);
}

TEST(MaskSources, FolderRoundTrip) {
  GEOYOLO_REQUIRE_SHARED("models/yolov8n-seg-640.onnx");
  const cv::Mat img = cv::imread(test::sharedDir() + "/images/zidane.jpg");
  const detection::Segmentation seg = segmenter640().segment(img);
  const std::string dir = test::makeTempDir("maskdir");
  detection::writeSegmentation(dir, "zidane", seg);
  detection::FolderMaskSource folder(dir);
  const detection::Segmentation back = folder.masksFor(img, "/any/where/zidane.jpg");
  EXPECT_EQ(cv::countNonZero(back.labels != seg.labels), 0);
  ASSERT_EQ(back.instances.size(), seg.instances.size());
  for (size_t i = 0; i < seg.instances.size(); ++i) {
    EXPECT_EQ(back.instances[i].class_name, seg.instances[i].class_name);
    EXPECT_EQ(back.instances[i].box, seg.instances[i].box);
    EXPECT_NEAR(back.instances[i].score, seg.instances[i].score, 1e-4);
  }
  EXPECT_THROW(folder.masksFor(img, "missing.png"), Error);
}

TEST(BonnCrowd, TheHardFramesInTheLiveTimingWithYoloMasks) {
  // Regression on real frames: Bonn crowd 300-499 (three people close to
  // the camera from the first frame), the per-frame chain of the live graph
  // (keyframes segmented by YOLO-320, their masks 5 frames late), local
  // mapping inline. Measured: ATE 0.0186 m over 189 of 200 frames (0.0209 m
  // without the motion prior of bonn.yaml). The bound leaves room for the
  // spread of this stretch: a small change anywhere moves it by 10-20 %
  // (0.016 to 0.022 m over mask delays 3-7).
  GEOYOLO_REQUIRE_SHARED("data/rgbd_bonn_crowd_300_499/rgb.txt");
  GEOYOLO_REQUIRE_SHARED("models/yolov8n-seg-320.onnx");
  system::SlamConfig config = system::loadSlamConfig(test::configPath("bonn.yaml"));
  const auto timing = system::MaskTiming::kKeyframesLate;
  system::FramePipeline::configure(config, timing);
  system::SlamSystem slam(config, system::MappingMode::kLockstep);
  system::FramePipeline pipeline(slam, {timing, 30});
  const io::TumDatasetReader reader(test::sharedDir() + "/data/rgbd_bonn_crowd_300_499",
                                    {config.camera.max_association_dt_s, config.camera.depth});
  ASSERT_EQ(reader.size(), 200u);
  detection::SegmenterParams sp;
  sp.model_path = model(320);
  sp.input_size = 320;
  detection::YoloSegmenter yolo(sp);
  const size_t delay = 5;
  std::deque<std::pair<size_t, std::pair<double, detection::Segmentation>>> due;
  size_t index = 0, tracked = 0;
  pipeline.setSegmentRequest([&](double stamp, const cv::Mat& bgr) {
    due.push_back({index + delay, {stamp, yolo.segment(bgr)}});
  });
  for (size_t i = 0; i <= reader.size(); ++i) {
    while (!due.empty() && (due.front().first <= i || i == reader.size())) {
      pipeline.addKeyframeMasks(due.front().second.first, due.front().second.second, nullptr);
      due.pop_front();
    }
    if (i == reader.size()) break;
    io::RgbdFrame f = reader.load(i);
    index = i;
    tracked += pipeline.processFrame(f.bgr, f.depth_m, f.stamp, nullptr).tracked;
  }
  pipeline.flush();
  slam.finish();
  const auto traj = slam.frameTrajectory();
  const auto e = eval::evaluateTrajectory(eval::bonnMarkerToCamera(reader.groundtruth()), traj, {});
  std::printf("Bonn crowd 300-499, keyframe masks %zu frames late: ATE %.4f m over %zu frames, %zu keyframes, "
              "%zu with masks\n", delay, e.ate.rmse, traj.size(), pipeline.stats().keyframes,
              pipeline.stats().masks_applied);
  EXPECT_GE(traj.size(), 170u);
  EXPECT_LT(e.ate.rmse, 0.025);
  EXPECT_EQ(pipeline.stats().masks_unmatched, 0u);
}
