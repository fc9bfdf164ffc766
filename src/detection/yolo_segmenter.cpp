// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/detection/yolo_segmenter.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::detection {

namespace {
constexpr int kClasses = 80, kCoefficients = 32, kRows = 4 + kClasses + kCoefficients;
double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

YoloSegmenter::YoloSegmenter(const SegmenterParams& params, const ClassGroups& groups)
    : params_(params), groups_(groups) {
  if (!std::filesystem::is_regular_file(params_.model_path)) throw Error("model file not found: " + params_.model_path);
  try {
    net_ = cv::dnn::readNetFromONNX(params_.model_path);
  } catch (const cv::Exception& e) {
    throw Error("cannot load model " + params_.model_path + " (not a YOLOv8-seg ONNX export loadable by OpenCV " +
                CV_VERSION + "; export with opset=12, simplify=True, dynamic=False): " + e.err);
  }
  if (net_.empty()) throw Error("cannot load model " + params_.model_path);
  // The size the model was exported for, from the file: a size given that
  // disagrees is an error naming both (it had failed in forward() with "does
  // not take a 320x320 input" until the user found the right flag).
  const int exported = onnxSquareInputSize(params_.model_path);
  if (params_.input_size == 0) {
    if (exported == 0) {
      throw Error("model " + params_.model_path +
                  " has no fixed square N x 3 x S x S input to read the size from: give the input size");
    }
    params_.input_size = exported;
  } else if (exported != 0 && exported != params_.input_size) {
    throw Error("model " + params_.model_path + " was exported for a " + std::to_string(exported) + "x" +
                std::to_string(exported) + " input, not " + std::to_string(params_.input_size) +
                " (leave the size out: it is read from the model)");
  }
  const int s = params_.input_size;
  if (s <= 0 || s % 32 != 0) throw Error("segmenter input_size must be a positive multiple of 32, got " + std::to_string(s));
  net_.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net_.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  // A dry run checks the output shapes against the configured input size.
  anchors_ = (s / 8) * (s / 8) + (s / 16) * (s / 16) + (s / 32) * (s / 32);
  proto_size_ = s / 4;
  cv::Mat blob = cv::dnn::blobFromImage(cv::Mat(s, s, CV_8UC3, cv::Scalar(114, 114, 114)), 1.0 / 255.0,
                                        cv::Size(s, s), cv::Scalar(), true, false);
  cv::Mat out0, out1;
  {
    // OpenCV logs its own errors on a bad model; ours below says it in one line.
    const auto level = cv::utils::logging::getLogLevel();
    cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
    try {
      forward(blob, out0, out1);
    } catch (...) {
      cv::utils::logging::setLogLevel(level);
      throw;
    }
    cv::utils::logging::setLogLevel(level);
  }
  if (out0.dims != 3 || out0.size[1] != kRows || out0.size[2] != anchors_) {
    throw Error("model " + params_.model_path + ": output0 should be 1x116x" + std::to_string(anchors_) +
                " for input " + std::to_string(s) + " (YOLOv8-seg, 80 classes); check the model and input_size");
  }
  if (out1.dims != 4 || out1.size[1] != kCoefficients || out1.size[2] != proto_size_ || out1.size[3] != proto_size_) {
    throw Error("model " + params_.model_path + ": output1 should be 1x32x" + std::to_string(proto_size_) + "x" +
                std::to_string(proto_size_));
  }
}

void YoloSegmenter::forward(const cv::Mat& blob, cv::Mat& out0, cv::Mat& out1) {
  std::vector<cv::Mat> outs;
  try {
    net_.setInput(blob);
    net_.forward(outs, std::vector<cv::String>{"output0", "output1"});
  } catch (const cv::Exception& e) {
    const std::string what = e.what();
    if (what.find("computeShapeByReshapeMask") != std::string::npos) {
      throw Error("model " + params_.model_path + " does not take a " + std::to_string(params_.input_size) + "x" +
                  std::to_string(params_.input_size) + " input (set input_size to the size it was exported for)");
    }
    if (what.find("shape_utils") != std::string::npos && what.find("start <= (int)shape.size()") != std::string::npos) {
      throw Error("model " + params_.model_path +
                  " fails in OpenCV DNN forward(): the box-decode stride constant is not broadcast by OpenCV " +
                  CV_VERSION + "; run `scripts/geoyolo export-model in.onnx out.onnx` to fix the export");
    }
    throw Error("model " + params_.model_path + " fails in forward(): " + e.err +
                " (expected outputs 'output0' and 'output1' of a YOLOv8-seg export)");
  }
  if (outs.size() != 2) throw Error("model " + params_.model_path + " does not have the outputs output0 and output1");
  out0 = outs[0];
  out1 = outs[1];
}

Segmentation YoloSegmenter::segment(const cv::Mat& bgr, SegmenterTimings* timings) {
  if (bgr.empty()) throw Error("segmenter: empty image");
  if (bgr.type() != CV_8UC3) throw Error("segmenter: expected a BGR8 colour image, got " + std::to_string(bgr.channels()) + " channel(s)");
  const int s = params_.input_size;
  auto t0 = std::chrono::steady_clock::now();
  // Letterbox: keep the aspect ratio, centre, pad with grey 114.
  const double r = std::min(static_cast<double>(s) / bgr.cols, static_cast<double>(s) / bgr.rows);
  const int nw = static_cast<int>(std::round(bgr.cols * r)), nh = static_cast<int>(std::round(bgr.rows * r));
  const int left = (s - nw) / 2, top = (s - nh) / 2;
  cv::Mat canvas(s, s, CV_8UC3, cv::Scalar(114, 114, 114));
  cv::resize(bgr, canvas(cv::Rect(left, top, nw, nh)), cv::Size(nw, nh), 0, 0, cv::INTER_LINEAR);
  const cv::Mat blob = cv::dnn::blobFromImage(canvas, 1.0 / 255.0, cv::Size(s, s), cv::Scalar(), true, false);
  if (timings) timings->preprocess = msSince(t0);

  t0 = std::chrono::steady_clock::now();
  cv::Mat out0, out1;
  forward(blob, out0, out1);
  if (timings) timings->inference = msSince(t0);

  t0 = std::chrono::steady_clock::now();
  const cv::Mat pred(kRows, anchors_, CV_32F, out0.ptr<float>());  // rows: cx cy w h, 80 scores, 32 coefficients
  std::vector<cv::Rect> boxes, shifted;
  std::vector<float> scores;
  std::vector<int> classes, anchor_of;
  for (int a = 0; a < anchors_; ++a) {
    int best = 0;
    float best_score = 0;
    for (int c = 0; c < kClasses; ++c) {
      const float v = pred.at<float>(4 + c, a);
      if (v > best_score) best_score = v, best = c;
    }
    if (best_score < params_.confidence) continue;
    const float cx = pred.at<float>(0, a), cy = pred.at<float>(1, a), w = pred.at<float>(2, a), h = pred.at<float>(3, a);
    const int x0 = static_cast<int>(std::round((cx - w / 2 - left) / r)), y0 = static_cast<int>(std::round((cy - h / 2 - top) / r));
    const int x1 = static_cast<int>(std::round((cx + w / 2 - left) / r)), y1 = static_cast<int>(std::round((cy + h / 2 - top) / r));
    const cv::Rect box = cv::Rect(cv::Point(x0, y0), cv::Point(x1, y1)) & cv::Rect(0, 0, bgr.cols, bgr.rows);
    if (box.area() <= 0) continue;
    boxes.push_back(box);
    // Class-wise NMS through one call: boxes of different classes never overlap.
    shifted.push_back(box + cv::Point(best * 8192, 0));
    scores.push_back(best_score);
    classes.push_back(best);
    anchor_of.push_back(a);
  }
  std::vector<int> keep;
  cv::dnn::NMSBoxes(shifted, scores, params_.confidence, params_.nms_iou, keep);
  std::sort(keep.begin(), keep.end(), [&](int x, int y) { return scores[static_cast<size_t>(x)] > scores[static_cast<size_t>(y)]; });

  Segmentation out;
  out.labels = cv::Mat::zeros(bgr.size(), CV_16UC1);
  if (!keep.empty()) {
    const int P = proto_size_;
    const cv::Mat protos(kCoefficients, P * P, CV_32F, out1.ptr<float>());
    cv::Mat coeffs(static_cast<int>(keep.size()), kCoefficients, CV_32F);
    for (size_t k = 0; k < keep.size(); ++k) {
      for (int j = 0; j < kCoefficients; ++j) {
        coeffs.at<float>(static_cast<int>(k), j) = pred.at<float>(4 + kClasses + j, anchor_of[static_cast<size_t>(keep[k])]);
      }
    }
    cv::Mat logits = coeffs * protos;  // K x P*P
    // The prototype region that holds the image (the rest is letterbox padding).
    const double ps = static_cast<double>(P) / s;
    const cv::Rect proto_roi(static_cast<int>(std::floor(left * ps)), static_cast<int>(std::floor(top * ps)),
                             static_cast<int>(std::ceil(nw * ps)), static_cast<int>(std::ceil(nh * ps)));
    const cv::Rect roi = proto_roi & cv::Rect(0, 0, P, P);
    uint16_t next_id = 1;
    for (size_t k = 0; k < keep.size(); ++k) {
      const size_t i = static_cast<size_t>(keep[k]);
      cv::Mat m = logits.row(static_cast<int>(k)).reshape(1, P);
      cv::Mat prob;
      cv::exp(-m, prob);
      prob = 1.0 / (1.0 + prob);  // sigmoid
      cv::Mat full;
      cv::resize(prob(roi), full, bgr.size(), 0, 0, cv::INTER_LINEAR);
      const cv::Rect& box = boxes[i];
      Instance inst;
      inst.id = next_id;
      inst.class_id = classes[i];
      inst.class_name = cocoClassNames()[static_cast<size_t>(classes[i])];
      inst.score = scores[i];
      inst.box = box;
      inst.group = groups_.groupOf(inst.class_name);
      for (int y = box.y; y < box.y + box.height; ++y) {
        const float* pr = full.ptr<float>(y);
        uint16_t* lab = out.labels.ptr<uint16_t>(y);
        for (int x = box.x; x < box.x + box.width; ++x) {
          // Higher-scoring instances were painted first and keep their pixels.
          if (pr[x] > params_.mask_threshold && lab[x] == 0) {
            lab[x] = next_id;
            ++inst.area;
          }
        }
      }
      if (inst.area == 0) continue;
      out.instances.push_back(inst);
      ++next_id;
    }
  }
  if (timings) timings->decode = msSince(t0);
  return out;
}

}  // namespace geoyolo::detection
