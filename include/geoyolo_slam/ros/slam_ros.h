// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <diagnostic_msgs/DiagnosticStatus.h>
#include <geometry_msgs/PoseStamped.h>
#include <message_filters/subscriber.h>
#include <message_filters/sync_policies/approximate_time.h>
#include <message_filters/synchronizer.h>
#include <nav_msgs/Path.h>
#include <geoyolo_slam/LoopEvent.h>
#include <ros/ros.h>
#include <sensor_msgs/Image.h>
#include <tf2_ros/transform_broadcaster.h>
#include <geoyolo_slam/DenseKeyframe.h>
#include <geoyolo_slam/GetMapSnapshot.h>
#include <geoyolo_slam/SaveMap.h>
#include <geoyolo_slam/MapUpdate.h>
#include <geoyolo_slam/ObjectMasks.h>
#include <std_msgs/Header.h>
#include <std_srvs/Trigger.h>

#include <atomic>
#include <deque>
#include <mutex>

#include <memory>
#include <string>

#include "geoyolo_slam/system/frame_pipeline.h"
#include "geoyolo_slam/system/slam_system.h"

namespace geoyolo::ros_io {

/// The ROS face of the SLAM core (tracking + local mapping in one process,
/// or tracking alone with ~mapping_mode:=remote beside a local_mapping node):
/// subscribes rgb + depth through an approximate-time synchronizer and
/// publishes the pose (stamped with the image stamp), tf map -> camera, the
/// path, the tracking state and image, the sparse map and a per-frame
/// acknowledgement for lockstep players. Writes trajectories and timings to
/// ~output_dir on shutdown (Ctrl-C included).
///
/// Threading: callbacks run in the node's (or nodelet manager's) callback
/// thread; local mapping runs in its own thread unless ~mapping_mode is
/// lockstep.
class SlamRos {
 public:
  /// Throws geoyolo::Error (with the parameter named) on a bad configuration.
  SlamRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~SlamRos();

  /// Ends the run and writes outputs now (idempotent; also done by the
  /// destructor and by the ~finish service): local mapping stops, every
  /// frame is posed again against the final map, and trajectory.txt,
  /// keyframe_trajectory.txt, timing.csv and map_points.ply go to
  /// ~output_dir (the map to ~save_map). Returns what was written, in a line.
  std::string writeOutputs();

 private:
  using SyncPolicy = message_filters::sync_policies::ApproximateTime<sensor_msgs::Image, sensor_msgs::Image>;
  void onFrame(const sensor_msgs::ImageConstPtr& rgb, const sensor_msgs::ImageConstPtr& depth);
  void onFrameWithMasks(const sensor_msgs::ImageConstPtr& rgb, const sensor_msgs::ImageConstPtr& depth,
                        const geoyolo_slam::ObjectMasksConstPtr& masks);
  void publishMapPoints(const ros::Time& stamp);
  void publishKeyframe(const tracking::TrackingResult& r, const ros::Time& stamp, const cv::Mat& bgr,
                       const cv::Mat& depth_m, const cv::Mat& labels);
  void publishTrackingImage(const sensor_msgs::ImageConstPtr& rgb, const cv::Mat& bgr, const std::string& state);
  void onMapUpdate(const geoyolo_slam::MapUpdateConstPtr& msg);

  // ~mapping_mode:=remote: this node is the tracking node. Keyframes go to
  // the local_mapping node on geoyolo/tracking/keyframe, its answers come
  // back on geoyolo/map_update and update the map replica. With
  // ~remote_lockstep the acknowledgement of a keyframe's frame waits for the
  // answer (the lockstep player then waits too).
  //
  // Health (~mapping_timeout_s, 5 s): local mapping that answers nothing for
  // that long while keyframes wait counts as lost. Tracking then goes on
  // alone on its replica (keyframes made and sent, nothing waits for their
  // answers), says so in its log and on /diagnostics, and a restarted
  // local_mapping node (respawn) asks for the whole replica on
  // geoyolo/tracking/map_snapshot and carries on from it.
  bool remote_ = false, remote_lockstep_ = false;
  ros::Publisher remote_keyframe_pub_, diagnostics_pub_;
  ros::Subscriber map_update_sub_;
  ros::ServiceServer snapshot_srv_;
  ros::ServiceServer save_map_srv_;
  std::string save_map_path_;  ///< ~save_map: written at shutdown (and by the service's default)
  ros::WallTimer health_timer_;
  system::SlamSystem::RemoteMappingHealth reported_health_;
  std::mutex remote_mutex_;
  std_msgs::Header held_ack_;
  uint64_t held_ack_keyframe_ = 0;
  bool onSnapshotRequest(geoyolo_slam::GetMapSnapshot::Request& req, geoyolo_slam::GetMapSnapshot::Response& res);
  bool onSaveMap(geoyolo_slam::SaveMap::Request& req, geoyolo_slam::SaveMap::Response& res);
  // ~finish (std_srvs/Trigger): the end of a run without stopping the node
  // (a bag played to its end, a scripted benchmark): writeOutputs, then
  // frames and masks that still come are dropped with a warning. Refused,
  // and the run goes on, when neither ~output_dir nor ~save_map is set.
  ros::ServiceServer finish_srv_;
  bool onFinish(std_srvs::Trigger::Request& req, std_srvs::Trigger::Response& res);
  size_t after_finish_ = 0;  ///< frames dropped after ~finish
  void checkMappingHealth();
  void releaseHeldAck(bool lost);
  std::string healthSummary(const system::SlamSystem::RemoteMappingHealth& h) const;

