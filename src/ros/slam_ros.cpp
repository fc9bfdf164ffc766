// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/slam_ros.h"

#include "geoyolo_slam/ros/keyframe_msg.h"
#include "geoyolo_slam/ros/loop_msgs.h"

#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/TransformStamped.h>
#include <sensor_msgs/PointCloud2.h>
#include <sensor_msgs/point_cloud2_iterator.h>
#include <std_msgs/Header.h>
#include <std_msgs/String.h>

#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/atomic_file.h"
#include "geoyolo_slam/io/depth.h"
#include "geoyolo_slam/ros/sensor_conversions.h"
#include "geoyolo_slam/ros/camera_info.h"
#include "geoyolo_slam/ros/masks_msg.h"

namespace geoyolo::ros_io {

SlamRos::SlamRos(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {
  std::string config_path, mode;
  if (!pnh_.getParam("config", config_path)) throw Error("parameter ~config (camera/SLAM YAML) is not set");
  config_ = system::loadSlamConfig(config_path);
  pnh_.param<std::string>("mapping_mode", mode, "threaded");
  if (mode != "threaded" && mode != "lockstep" && mode != "remote") {
    throw Error("~mapping_mode must be threaded, lockstep or remote, not " + mode);
  }
  remote_ = mode == "remote";
  config_.camera = resolveCamera(nh_, "camera/rgb/camera_info", config_.camera, cameraInfoWait(pnh_),
                                 remote_ ? "tracking" : "SLAM");
  pnh_.param("remote_lockstep", remote_lockstep_, false);
  pnh_.param<std::string>("map_frame", map_frame_, "map");
  pnh_.param<std::string>("camera_frame", camera_frame_, "camera");
  pnh_.param<std::string>("output_dir", output_dir_, "");
  // Checked now, not after the last frame: a run must not end with nowhere to write.
  if (!output_dir_.empty()) io::ensureWritableDirectory(output_dir_);
  pnh_.param("depth_factor_16uc1", depth_factor_16u_, 1000.0);
  pnh_.param("map_points_period_s", map_points_period_s_, 1.0);
  pnh_.param("publish_tracking_image", publish_image_, true);
  std::string keyframe_images = "raw";
  pnh_.param<std::string>("keyframe_images", keyframe_images, "raw");
  if (keyframe_images != "raw" && keyframe_images != "compressed")
    throw Error("~keyframe_images must be raw or compressed, not " + keyframe_images);
  compress_keyframes_ = keyframe_images == "compressed";
  int queue = 2;
  pnh_.param("queue_size", queue, 2);

  pnh_.param<std::string>("masks", mask_mode_, "none");
  if (mask_mode_ == "latest") {
    // It tracked a frame only with masks that had come before it, and the
    // detector always answers after: every mask was thrown away.
    throw Error("~masks:=latest was removed (masks always came too late and went unused): use keyframes");
  }
  if (mask_mode_ != "none" && mask_mode_ != "sync" && mask_mode_ != "keyframes") {
    throw Error("~masks must be none, sync or keyframes, not " + mask_mode_);
  }
  system::FramePipeline::Params pipeline;
  pipeline.timing = mask_mode_ == "keyframes" ? system::MaskTiming::kKeyframesLate
                    : mask_mode_ == "sync"    ? system::MaskTiming::kEveryFrame
                                              : system::MaskTiming::kNone;
  pnh_.param("keyframe_masks_timeout_frames", pipeline.masks_timeout_frames, 30);
  keyframe_masks_timeout_frames_ = pipeline.masks_timeout_frames;
  system::FramePipeline::configure(config_, pipeline.timing);
  slam_ = std::make_unique<system::SlamSystem>(config_, mode == "lockstep" ? system::MappingMode::kLockstep
                                                        : remote_           ? system::MappingMode::kRemote
                                                                            : system::MappingMode::kThreaded);
  std::string load_map;
  bool localize_only = false;
  pnh_.param<std::string>("load_map", load_map, "");
  pnh_.param("localize_only", localize_only, false);
  pnh_.param<std::string>("save_map", save_map_path_, "");
  if (localize_only && load_map.empty()) throw Error("~localize_only needs ~load_map (a saved map to localize in)");
  if (!save_map_path_.empty()) {  // checked now, not at shutdown
    const std::string dir = std::filesystem::path(save_map_path_).parent_path().string();
    io::ensureWritableDirectory(dir.empty() ? "." : dir);
  }
  if (!load_map.empty()) {
    // Before the first frame: tracking starts lost and relocalizes in it. In
    // the split graph the local_mapping node loads tracking's replica when
    // the first new keyframe reaches it (geoyolo/tracking/map_snapshot).
    const auto loaded = slam_->loadMap(load_map, localize_only);
    ROS_INFO("geoyolo: loaded the map %s: %zu keyframes, %zu points, %.1f MB%s", load_map.c_str(), loaded.keyframes,
             loaded.points, loaded.bytes / 1e6, localize_only ? "; localization only (no keyframe is added)" : "");
    if (!loaded.note.empty()) ROS_WARN("geoyolo: %s: %s", load_map.c_str(), loaded.note.c_str());
  }
  pipeline_ = std::make_unique<system::FramePipeline>(*slam_, pipeline);
  pipeline_->setKeyframeSink([this](const system::KeyframeOutput& k) {
    if (k.masks_missing) ROS_WARN_THROTTLE(5.0, "geoyolo: no masks for keyframe %.6f: published without them", k.stamp);
    ros::Time stamp;
    stamp.fromSec(k.stamp);
    publishKeyframe(k.result, stamp, k.bgr, k.depth_m, k.labels);
  });
  pose_pub_ = nh_.advertise<geometry_msgs::PoseStamped>("geoyolo/pose", 10);
  path_pub_ = nh_.advertise<nav_msgs::Path>("geoyolo/path", 1);
  state_pub_ = nh_.advertise<std_msgs::String>("geoyolo/tracking_state", 10, true);
  image_pub_ = nh_.advertise<sensor_msgs::Image>("geoyolo/tracking_image", 1);
  ack_pub_ = nh_.advertise<std_msgs::Header>("geoyolo/tracked", 10);
  // Keyframes carry their images: a deep queue so that lockstep runs lose none.
  // A subscriber that connects mid-run (a dense mapping node respawned after
  // a crash) is sent the newest ~dense_replay_keyframes again first.
  int replay = 30;
  pnh_.param("dense_replay_keyframes", replay, 30);
  if (replay < 0) throw Error("~dense_replay_keyframes must be 0 (off) or more");
  dense_replay_max_ = static_cast<size_t>(replay);
  keyframe_pub_ = nh_.advertise<geoyolo_slam::DenseKeyframe>(
      "geoyolo/keyframe", 100, [this](const ros::SingleSubscriberPublisher& pub) { replayKeyframes(pub); },
      [this](const ros::SingleSubscriberPublisher& pub) {
        std::lock_guard<std::mutex> lock(replay_mutex_);
        dense_feed_.left(pub.getSubscriberName());
        feed_pending_ = !dense_feed_.pending.empty() || !detection_feed_.pending.empty();
      });
  // The graph's health (local mapping, the dense feed) for the player and the panel.
  diagnostics_pub_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  feed_timer_ = nh_.createWallTimer(ros::WallDuration(1.0), [this](const ros::WallTimerEvent&) { reportFeeds(); });
  if (remote_) {
    // The local_mapping node owns geoyolo/map_update and geoyolo/map_points.
    remote_keyframe_pub_ = nh_.advertise<geoyolo_slam::Keyframe>("geoyolo/tracking/keyframe", 1000);
    map_update_sub_ = nh_.subscribe("geoyolo/map_update", 100, &SlamRos::onMapUpdate, this,
                                    ros::TransportHints().tcpNoDelay());
    slam_->setRemoteMapping(
        [this](const mapping::KeyFramePacket& p) {
          std_msgs::Header header;
          header.stamp.fromSec(p.stamp);
          header.frame_id = map_frame_;
          remote_keyframe_pub_.publish(toKeyframeMsg(p, header));
        },
        remote_lockstep_);
    double timeout_s = 5.0;
    pnh_.param("mapping_timeout_s", timeout_s, 5.0);
    if (!(timeout_s >= 0)) throw Error("~mapping_timeout_s must be 0 (never) or positive");
    slam_->setRemoteMappingTimeout(timeout_s);
    // On the frames' callback thread: a snapshot never falls between a
    // keyframe and its packet.
    snapshot_srv_ = nh_.advertiseService("geoyolo/tracking/map_snapshot", &SlamRos::onSnapshotRequest, this);
    health_timer_ = nh_.createWallTimer(ros::WallDuration(1.0), [this](const ros::WallTimerEvent&) { checkMappingHealth(); });
  } else {
    points_pub_ = nh_.advertise<sensor_msgs::PointCloud2>("geoyolo/map_points", 1, true);
    map_update_pub_ = nh_.advertise<geoyolo_slam::MapUpdate>("geoyolo/map_update", 20);
    loop_pub_ = nh_.advertise<geoyolo_slam::LoopEvent>("geoyolo/loops", 10, true);
    loop_marker_pub_ = nh_.advertise<visualization_msgs::Marker>("geoyolo/loop_markers", 1, true);
  }
  save_map_srv_ = pnh_.advertiseService("save_map", &SlamRos::onSaveMap, this);
  finish_srv_ = pnh_.advertiseService("finish", &SlamRos::onFinish, this);
  path_.header.frame_id = map_frame_;

  // Small queues: frames that arrive while tracking is busy are dropped, as a
  // live camera forces (the lockstep player waits for the acknowledgement).
  rgb_sub_.subscribe(nh_, "camera/rgb/image_color", static_cast<uint32_t>(queue));
  depth_sub_.subscribe(nh_, "camera/depth/image", static_cast<uint32_t>(queue));
  using boost::placeholders::_1;
  using boost::placeholders::_2;
  if (mask_mode_ == "keyframes") {
    masks_sub_ = nh_.subscribe("geoyolo/masks", 30, &SlamRos::onKeyframeMasks, this);
    bool jpeg = false;
    pnh_.param("segment_jpeg", jpeg, false);
    if (jpeg) {
      // To a detection node on another host: JPEG, a tenth of the bytes (the
      // masks of a JPEG differ a little: crowd 0-299 in lockstep 0.0160 m
      // against 0.0138 raw).
      keyframe_image_pub_ = nh_.advertise<sensor_msgs::CompressedImage>("geoyolo/keyframe_image/compressed", 10,
                                                                        watchDetection(true), watchDetection(false));
      pipeline_->setSegmentRequest([this](double, const cv::Mat& bgr) {
        if (!current_rgb_) return;
        keyframe_image_pub_.publish(jpegOf(bgr, current_rgb_->header));
        noteKeyframeImageSent();
      });
    } else {
      keyframe_image_pub_ =
          nh_.advertise<sensor_msgs::Image>("geoyolo/keyframe_image", 10, watchDetection(true), watchDetection(false));
      // The keyframe's own image message goes to the detection node (same stamp and frame id).
      pipeline_->setSegmentRequest([this](double, const cv::Mat&) {
        if (!current_rgb_) return;
        keyframe_image_pub_.publish(current_rgb_);
        noteKeyframeImageSent();
      });
    }
  } else if (mask_mode_ != "none") {
    masks_sub_ = nh_.subscribe("geoyolo/masks", 30, &SlamRos::onMasks, this);
  }
  sync_ = std::make_unique<message_filters::Synchronizer<SyncPolicy>>(SyncPolicy(10), rgb_sub_, depth_sub_);
  sync_->getPolicy()->setMaxIntervalDuration(ros::Duration(config_.camera.max_association_dt_s));
  sync_->registerCallback(boost::bind(&SlamRos::onFrame, this, _1, _2));
  ROS_INFO("geoyolo: %s ready (%s, %s mapping), listening on %s and %s", remote_ ? "tracking" : "SLAM",
           config_path.c_str(), mode.c_str(),
           rgb_sub_.getTopic().c_str(), depth_sub_.getTopic().c_str());
}

SlamRos::~SlamRos() {
  try {
    writeOutputs();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo: could not write outputs: %s\n", e.what());
  }
}

namespace {
geoyolo_slam::ObjectMasksConstPtr takeMasks(std::deque<geoyolo_slam::ObjectMasksConstPtr>& cache, const ros::Time& stamp) {
  for (auto it = cache.begin(); it != cache.end(); ++it) {
    if (std::abs(((*it)->header.stamp - stamp).toSec()) < 1e-6) {
      auto m = *it;
      cache.erase(it);
      return m;
    }
  }
  return nullptr;
}
}  // namespace

void SlamRos::onMasks(const geoyolo_slam::ObjectMasksConstPtr& masks) {
  std::pair<sensor_msgs::ImageConstPtr, sensor_msgs::ImageConstPtr> ready;
  {
    std::lock_guard<std::mutex> lock(cache_mutex_);
    masks_cache_.push_back(masks);
    while (masks_cache_.size() > 30) masks_cache_.pop_front();
    for (auto it = pending_.begin(); it != pending_.end(); ++it) {
      if (std::abs((it->first->header.stamp - masks->header.stamp).toSec()) < 1e-6) {
        ready = *it;
        pending_.erase(it);
        masks_cache_.pop_back();
        break;
      }
    }
  }
  if (ready.first) onFrameWithMasks(ready.first, ready.second, masks);
}

void SlamRos::onKeyframeMasks(const geoyolo_slam::ObjectMasksConstPtr& masks) {
  if (outputs_written_) return;  // after ~finish: the map is final
  detection::Segmentation seg;
  try {
    seg = fromMasksMsg(*masks);
  } catch (const std::exception& e) {
    ROS_WARN_THROTTLE(5.0, "geoyolo: keyframe masks %.6f ignored: %s", masks->header.stamp.toSec(), e.what());
    return;
  }
  if (pipeline_->addKeyframeMasks(masks->header.stamp.toSec(), seg) == 0) {
    ROS_WARN_THROTTLE(5.0, "geoyolo: masks %.6f match no keyframe waiting for masks (later than %d frames?)",
                      masks->header.stamp.toSec(), keyframe_masks_timeout_frames_);
  }
}

void SlamRos::onFrame(const sensor_msgs::ImageConstPtr& rgb, const sensor_msgs::ImageConstPtr& depth) {
  geoyolo_slam::ObjectMasksConstPtr masks;
  std::pair<sensor_msgs::ImageConstPtr, sensor_msgs::ImageConstPtr> overdue;
  if (mask_mode_ == "sync") {
    std::lock_guard<std::mutex> lock(cache_mutex_);
    masks = takeMasks(masks_cache_, rgb->header.stamp);
    if (!masks) {
      pending_.emplace_back(rgb, depth);  // processed when its masks arrive
      if (pending_.size() <= 5) return;
      overdue = pending_.front();  // the detection node lost it: track it without masks
      pending_.pop_front();
    }
  }
  if (overdue.first) {
    ROS_WARN_THROTTLE(5.0, "geoyolo: no masks for frame %.6f: tracked without them", overdue.first->header.stamp.toSec());
    onFrameWithMasks(overdue.first, overdue.second, nullptr);
    return;
  }
  onFrameWithMasks(rgb, depth, masks);
}

void SlamRos::onFrameWithMasks(const sensor_msgs::ImageConstPtr& rgb, const sensor_msgs::ImageConstPtr& depth,
                               const geoyolo_slam::ObjectMasksConstPtr& masks_msg) {
  const double stamp = rgb->header.stamp.toSec();
  if (outputs_written_) {  // after ~finish: the run is over, its outputs are written
    if (++after_finish_ == 1) ROS_WARN("geoyolo: the run has ended (~finish): frames that still come are dropped");
    return;
  }
  if (stamp <= last_stamp_) {
    if (++out_of_order_ <= 5) ROS_WARN("geoyolo: frame %.6f is older than the last one: dropped", stamp);
    return;
  }
  cv::Mat bgr, depth_m;
  try {
    bgr = colourToBgr(rgb->encoding, static_cast<int>(rgb->width), static_cast<int>(rgb->height), rgb->step,
                      rgb->data.data(), rgb_sub_.getTopic());
    if (depth->encoding == "16UC1" || depth->encoding == "mono16") {
      const cv::Mat raw(static_cast<int>(depth->height), static_cast<int>(depth->width), CV_16UC1,
                        const_cast<uint8_t*>(depth->data.data()), depth->step);
      depth_m = io::decodeDepth(raw, {camera::DepthEncoding::kUInt16Scaled, depth_factor_16u_, 0.0},
                                depth_sub_.getTopic());
    } else {
      depth_m = depthToMetres(depth->encoding, static_cast<int>(depth->width), static_cast<int>(depth->height),
                              depth->step, depth->data.data(), depth_sub_.getTopic());
    }
    if (bgr.cols != config_.camera.width || bgr.rows != config_.camera.height || depth_m.size() != bgr.size()) {
      throw Error("image is " + std::to_string(bgr.cols) + "x" + std::to_string(bgr.rows) + ", depth " +
                  std::to_string(depth_m.cols) + "x" + std::to_string(depth_m.rows) + ", config says " +
                  std::to_string(config_.camera.width) + "x" + std::to_string(config_.camera.height));
    }
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "geoyolo: frame %.6f dropped: %s", stamp, e.what());
    return;
  }
  detection::Segmentation seg;
  bool have_masks = false;
  if (masks_msg) {
    try {
      seg = fromMasksMsg(*masks_msg);
      have_masks = seg.labels.size() == bgr.size();
    } catch (const std::exception& e) {
      ROS_WARN_THROTTLE(5.0, "geoyolo: masks of frame %.6f ignored: %s", stamp, e.what());
    }
  }
  last_stamp_ = stamp;
  ++frames_;
  confirmFeedLosses();
  current_rgb_ = rgb;
  const tracking::TrackingResult r = pipeline_->processFrame(bgr, depth_m, stamp, have_masks ? &seg : nullptr);
  current_rgb_.reset();
  if (!remote_ && r.keyframe) publishLoops();

  std_msgs::String state;
  state.data = tracking::toString(r.state);
  state_pub_.publish(state);
  if (r.tracked) {
    geometry_msgs::PoseStamped pose;
    pose.header.stamp = rgb->header.stamp;  // the image's stamp, not the processing time
    pose.header.frame_id = map_frame_;
    pose.pose = toPoseMsg(r.T_wc);
    pose_pub_.publish(pose);
    geometry_msgs::TransformStamped tf;
    tf.header = pose.header;
    tf.child_frame_id = camera_frame_;
    tf.transform.translation.x = pose.pose.position.x;
    tf.transform.translation.y = pose.pose.position.y;
    tf.transform.translation.z = pose.pose.position.z;
    tf.transform.rotation = pose.pose.orientation;
    tf_.sendTransform(tf);
    path_.header.stamp = rgb->header.stamp;
    path_.poses.push_back(pose);
    path_pub_.publish(path_);
  }
  if (publish_image_ && image_pub_.getNumSubscribers() > 0) publishTrackingImage(rgb, bgr, state.data);
  if ((rgb->header.stamp - last_points_pub_).toSec() >= map_points_period_s_) {
    publishMapPoints(rgb->header.stamp);
    last_points_pub_ = rgb->header.stamp;
  }
  std_msgs::Header ack;
  ack.stamp = rgb->header.stamp;
  ack.seq = static_cast<uint32_t>(frames_);
  ack.frame_id = state.data;
  if (remote_ && remote_lockstep_ && r.keyframe && !slam_->remoteMappingHealth().lost) {
    // Lockstep with a local_mapping node: the next frame waits for its answer.
    std::lock_guard<std::mutex> lock(remote_mutex_);
    if (slam_->lastKeyFrameAnswered() < r.keyframe_id) {
      held_ack_ = ack;
      held_ack_keyframe_ = r.keyframe_id;
      return;
    }
  }
  ack_pub_.publish(ack);
}

void SlamRos::onMapUpdate(const geoyolo_slam::MapUpdateConstPtr& msg) {
  try {
    slam_->applyMapUpdate(updateFromMsg(*msg));
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "geoyolo: map update for keyframe %lu ignored: %s",
                       static_cast<unsigned long>(msg->processed_keyframe_id), e.what());
    return;
  }
  releaseHeldAck(false);
}

