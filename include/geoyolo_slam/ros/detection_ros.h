// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <ros/ros.h>
#include <sensor_msgs/CompressedImage.h>
#include <sensor_msgs/Image.h>

#include <memory>
#include <string>

#include "geoyolo_slam/detection/yolo_segmenter.h"

namespace geoyolo::ros_io {

/// The ROS face of the YOLOv8-seg segmenter (detection_node and
/// geoyolo_slam/DetectionNodelet). Subscribes camera/rgb/image_color with a
/// one-image queue, so when inference is slower than the camera the newest
/// frame is processed and stale ones are dropped (no queue builds up); with
/// ~keyframes_only it serves geoyolo/keyframe_image instead (the SLAM node's
/// ~masks:=keyframes real-time mode), queueing up to 5. Publishes
/// geoyolo/masks (stamped with the image's header, with the latency) and,
/// when subscribed, geoyolo/masks_overlay.
///
/// Params: ~model (required), ~input_size (320), ~confidence, ~nms_iou,
/// ~mask_threshold, ~classes (YAML of class groups), ~publish_overlay,
/// ~keyframes_only. Throws geoyolo::Error naming the cause when the model
/// is missing or unusable (for a plain Ultralytics export: run export-model).
class DetectionRos {
 public:
  DetectionRos(ros::NodeHandle nh, ros::NodeHandle pnh);

 private:
  void onImage(const sensor_msgs::ImageConstPtr& img);
  void onCompressed(const sensor_msgs::CompressedImageConstPtr& img);
  void segmentAndPublish(const cv::Mat& bgr, const std_msgs::Header& header);

  std::unique_ptr<detection::YoloSegmenter> segmenter_;
  bool overlay_ = true, keyframes_only_ = false;
  std::string input_;
  ros::Publisher masks_pub_, overlay_pub_;
  ros::Subscriber sub_, compressed_sub_;  ///< keyframes_only: raw or JPEG (tracking on another host)
};

}  // namespace geoyolo::ros_io
