// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <geometry_msgs/Pose.h>
#include <geoyolo_slam/DenseKeyframe.h>
#include <geoyolo_slam/Keyframe.h>
#include <geoyolo_slam/MapSnapshot.h>
#include <geoyolo_slam/MapUpdate.h>

#include <Eigen/Geometry>
#include <map>
#include <vector>

#include <sensor_msgs/CompressedImage.h>
#include <sensor_msgs/PointCloud2.h>

#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/map/tracked_object.h"
#include "geoyolo_slam/mapping/replica_protocol.h"

namespace geoyolo::ros_io {

geometry_msgs::Pose toPoseMsg(const Eigen::Isometry3d& T);
/// Throws geoyolo::Error on a non-finite pose or a zero quaternion.
Eigen::Isometry3d fromPoseMsg(const geometry_msgs::Pose& p);

/// Tracking -> dense mapping (geoyolo/keyframe): the keyframe's id, pose
/// and objects' motion states, without its images.
geoyolo_slam::DenseKeyframe toDenseKeyframeMsg(uint64_t id, const Eigen::Isometry3d& T_wc,
                                               const std::vector<map::TrackedObject>& objects,
                                               const std_msgs::Header& header);
/// The dense keyframe message's images (no lock needed: call it outside the map
/// lock). `labels` may be empty. `compressed`: JPEG colour and PNG depth
/// (millimetres) and labels in the *_compressed fields, about 7x fewer bytes
/// (a link between hosts); else raw bgr8 / 32FC1 / 16UC1.
void setKeyframeImages(geoyolo_slam::DenseKeyframe& msg, const cv::Mat& bgr, const cv::Mat& depth_m, const cv::Mat& labels,
                       bool compressed);
/// One colour image as JPEG (quality 90) and back: the keyframe images that
/// cross between hosts. Decoding throws geoyolo::Error for another format or
/// data that does not decode.
sensor_msgs::CompressedImage jpegOf(const cv::Mat& bgr, const std_msgs::Header& header);
cv::Mat bgrOfJpeg(const sensor_msgs::CompressedImage& msg);
/// The keyframe's images, raw or compressed: bgr (CV_8UC3), depth in metres
/// (CV_32F, 0 = none) and labels (CV_16U, empty when none). Throws
/// geoyolo::Error for an encoding or format it does not take.
struct KeyframeImages {
  cv::Mat bgr, depth_m, labels;
};
KeyframeImages keyframeImagesOf(const geoyolo_slam::DenseKeyframe& msg);
/// The motion states of a keyframe message (either kind).
std::vector<map::TrackedObject> objectsFromMsg(const std::vector<geoyolo_slam::ObjectState>& states);

/// Every keyframe's current pose (culled ones through the spanning tree) and
/// the newest keyframe's map points. The caller holds the map mutex.
geoyolo_slam::MapUpdate toMapUpdateMsg(const map::Map& map, const map::KeyFrame* newest, const std_msgs::Header& header);
/// Fills removed_keyframe_ids (every culled keyframe) and the newest
/// keyframe's points (point_ids, point_positions, moving_probabilities; none
/// when newest is null). The caller holds the map mutex.
void addRemovedAndNewestPoints(const map::Map& map, const map::KeyFrame* newest, geoyolo_slam::MapUpdate& m);
/// Poses by keyframe id; throws geoyolo::Error when the arrays disagree in length.
std::map<uint64_t, Eigen::Isometry3d> posesFromMapUpdate(const geoyolo_slam::MapUpdate& msg);

/// Tracking node -> local_mapping node (geoyolo/tracking/keyframe): the
/// packet's fields, no images.
geoyolo_slam::Keyframe toKeyframeMsg(const mapping::KeyFramePacket& packet, const std_msgs::Header& header);
/// Throws geoyolo::Error naming the field when the arrays disagree in length
/// or a pose is not finite.
mapping::KeyFramePacket packetFromMsg(const geoyolo_slam::Keyframe& msg);

/// local_mapping node -> tracking node and dense mapping: the update's
/// replica fields, every keyframe's pose and the culled ones. The caller adds
/// the rest with addRemovedAndNewestPoints().
geoyolo_slam::MapUpdate toMapUpdateMsg(const mapping::MapUpdatePacket& update, const std_msgs::Header& header);
/// Throws geoyolo::Error naming the field when the arrays disagree in length.
mapping::MapUpdatePacket updateFromMsg(const geoyolo_slam::MapUpdate& msg);

/// Tracking node -> a local_mapping node that starts mid-run
/// (geoyolo/tracking/map_snapshot).
geoyolo_slam::MapSnapshot toSnapshotMsg(const mapping::MapSnapshot& snapshot, const std_msgs::Header& header);
/// Throws geoyolo::Error naming the field when the arrays disagree in length.
mapping::MapSnapshot snapshotFromMsg(const geoyolo_slam::MapSnapshot& msg);

/// The sparse map as geoyolo/map_points (x, y, z, observations,
/// moving_probability). The caller holds the map mutex.
sensor_msgs::PointCloud2 mapPointsCloud(const map::Map& map, const std_msgs::Header& header);

}  // namespace geoyolo::ros_io