void SlamRos::releaseHeldAck(bool lost) {
  std::lock_guard<std::mutex> lock(remote_mutex_);
  if (held_ack_keyframe_ != 0 && (lost || slam_->lastKeyFrameAnswered() >= held_ack_keyframe_)) {
    ack_pub_.publish(held_ack_);
    held_ack_keyframe_ = 0;
  }
}

bool SlamRos::onSaveMap(geoyolo_slam::SaveMap::Request& req, geoyolo_slam::SaveMap::Response& res) {
  const std::string path = req.path.empty() ? save_map_path_ : req.path;
  res.success = false;
  if (path.empty()) {
    res.message = "no path given and ~save_map is not set";
    return true;
  }
  try {
    const ros::WallTime t0 = ros::WallTime::now();
    res.bytes = slam_->saveMap(path);
    {
      std::lock_guard<std::mutex> lock(slam_->map().mutex());
      res.keyframes = static_cast<uint32_t>(slam_->map().numActiveKeyFrames());
      res.points = static_cast<uint32_t>(slam_->map().mapPoints().size());
    }
    res.success = true;
    char buf[256];
    std::snprintf(buf, sizeof(buf), "%u keyframes, %u points, %.1f MB in %.0f ms", res.keyframes, res.points,
                  res.bytes / 1e6, (ros::WallTime::now() - t0).toSec() * 1e3);
    res.message = path + ": " + buf;
    ROS_INFO("geoyolo: saved the map %s", res.message.c_str());
  } catch (const std::exception& e) {
    res.message = e.what();
    ROS_ERROR("geoyolo: the map was not saved: %s", e.what());
  }
  return true;
}

