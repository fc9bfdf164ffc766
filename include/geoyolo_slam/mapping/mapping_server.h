// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/common/timing.h"
#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/mapping/local_mapper.h"
#include "geoyolo_slam/mapping/loop_correction.h"
#include "geoyolo_slam/mapping/loop_detector.h"
#include "geoyolo_slam/mapping/map_sync.h"

namespace geoyolo::mapping {

/// Local mapping with its own map replica: the core of the local_mapping
/// node. Takes tracking's keyframe packets in order and answers each with
/// the update tracking applies to its replica (map/map_sync.h). Points it
/// creates get even ids, tracking's are odd.
///
/// Not thread-safe by itself: one caller (the node's callback) at a time;
/// the map's lock guards readers such as a map-points publisher.
class MappingServer {
 public:
  MappingServer(const camera::PinholeCamera& cam, const features::OrbParams& orb, const LocalMappingParams& params,
                TimingLog* timing = nullptr);

  /// Throws geoyolo::Error for a packet that does not fit (the map is left
  /// as it was before it, the keyframe is not inserted).
  MapUpdatePacket process(const KeyFramePacket& packet);

  /// Starts again from tracking's whole replica (a local mapping node that
  /// was restarted mid-run, or that missed a keyframe): what this server
  /// held is dropped, and the keyframes after the snapshot's newest are
  /// answered as usual. Throws geoyolo::Error on a bad snapshot (the server
  /// is then empty and answers nothing until a good one).
  void load(const MapSnapshot& snapshot);
  /// The newest keyframe processed or loaded: a packet after it must be the
  /// next one (keyframe ids have no gaps), else this server missed one.
  uint64_t lastKeyFrame() const { return last_id_; }
  /// Whether `packet_id` can be answered: it follows lastKeyFrame() (or is
  /// the first keyframe of a run). Else a snapshot is needed first.
  bool follows(uint64_t packet_id) const { return packet_id == last_id_ + 1; }

  map::Map& map() { return *map_; }
  const LocalMapper& localMapper() const { return *mapper_; }
  const features::ScaleInfo& scales() const { return scales_; }
  size_t keyframes() const { return processed_; }
  size_t loads() const { return loads_; }
  /// Loop detection after each keyframe (LoopDetector), on this replica,
  /// and with params.correct the correction (correctLoop). The map update
  /// that answers the keyframe then carries the whole map: every keyframe's
  /// pose and associations, every point, the fused points with their
  /// survivors. Call before the first keyframe.
  void enableLoopDetection(std::shared_ptr<const place::Vocabulary> vocabulary, const LoopParams& params);
  /// Loops found since the last call.
  std::vector<LoopEvent> takeLoops() { return std::exchange(loops_, {}); }
  /// The corrections made, one per loop when params.correct (in order);
  /// read them under the map's lock while a global BA may run.
  const std::vector<LoopCorrectionStats>& corrections() const { return corrections_; }
  /// Waits for a global BA in its own thread (LoopParams::global_ba_thread)
  /// to end; its result goes out with the next update, as a whole map.
  void waitForGlobalBa() {
    if (global_ba_) global_ba_->wait();
  }

 private:
  void reset();
  camera::PinholeCamera cam_;
  features::ScaleInfo scales_;
  LocalMappingParams params_;
  TimingLog* timing_;
  std::unique_ptr<map::Map> map_;
  std::unique_ptr<LocalMapper> mapper_;
  std::shared_ptr<const place::Vocabulary> vocabulary_;
  LoopParams loop_params_;
  std::unique_ptr<LoopDetector> loop_detector_;
  std::vector<LoopEvent> loops_;
  std::vector<LoopCorrectionStats> corrections_;
  std::vector<std::pair<uint64_t, uint64_t>> loop_edges_;
  bool whole_map_update_ = false;  ///< a loop was corrected: the next update carries the whole map
  void startLoopDetection();  ///< a fresh detector on the current map, its keyframes indexed
  std::vector<ErasedPoint> erased_;
  std::unordered_map<uint64_t, uint64_t> replaced_;  ///< fused point id -> survivor id
  /// (keyframe, fused point id) in the order they were recorded: a fusion is
  /// forgotten kForgetFusionsAfter keyframes later, when tracking has long
  /// applied it, so that the record stays bounded on long runs.
  std::deque<std::pair<uint64_t, uint64_t>> fusion_order_;
  static constexpr uint64_t kForgetFusionsAfter = 100;
  std::unordered_set<uint64_t> reported_bad_;
  uint64_t last_id_ = 0;
  size_t processed_ = 0, loads_ = 0;
  /// The global BA after a loop when LoopParams::global_ba_thread; last, so
  /// that it is stopped before the map goes.
  std::unique_ptr<GlobalBaThread> global_ba_;
};

/// A MappingServer on its own thread: keyframe packets queue up and are
/// answered in order through `sink` (from the worker thread), as the
/// local_mapping node does beside the tracking node. For the runner and the
/// benchmarks; a refused packet is counted and skipped.
class MappingWorker {
 public:
  using UpdateSink = std::function<void(const MapUpdatePacket&)>;
  MappingWorker(MappingServer& server, UpdateSink sink);
  ~MappingWorker();  ///< answers what is queued, then joins
  void submit(KeyFramePacket packet);
  /// Blocks until every packet submitted so far is answered.
  void drain();
  size_t refused() const { return refused_.load(); }

 private:
  void run();
  MappingServer& server_;
  UpdateSink sink_;
  std::mutex mutex_;
  std::condition_variable cv_, drained_cv_;
  std::deque<KeyFramePacket> queue_;
  bool busy_ = false, stopping_ = false;
  std::atomic<size_t> refused_{0};
  std::thread thread_;
};

}  // namespace geoyolo::mapping
