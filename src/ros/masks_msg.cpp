// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/masks_msg.h"

#include <cstring>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/ros/sensor_conversions.h"

namespace geoyolo::ros_io {

geoyolo_slam::ObjectMasks toMasksMsg(const detection::Segmentation& seg, const std_msgs::Header& header) {
  geoyolo_slam::ObjectMasks msg;
  msg.header = header;
  msg.labels = toImageMsg(seg.labels, "16UC1", header.stamp, header.frame_id);
  for (const auto& in : seg.instances) {
    geoyolo_slam::ObjectInstance o;
    o.id = in.id;
    o.class_id = static_cast<int16_t>(in.class_id);
    o.class_name = in.class_name;
    o.score = in.score;
    o.box = {in.box.x, in.box.y, in.box.width, in.box.height};
    o.area = in.area;
    o.group = static_cast<uint8_t>(in.group);
    msg.instances.push_back(o);
  }
  return msg;
}

detection::Segmentation fromMasksMsg(const geoyolo_slam::ObjectMasks& msg) {
  const auto& l = msg.labels;
  if (l.encoding != "16UC1" && l.encoding != "mono16") throw Error("ObjectMasks labels must be 16UC1, not " + l.encoding);
  if (l.step < l.width * 2 || l.data.size() < static_cast<size_t>(l.step) * l.height) {
    throw Error("ObjectMasks labels: data does not match the image size");
  }
  detection::Segmentation seg;
  seg.labels = cv::Mat(static_cast<int>(l.height), static_cast<int>(l.width), CV_16UC1,
                       const_cast<uint8_t*>(l.data.data()), l.step).clone();
  for (const auto& o : msg.instances) {
    detection::Instance in;
    in.id = o.id;
    in.class_id = o.class_id;
    in.class_name = o.class_name;
    in.score = o.score;
    in.box = cv::Rect(o.box[0], o.box[1], o.box[2], o.box[3]);
    in.area = o.area;
    in.group = static_cast<detection::ClassGroup>(std::min<uint8_t>(o.group, 2));
    seg.instances.push_back(in);
  }
  return seg;
}

}  // namespace geoyolo::ros_io