bool SlamRos::onSnapshotRequest(geoyolo_slam::GetMapSnapshot::Request& req, geoyolo_slam::GetMapSnapshot::Response& res) {
  const ros::WallTime t0 = ros::WallTime::now();
  const mapping::MapSnapshot snap = slam_->mapSnapshot();
  std_msgs::Header header;
  header.stamp.fromSec(snap.keyframes.empty() ? 0.0 : snap.keyframes.back().stamp);
  header.frame_id = map_frame_;
  res.snapshot = toSnapshotMsg(snap, header);
  const double mb = ros::serialization::serializationLength(res.snapshot) / 1e6;
  ROS_INFO("geoyolo: local mapping asked for the map (%s): %zu keyframes, %zu points, %.1f MB in %.0f ms; keyframes "
           "answered from %lu on", req.reason.c_str(), snap.keyframes.size(), snap.points.size(), mb,
           (ros::WallTime::now() - t0).toSec() * 1e3, static_cast<unsigned long>(snap.newestKeyFrame() + 1));
  releaseHeldAck(false);
  checkMappingHealth();
  return true;
}

std::string SlamRos::healthSummary(const system::SlamSystem::RemoteMappingHealth& h) const {
  if (h.losses == 0 && h.resyncs == 0) return "answering";
  char buf[200];
  std::snprintf(buf, sizeof buf, "lost %zu time%s (%.1f s in all), resynchronised from tracking's map %zu time%s",
                h.losses, h.losses == 1 ? "" : "s", h.lost_s, h.resyncs, h.resyncs == 1 ? "" : "s");
  return buf;
}