  ros::NodeHandle nh_, pnh_;
  std::unique_ptr<system::SlamSystem> slam_;
  system::SlamConfig config_;
  std::string map_frame_, camera_frame_, output_dir_;
  double depth_factor_16u_ = 1000.0;
  double map_points_period_s_ = 1.0;
  bool publish_image_ = true;
  bool compress_keyframes_ = false;  ///< ~keyframe_images:=compressed: JPEG / PNG on geoyolo/keyframe
  // ~segment_jpeg: keyframe images to the detection node as JPEG on
  // geoyolo/keyframe_image/compressed (default: raw on geoyolo/keyframe_image).
  bool outputs_written_ = false;

  message_filters::Subscriber<sensor_msgs::Image> rgb_sub_, depth_sub_;
  std::unique_ptr<message_filters::Synchronizer<SyncPolicy>> sync_;
  // ~masks: none | sync (every frame waits for its masks: lockstep with
  // masks on every frame) | keyframes (real time: frames never wait; each
  // keyframe's image goes out on geoyolo/keyframe_image, the detection node
  // (~keyframes_only) answers, and the pipeline applies the masks to that
  // keyframe late; its keyframe message waits for them, at most
  // ~keyframe_masks_timeout_frames frames). Masks are paired by their exact
  // stamp (the detection node copies the image header); in sync mode a frame
  // whose masks have not arrived yet waits in pending_ (bounded).
  std::string mask_mode_ = "none";
  std::unique_ptr<system::FramePipeline> pipeline_;
  sensor_msgs::ImageConstPtr current_rgb_;  ///< the frame being tracked (its message is the keyframe image)
  int keyframe_masks_timeout_frames_ = 30;
  ros::Publisher keyframe_image_pub_;
  void onKeyframeMasks(const geoyolo_slam::ObjectMasksConstPtr& masks);
  void onMasks(const geoyolo_slam::ObjectMasksConstPtr& masks);
  ros::Subscriber masks_sub_;
  std::mutex cache_mutex_;
  std::deque<geoyolo_slam::ObjectMasksConstPtr> masks_cache_;
  std::deque<std::pair<sensor_msgs::ImageConstPtr, sensor_msgs::ImageConstPtr>> pending_;
  ros::Publisher pose_pub_, path_pub_, state_pub_, image_pub_, points_pub_, ack_pub_, keyframe_pub_, map_update_pub_;
  /// One SLAM node (local mapping in it): its loops, published as they come.
  ros::Publisher loop_pub_, loop_marker_pub_;
  std::vector<geoyolo_slam::LoopEvent> loops_;
  void publishLoops();
  // The newest keyframes sent on geoyolo/keyframe (~dense_replay_keyframes,
  // 30; 0: none), kept once anyone has subscribed, for a subscriber that
  // connects mid-run: a dense mapping node respawned after a crash is re-fed
  // from them (with their current poses) instead of starting empty.
  void replayKeyframes(const ros::SingleSubscriberPublisher& pub);
  // A node fed by this one that leaves mid-run (its subscriber goes while
  // frames still come) is reported on /diagnostics: "dense feed"
  // (geoyolo/keyframe) and "detection feed" (the keyframe images), ERROR
  // while it is gone, WARN once one came back, so that the player's
  // run_state and the panel show a node that died. Under replay_mutex_.
  struct FeedWatch {
    std::string name;
    bool sent = false;     ///< something went out: a subscriber leaving now is mid-run
    std::string pending;   ///< left, not yet confirmed by a later frame (at the end nodes stop in any order)
    std::string gone;      ///< the subscriber that left, until one comes back
    size_t losses = 0, reported = 0, returns = 0;
    void left(const std::string& who);
    bool confirm();  ///< a frame came after it left: now a loss
    void back();     ///< a subscriber connected
    bool status(diagnostic_msgs::DiagnosticStatus& st, const std::string& extra);
  };
  FeedWatch dense_feed_{"dense feed"}, detection_feed_{"detection feed"};
  std::atomic<bool> feed_pending_{false};  ///< a FeedWatch has a pending loss (read per frame without the lock)
  ros::SubscriberStatusCallback watchDetection(bool connect);
  void noteKeyframeImageSent();
  void confirmFeedLosses();
  void reportFeeds();
  ros::WallTimer feed_timer_;
  std::mutex replay_mutex_;
  size_t dense_replay_max_ = 30, replays_ = 0, replayed_ = 0;
  bool keyframe_subscribed_ = false;
  std::deque<geoyolo_slam::DenseKeyframeConstPtr> replay_;
  tf2_ros::TransformBroadcaster tf_;
  nav_msgs::Path path_;
  ros::Time last_points_pub_;
  double last_stamp_ = -1;
  size_t frames_ = 0, out_of_order_ = 0;
};

}  // namespace geoyolo::ros_io
