// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/tum_bag_writer.h"

#include <geometry_msgs/TransformStamped.h>
#include <rosbag/bag.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/ros/sensor_conversions.h"

namespace geoyolo::ros_io {

namespace {

}  // namespace

BagWriteSummary writeTumBag(const io::TumDatasetReader& dataset, const camera::CameraConfig& camera,
                            const std::string& bag_path, const TumBagLayout& layout) {
  const std::string tmp = bag_path + ".partial";
  BagWriteSummary summary;
  rosbag::Bag bag;
  try {
    bag.open(tmp, rosbag::bagmode::Write);
  } catch (const rosbag::BagException& e) {
    throw Error("cannot write bag " + bag_path + ": " + e.what());
  }
  try {
    for (size_t i = 0; i < dataset.size(); ++i) {
      const io::RgbdFrame f = dataset.load(i);
      if (f.bgr.cols != camera.width || f.bgr.rows != camera.height) {
        throw Error("image " + f.rgb_path + " is " + std::to_string(f.bgr.cols) + "x" +
                    std::to_string(f.bgr.rows) + " but the config says " +
                    std::to_string(camera.width) + "x" + std::to_string(camera.height));
      }
      const ros::Time stamp(f.stamp);
      const ros::Time depth_stamp(dataset.records()[i].depth_stamp);
      cv::Mat rgb;
      cv::cvtColor(f.bgr, rgb, cv::COLOR_BGR2RGB);
      cv::Mat depth = f.depth_m.clone();
      depth.setTo(std::numeric_limits<float>::quiet_NaN(), f.depth_m == 0);
      bag.write(layout.rgb_topic, stamp, toImageMsg(rgb, "rgb8", stamp, layout.camera_frame));
      bag.write(layout.rgb_info_topic, stamp, cameraInfoMsg(camera, stamp, layout.camera_frame));
      bag.write(layout.depth_topic, depth_stamp,
                toImageMsg(depth, "32FC1", depth_stamp, layout.camera_frame));
      bag.write(layout.depth_info_topic, depth_stamp,
                cameraInfoMsg(camera, depth_stamp, layout.camera_frame));
      ++summary.frames;
    }
    for (const io::StampedPose& p : dataset.groundtruth()) {
      tf2_msgs::TFMessage tf;
      geometry_msgs::TransformStamped t;
      t.header.stamp = ros::Time(p.stamp);
      t.header.frame_id = layout.world_frame;
      t.child_frame_id = layout.groundtruth_frame;
      const Eigen::Quaterniond q(p.pose.rotation());
      t.transform.translation.x = p.pose.translation().x();
      t.transform.translation.y = p.pose.translation().y();
      t.transform.translation.z = p.pose.translation().z();
      t.transform.rotation.x = q.x();
      t.transform.rotation.y = q.y();
      t.transform.rotation.z = q.z();
      t.transform.rotation.w = q.w();
      tf.transforms.push_back(t);
      bag.write(layout.tf_topic, t.header.stamp, tf);
      ++summary.groundtruth_poses;
    }
    bag.close();
  } catch (const std::exception& e) {
    bag.close();
    std::remove(tmp.c_str());
    throw Error(std::string(e.what()));
  }
  if (std::rename(tmp.c_str(), bag_path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw Error("cannot rename " + tmp + " to " + bag_path);
  }
  return summary;
}

}  // namespace geoyolo::ros_io