void SlamRos::checkMappingHealth() {
  const system::SlamSystem::RemoteMappingHealth h = slam_->remoteMappingHealth();
  // A loss that began and ended between two reports (noticed by the
  // lockstep wait, answered by a quick respawn's snapshot) is still reported:
  // this report is an ERROR, once.
  const bool lost_between = !h.lost && h.losses > reported_health_.losses && !reported_health_.lost;
  if (h.lost && !reported_health_.lost) {
    ROS_WARN("geoyolo: local mapping has not answered keyframe %lu for %.1f s: tracking goes on alone on its replica "
             "(a restarted local_mapping node resynchronises from it)",
             static_cast<unsigned long>(h.waiting_since), slam_->remoteMappingTimeout());
  } else if (lost_between) {
    ROS_WARN("geoyolo: local mapping did not answer keyframe %lu for %.1f s, and answers again (%s)",
             static_cast<unsigned long>(h.waiting_since), slam_->remoteMappingTimeout(), healthSummary(h).c_str());
  } else if (!h.lost && reported_health_.lost) {
    ROS_INFO("geoyolo: local mapping answers again (%s)", healthSummary(h).c_str());
  } else if (h.resyncs > reported_health_.resyncs) {
    ROS_INFO("geoyolo: local mapping resynchronised from tracking's map (%s)", healthSummary(h).c_str());
  }
  if (h.lost) releaseHeldAck(true);
  reported_health_ = h;
  diagnostic_msgs::DiagnosticArray diag;
  diag.header.stamp = ros::Time::now();
  diagnostic_msgs::DiagnosticStatus st;
  st.name = ros::this_node::getName() + ": local mapping";
  st.hardware_id = "geoyolo";
  st.level = h.lost || lost_between ? diagnostic_msgs::DiagnosticStatus::ERROR
             : h.losses || h.resyncs ? diagnostic_msgs::DiagnosticStatus::WARN
                                     : diagnostic_msgs::DiagnosticStatus::OK;
  st.message = h.lost ? "not answering since keyframe " + std::to_string(h.waiting_since) + "; " + healthSummary(h)
                      : healthSummary(h);
  auto value = [&st](const std::string& k, const std::string& v) {
    diagnostic_msgs::KeyValue kv;
    kv.key = k;
    kv.value = v;
    st.values.push_back(kv);
  };
  value("keyframes sent", std::to_string(slam_->lastKeyFrameSent()));
  value("keyframes answered", std::to_string(slam_->lastKeyFrameAnswered()));
  value("losses", std::to_string(h.losses));
  value("resyncs", std::to_string(h.resyncs));
  value("seconds lost", std::to_string(h.lost_s));
  diag.status.push_back(st);
  diagnostics_pub_.publish(diag);
}

