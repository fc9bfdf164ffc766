// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/detection_ros.h"

#include <geoyolo_slam/ObjectMasks.h>

#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/ros/sensor_conversions.h"
#include "geoyolo_slam/ros/keyframe_msg.h"
#include "geoyolo_slam/ros/masks_msg.h"

namespace geoyolo::ros_io {

DetectionRos::DetectionRos(ros::NodeHandle nh, ros::NodeHandle pnh) {
  detection::SegmenterParams params;
  std::string classes;
  pnh.param<std::string>("model", params.model_path, "");
  pnh.param("input_size", params.input_size, 0);  // 0: from the ONNX model
  double conf = params.confidence, iou = params.nms_iou, mask = params.mask_threshold;
  pnh.param("confidence", conf, conf);
  pnh.param("nms_iou", iou, iou);
  pnh.param("mask_threshold", mask, mask);
  pnh.param<std::string>("classes", classes, "");
  pnh.param("publish_overlay", overlay_, true);
  pnh.param("keyframes_only", keyframes_only_, false);
  // The detector shares a small CPU with tracking: one OpenCV thread by
  // default leaves tracking a core (2 cores, YOLO-320: tracking 50 ms per
  // frame with 2 DNN threads, frames dropped). Process-wide: in a nodelet
  // manager it sets the threads of every nodelet's OpenCV calls.
  int threads = 1;
  pnh.param("threads", threads, 1);
  if (threads < 0) throw Error("parameter ~threads must be >= 0 (0: OpenCV's default)");
  if (threads > 0) cv::setNumThreads(threads);
  params.confidence = static_cast<float>(conf);
  params.nms_iou = static_cast<float>(iou);
  params.mask_threshold = static_cast<float>(mask);
  if (params.model_path.empty()) throw Error("parameter ~model (YOLOv8-seg ONNX) is not set");
  const auto groups = classes.empty() ? detection::ClassGroups() : detection::ClassGroups::fromYaml(classes);
  segmenter_ = std::make_unique<detection::YoloSegmenter>(params, groups);
  masks_pub_ = nh.advertise<geoyolo_slam::ObjectMasks>("geoyolo/masks", 5);
  overlay_pub_ = nh.advertise<sensor_msgs::Image>("geoyolo/masks_overlay", 1);
  input_ = keyframes_only_ ? "geoyolo/keyframe_image" : "camera/rgb/image_color";
  // One image waits while one is segmented: when keyframes come faster than
  // YOLO answers (a crowd on 2 cores), the newest is segmented next and the
  // older ones are skipped; the SLAM node counts and reports keyframes
  // without masks. A longer queue answers every keyframe, later and later:
  // past the SLAM node's timeout (30 frames) those masks are of no use.
  int queue = 1;
  pnh.param("queue_size", queue, 1);
  if (queue < 1) throw Error("parameter ~queue_size must be >= 1");
  sub_ = nh.subscribe(input_, static_cast<uint32_t>(queue), &DetectionRos::onImage, this);
  if (keyframes_only_) {
    compressed_sub_ = nh.subscribe(input_ + "/compressed", static_cast<uint32_t>(queue), &DetectionRos::onCompressed, this);
  }
  ROS_INFO("geoyolo detection: %s at %d, %s -> %s", params.model_path.c_str(), segmenter_->params().input_size,
           sub_.getTopic().c_str(), masks_pub_.getTopic().c_str());
}

void DetectionRos::onImage(const sensor_msgs::ImageConstPtr& img) {
  try {
    segmentAndPublish(colourToBgr(img->encoding, static_cast<int>(img->width), static_cast<int>(img->height),
                                  img->step, img->data.data(), input_),
                      img->header);
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "geoyolo detection: frame dropped: %s", e.what());
  }
}

void DetectionRos::onCompressed(const sensor_msgs::CompressedImageConstPtr& img) {
  try {
    segmentAndPublish(bgrOfJpeg(*img), img->header);
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "geoyolo detection: frame dropped: %s", e.what());
  }
}

void DetectionRos::segmentAndPublish(const cv::Mat& bgr, const std_msgs::Header& header) {
  const detection::Segmentation seg = segmenter_->segment(bgr);
  geoyolo_slam::ObjectMasks msg = toMasksMsg(seg, header);
  msg.latency_ms = static_cast<float>((ros::Time::now() - header.stamp).toSec() * 1000.0);
  masks_pub_.publish(msg);
  if (overlay_ && overlay_pub_.getNumSubscribers() > 0) {
    cv::Mat out = bgr.clone();
    for (const auto& in : seg.instances) {
      const cv::Scalar c((in.id * 67) % 255, (in.id * 151) % 255, 200);
      out.setTo(c, seg.labels == in.id);
      cv::rectangle(out, in.box, c, 2);
      cv::putText(out, in.class_name, in.box.tl() + cv::Point(2, 14), cv::FONT_HERSHEY_SIMPLEX, 0.5, c, 1);
    }
    cv::addWeighted(bgr, 0.5, out, 0.5, 0, out);
    overlay_pub_.publish(toImageMsg(out, "bgr8", header.stamp, header.frame_id));
  }
}

}  // namespace geoyolo::ros_io
