// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <opencv2/dnn.hpp>
#include <string>

#include "geoyolo_slam/detection/segmentation.h"

namespace geoyolo::detection {

struct SegmenterParams {
  std::string model_path;
  int input_size = 0;          ///< the model's fixed square input (320, 640); 0: read from the ONNX file
  float confidence = 0.25f;
  float nms_iou = 0.45f;
  float mask_threshold = 0.5f;
};

/// The side of an ONNX model's fixed square image input (the first graph
/// input of shape N x 3 x S x S), read from the file's protobuf; 0 when the
/// file is not ONNX, the input has symbolic (dynamic) sizes or is not square.
int onnxSquareInputSize(const std::string& model_path);

/// Per-call stage timings in milliseconds.
struct SegmenterTimings {
  double preprocess = 0, inference = 0, decode = 0;
};

/// YOLOv8-seg through OpenCV DNN (docs/architecture.md 4.1): letterbox to the model's
/// square input (pad 114, RGB, 0..1), `output0` = 4 box + 80 class + 32 mask
/// coefficients per anchor, `output1` = 32 prototypes at 1/4 of the input;
/// class-wise NMS; mask = sigmoid(coefficients . prototypes), cropped to the
/// box, mapped back through the letterbox, thresholded.
///
/// The constructor loads the model and runs it once on a blank image to
/// check its output shapes, so a bad model fails at start-up with a clear
/// message (for the OpenCV 4.6 broadcast problem of plain Ultralytics
/// exports it says to run `scripts/geoyolo export-model`). Not thread-safe.
class YoloSegmenter {
 public:
  YoloSegmenter(const SegmenterParams& params, const ClassGroups& groups = {});

  /// BGR8 image of any size. Throws geoyolo::Error for an empty or non-BGR8 image.
  Segmentation segment(const cv::Mat& bgr, SegmenterTimings* timings = nullptr);

  const SegmenterParams& params() const { return params_; }

 private:
  void forward(const cv::Mat& blob, cv::Mat& out0, cv::Mat& out1);

  SegmenterParams params_;
  ClassGroups groups_;
  cv::dnn::Net net_;
  int anchors_ = 0, proto_size_ = 0;
};

}  // namespace geoyolo::detection