ros::SubscriberStatusCallback SlamRos::watchDetection(bool connect) {
  return [this, connect](const ros::SingleSubscriberPublisher& pub) {
    std::lock_guard<std::mutex> lock(replay_mutex_);
    if (connect) detection_feed_.back();
    else detection_feed_.left(pub.getSubscriberName());
    feed_pending_ = !dense_feed_.pending.empty() || !detection_feed_.pending.empty();
  };
}

void SlamRos::noteKeyframeImageSent() {
  std::lock_guard<std::mutex> lock(replay_mutex_);
  detection_feed_.sent = true;
}

void SlamRos::FeedWatch::left(const std::string& who) {
  if (sent && ros::ok()) pending = who;  // not while the graph shuts down
}

bool SlamRos::FeedWatch::confirm() {
  if (pending.empty()) return false;
  gone = pending;
  pending.clear();
  ++losses;
  return true;
}

void SlamRos::FeedWatch::back() {
  if (!sent) return;
  if (!gone.empty() || !pending.empty()) ++returns;
  gone.clear();
  pending.clear();
}

bool SlamRos::FeedWatch::status(diagnostic_msgs::DiagnosticStatus& st, const std::string& extra) {
  if (losses == 0) return false;  // nothing happened: no report
  st.name = ros::this_node::getName() + ": " + name;
  st.hardware_id = "geoyolo";
  // ERROR while it is gone, and once for a loss that began and ended
  // between two reports; WARN after.
  st.level = !gone.empty() || losses > reported ? diagnostic_msgs::DiagnosticStatus::ERROR
                                                : diagnostic_msgs::DiagnosticStatus::WARN;
  reported = losses;
  st.message = (!gone.empty() ? gone + " gone; " : std::string()) + "a subscriber left " + std::to_string(losses) +
               " time(s), " + std::to_string(returns) + " came back" + extra;
  return true;
}

