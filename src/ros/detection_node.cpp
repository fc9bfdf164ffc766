// SPDX-License-Identifier: GPL-3.0-or-later
// detection_node: YOLOv8-seg masks for every colour image it can keep up
// with. The subscriber queue holds one image, so when inference is slower
// than the camera the newest frame is processed and stale ones are dropped.
// With ~keyframes_only it serves keyframes instead (geoyolo/keyframe_image,
// from the SLAM node's ~masks:=keyframes real-time mode), queueing a few.
#include <geoyolo_slam/ObjectMasks.h>
#include <ros/ros.h>
#include <sensor_msgs/Image.h>

#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/detection/yolo_segmenter.h"
#include "geoyolo_slam/ros/bag_frame_source.h"
#include "geoyolo_slam/ros/masks_msg.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "geoyolo_detection");
  ros::NodeHandle nh, pnh("~");
  geoyolo::detection::SegmenterParams params;
  std::string classes;
  bool overlay = true, keyframes_only = false;
  pnh.param<std::string>("model", params.model_path, "");
  pnh.param("input_size", params.input_size, 320);
  double conf = params.confidence, iou = params.nms_iou, mask = params.mask_threshold;
  pnh.param("confidence", conf, conf);
  pnh.param("nms_iou", iou, iou);
  pnh.param("mask_threshold", mask, mask);
  pnh.param<std::string>("classes", classes, "");
  pnh.param("publish_overlay", overlay, true);
  pnh.param("keyframes_only", keyframes_only, false);
  params.confidence = static_cast<float>(conf);
  params.nms_iou = static_cast<float>(iou);
  params.mask_threshold = static_cast<float>(mask);
  std::unique_ptr<geoyolo::detection::YoloSegmenter> segmenter;
  try {
    if (params.model_path.empty()) throw geoyolo::Error("parameter ~model (YOLOv8-seg ONNX) is not set");
    const auto groups = classes.empty() ? geoyolo::detection::ClassGroups() : geoyolo::detection::ClassGroups::fromYaml(classes);
    segmenter = std::make_unique<geoyolo::detection::YoloSegmenter>(params, groups);
  } catch (const std::exception& e) {
    ROS_FATAL("geoyolo detection: %s", e.what());
    return 1;
  }
  auto masks_pub = nh.advertise<geoyolo_slam::ObjectMasks>("geoyolo/masks", 5);
  auto overlay_pub = nh.advertise<sensor_msgs::Image>("geoyolo/masks_overlay", 1);
  const std::string input = keyframes_only ? "geoyolo/keyframe_image" : "camera/rgb/image_color";
  auto sub = nh.subscribe<sensor_msgs::Image>(input, keyframes_only ? 5 : 1, [&](const sensor_msgs::ImageConstPtr& img) {
    try {
      const cv::Mat bgr = geoyolo::ros_io::colourToBgr(img->encoding, static_cast<int>(img->width),
                                                       static_cast<int>(img->height), img->step, img->data.data(),
                                                       input);
      const geoyolo::detection::Segmentation seg = segmenter->segment(bgr);
      geoyolo_slam::ObjectMasks msg = geoyolo::ros_io::toMasksMsg(seg, img->header);
      msg.latency_ms = static_cast<float>((ros::Time::now() - img->header.stamp).toSec() * 1000.0);
      masks_pub.publish(msg);
      if (overlay && overlay_pub.getNumSubscribers() > 0) {
        cv::Mat out = bgr.clone();
        for (const auto& in : seg.instances) {
          const cv::Scalar c((in.id * 67) % 255, (in.id * 151) % 255, 200);
          out.setTo(c, seg.labels == in.id);
          cv::rectangle(out, in.box, c, 2);
          cv::putText(out, in.class_name, in.box.tl() + cv::Point(2, 14), cv::FONT_HERSHEY_SIMPLEX, 0.5, c, 1);
        }
        cv::addWeighted(bgr, 0.5, out, 0.5, 0, out);
        overlay_pub.publish(geoyolo::ros_io::toImageMsg(out, "bgr8", img->header.stamp, img->header.frame_id));
      }
    } catch (const std::exception& e) {
      ROS_ERROR_THROTTLE(5.0, "geoyolo detection: frame dropped: %s", e.what());
    }
  });
  ROS_INFO("geoyolo detection: %s at %d, %s -> %s", params.model_path.c_str(), params.input_size,
           sub.getTopic().c_str(), masks_pub.getTopic().c_str());
  ros::spin();
  return 0;
}