void SlamRos::confirmFeedLosses() {
  if (!feed_pending_.load(std::memory_order_relaxed)) return;  // every frame: no lock unless a subscriber left
  std::lock_guard<std::mutex> lock(replay_mutex_);
  feed_pending_ = false;
  if (dense_feed_.confirm()) {
    ROS_WARN("geoyolo: %s left geoyolo/keyframe mid-run (the dense mapping node died?): the newest %zu keyframes are "
             "kept for it",
             dense_feed_.gone.c_str(), replay_.size());
  }
  if (detection_feed_.confirm()) {
    ROS_WARN("geoyolo: %s left the keyframe images mid-run (the detection node died?): keyframes go on without masks "
             "until one subscribes again",
             detection_feed_.gone.c_str());
  }
}

void SlamRos::reportFeeds() {
  diagnostic_msgs::DiagnosticArray diag;
  {
    std::lock_guard<std::mutex> lock(replay_mutex_);
    diagnostic_msgs::DiagnosticStatus st;
    if (dense_feed_.status(st, " and were re-sent " + std::to_string(replayed_) + " keyframes")) diag.status.push_back(st);
    if (detection_feed_.status(st, "")) diag.status.push_back(st);
  }
  if (diag.status.empty()) return;
  diag.header.stamp = ros::Time::now();
  diagnostics_pub_.publish(diag);
}

void SlamRos::replayKeyframes(const ros::SingleSubscriberPublisher& pub) {
  std::lock_guard<std::mutex> lock(replay_mutex_);
  keyframe_subscribed_ = true;
  dense_feed_.back();  // also without a replay (~dense_replay_keyframes 0)
  feed_pending_ = !dense_feed_.pending.empty() || !detection_feed_.pending.empty();
  if (replay_.empty()) return;  // at the start of the run, or no replay: nothing to catch up on
  // Their poses as the map has them now, not as they were sent.
  const std::map<uint64_t, Eigen::Isometry3d> poses = slam_->keyframePoses();
  for (const geoyolo_slam::DenseKeyframeConstPtr& m : replay_) {
    const auto it = poses.find(m->id);
    if (it == poses.end()) {
      pub.publish(m);
      continue;
    }
    geoyolo_slam::DenseKeyframe copy = *m;
    copy.pose = toPoseMsg(it->second);
    pub.publish(copy);
  }
  ++replays_;
  replayed_ += replay_.size();
  ROS_WARN("geoyolo: %s subscribed to geoyolo/keyframe mid-run (a dense mapping node restarted?): sent it the last "
           "%zu keyframes (%lu to %lu) again, with their current poses",
           pub.getSubscriberName().c_str(), replay_.size(), static_cast<unsigned long>(replay_.front()->id),
           static_cast<unsigned long>(replay_.back()->id));
}

void SlamRos::publishKeyframe(const tracking::TrackingResult& r, const ros::Time& stamp, const cv::Mat& bgr,
                              const cv::Mat& depth_m, const cv::Mat& labels) {
  bool keep = false;  // for a subscriber that comes back (it may be gone right now)
  {
    std::lock_guard<std::mutex> lock(replay_mutex_);
    keep = dense_replay_max_ > 0 && keyframe_subscribed_;
  }
  const bool want_kf = keep || keyframe_pub_.getNumSubscribers() > 0;
  const bool want_update = map_update_pub_ && map_update_pub_.getNumSubscribers() > 0;
  if (!want_kf && !want_update) return;
  std_msgs::Header header;
  header.stamp = stamp;
  header.frame_id = map_frame_;
  geoyolo_slam::DenseKeyframe kf_msg;
  geoyolo_slam::MapUpdate update;
  {
    std::lock_guard<std::mutex> lock(slam_->map().mutex());
    const map::KeyFramePtr kf = slam_->map().keyframeById(r.keyframe_id);
    if (!kf) return;
    if (want_kf) kf_msg = toDenseKeyframeMsg(kf->id(), r.T_wc, r.objects, header);
    if (want_update) update = toMapUpdateMsg(slam_->map(), kf.get(), header);
  }
  if (want_kf) {
    setKeyframeImages(kf_msg, bgr, depth_m, labels, compress_keyframes_);
    if (keep) {
      auto msg = boost::make_shared<geoyolo_slam::DenseKeyframe>(std::move(kf_msg));
      std::lock_guard<std::mutex> lock(replay_mutex_);
      dense_feed_.sent = true;
      replay_.push_back(msg);
      while (replay_.size() > dense_replay_max_) replay_.pop_front();
      keyframe_pub_.publish(msg);  // inside the lock: a replay never overtakes it
    } else {
      keyframe_pub_.publish(kf_msg);
      std::lock_guard<std::mutex> lock(replay_mutex_);
      dense_feed_.sent = true;
    }
  }
  if (want_update) map_update_pub_.publish(update);
}

void SlamRos::publishLoops() {
  std::vector<geoyolo_slam::LoopEvent> fresh;
  {
    std::lock_guard<std::mutex> lock(slam_->map().mutex());
    const auto& loops = slam_->loops();
    for (size_t k = loops_.size(); k < loops.size(); ++k) {
      fresh.push_back(ros_io::toLoopMsg(loops[k], slam_->map(), map_frame_,
                                        k < slam_->loopCorrections().size() && slam_->loopCorrections()[k].applied));
    }
  }
  for (auto& m : fresh) {
    ROS_INFO("geoyolo SLAM: loop: keyframe %lu sees keyframe %lu (%d inliers, %.3f m)%s",
             static_cast<unsigned long>(m.keyframe_id), static_cast<unsigned long>(m.candidate_id), m.inliers,
             m.correction_m, m.corrected ? ", corrected" : "");
    loops_.push_back(std::move(m));
    loop_pub_.publish(loops_.back());
  }
  if (!fresh.empty()) loop_marker_pub_.publish(ros_io::loopMarker(loops_, map_frame_));
}

void SlamRos::publishMapPoints(const ros::Time& stamp) {
  if (!points_pub_ || points_pub_.getNumSubscribers() == 0) return;
  std_msgs::Header header;
  header.stamp = stamp;
  header.frame_id = map_frame_;
  sensor_msgs::PointCloud2 cloud;
  {
    std::lock_guard<std::mutex> lock(slam_->map().mutex());
    cloud = mapPointsCloud(slam_->map(), header);
  }
  points_pub_.publish(cloud);
}

void SlamRos::publishTrackingImage(const sensor_msgs::ImageConstPtr& rgb, const cv::Mat& bgr, const std::string& state) {
  cv::Mat canvas = bgr.clone();
  {
    std::lock_guard<std::mutex> lock(slam_->map().mutex());
    const map::Frame& f = slam_->tracker().lastFrame();
    if (f.stamp == rgb->header.stamp.toSec()) {
      for (size_t i = 0; i < f.size(); ++i) {
        const bool matched = f.map_points[i] != nullptr;
        cv::circle(canvas, f.features.keypoints[i].pt, 3, matched ? cv::Scalar(0, 220, 0) : cv::Scalar(0, 140, 255), 1);
      }
    }
  }
  cv::putText(canvas, state, {10, 24}, cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(255, 255, 255), 2);
  image_pub_.publish(toImageMsg(canvas, "bgr8", rgb->header.stamp, rgb->header.frame_id));
}

bool SlamRos::onFinish(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  res.success = false;
  if (outputs_written_) {
    res.message = "the run has already ended: its outputs were written";
    return true;
  }
  if (output_dir_.empty() && save_map_path_.empty()) {
    res.message = "neither ~output_dir nor ~save_map is set: nothing to write, the run goes on";
    return true;
  }
  try {
    res.message = writeOutputs();
    res.success = true;
  } catch (const std::exception& e) {
    res.message = std::string("the run has ended, but its outputs were not all written: ") + e.what();
  }
  ROS_INFO("geoyolo: ~finish: %s", res.message.c_str());
  return true;
}

std::string SlamRos::writeOutputs() {
  if (outputs_written_ || !slam_) return "";
  outputs_written_ = true;
  pipeline_->flush();
  slam_->finish();
  const auto st = pipeline_->stats();
  if (mask_mode_ == "keyframes") {
    std::fprintf(stderr,
                 "geoyolo: %zu keyframes: %zu got their masks, %zu none (%zu of those masks came later and were "
                 "applied to tracking); %zu masks matched no keyframe%s%s\n",
                 st.keyframes, st.masks_applied, st.keyframes_without_masks, st.masks_after_release, st.masks_unmatched,
                 st.init_blind ? "; first map built without masks" : "",
                 st.restarts_blind ? "; a new map after a loss built without masks" : "");
  }
  {
    std::lock_guard<std::mutex> lock(replay_mutex_);
    if (replays_ > 0 || dense_feed_.losses > 0) {
      std::fprintf(stderr,
                   "geoyolo: dense feed: a subscriber left geoyolo/keyframe %zu time(s) mid-run; %zu joined mid-run and "
                   "were re-sent %zu keyframes%s\n",
                   dense_feed_.losses, replays_, replayed_,
                   dense_feed_.gone.empty() ? "" : (" (" + dense_feed_.gone + " gone)").c_str());
    }
    if (detection_feed_.losses > 0) {
      std::fprintf(stderr, "geoyolo: detection feed: a subscriber left the keyframe images %zu time(s) mid-run, %zu "
                           "came back%s\n",
                   detection_feed_.losses, detection_feed_.returns,
                   detection_feed_.gone.empty() ? "" : (" (" + detection_feed_.gone + " gone)").c_str());
    }
  }
  std::string summary;
  if (!save_map_path_.empty()) {
    try {
      const size_t bytes = slam_->saveMap(save_map_path_);
      char line[512];
      std::snprintf(line, sizeof line, "map saved to %s (%.1f MB)", save_map_path_.c_str(), bytes / 1e6);
      summary = line;
    } catch (const std::exception& e) {
      summary = std::string("the map was not saved: ") + e.what();
    }
    std::fprintf(stderr, "geoyolo: %s\n", summary.c_str());
  }
  if (output_dir_.empty()) return summary;
  namespace fs = std::filesystem;
  io::ensureDirectory(output_dir_);
  io::writeTumTrajectory((fs::path(output_dir_) / "trajectory.txt").string(), slam_->frameTrajectory());
  io::writeTumTrajectory((fs::path(output_dir_) / "keyframe_trajectory.txt").string(), slam_->keyframeTrajectory());
  io::writeFileAtomically((fs::path(output_dir_) / "timing.csv").string(), slam_->timing().csv());
  slam_->writeMapPoints((fs::path(output_dir_) / "map_points.ply").string());
  char line[1024];
  std::snprintf(line, sizeof line, "%zu frames (%zu lost, %zu relocalizations, %zu new maps)%s%s; trajectories and "
                "timing.csv written to %s", frames_, slam_->tracker().framesLost(), slam_->tracker().relocalizations(),
                slam_->tracker().restarts(), remote_ ? "; local mapping " : "",
                remote_ ? healthSummary(slam_->remoteMappingHealth()).c_str() : "", output_dir_.c_str());
  std::fprintf(stderr, "geoyolo: %s\n", line);
  return summary.empty() ? line : summary + "; " + line;
}

}  // namespace geoyolo::ros_io
