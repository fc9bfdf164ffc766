// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/mapping/mapping_server.h"

#include <algorithm>
#include <cstdio>
#include <mutex>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::mapping {

MappingServer::MappingServer(const camera::PinholeCamera& cam, const features::OrbParams& orb,
                             const LocalMappingParams& params, TimingLog* timing)
    : cam_(cam), scales_(features::OrbExtractor(orb).scaleInfo()), params_(params), timing_(timing) {
  reset();
}

void MappingServer::reset() {
  global_ba_.reset();  // aborted: it works on the map about to go
  mapper_.reset();
  map_ = std::make_unique<map::Map>();
  map_->setMapPointIds(2, 2);
  mapper_ = std::make_unique<LocalMapper>(*map_, cam_, scales_, params_, timing_);
  mapper_->setErasedLog(&erased_);
  erased_.clear();
  replaced_.clear();
  fusion_order_.clear();
  reported_bad_.clear();
  loop_edges_.clear();
  whole_map_update_ = false;
  last_id_ = 0;
  startLoopDetection();
}

void MappingServer::enableLoopDetection(std::shared_ptr<const place::Vocabulary> vocabulary, const LoopParams& params) {
  vocabulary_ = std::move(vocabulary);
  loop_params_ = params;
  startLoopDetection();
}

void MappingServer::startLoopDetection() {
  loop_detector_.reset();
  if (!vocabulary_ || vocabulary_->empty() || !loop_params_.enabled || !mapper_) return;
  loop_detector_ = std::make_unique<LoopDetector>(vocabulary_, cam_, scales_, loop_params_, timing_);
  global_ba_.reset();
  if (loop_params_.correct && loop_params_.global_ba && loop_params_.global_ba_thread) {
    global_ba_ = std::make_unique<GlobalBaThread>(*map_, cam_, scales_, timing_);
  }
  {
    std::lock_guard<std::mutex> lock(map_->mutex());
    for (const map::KeyFramePtr& kf : map_->keyframes()) loop_detector_->add(*kf);  // a loaded snapshot's
  }
  mapper_->setKeyFrameDone([this](const map::KeyFramePtr& kf) {
    if (!loop_detector_) return;
    bool corrected = false;  // this keyframe's loop, not an earlier one whose update is still due
    {
      std::lock_guard<std::mutex> lock(map_->mutex());
      auto loop = loop_detector_->process(kf, *map_);
      if (!loop) return;
      if (loop_params_.correct) {
        if (global_ba_) global_ba_->requestAbort();  // its result predates this correction
        corrections_.push_back(correctLoop(*loop, *map_, cam_, scales_, loop_edges_, timing_, &erased_));
        corrected = corrections_.back().applied;
        whole_map_update_ = whole_map_update_ || corrected;
      }
      loops_.push_back(std::move(*loop));
    }
    // The update that answers this keyframe carries the whole map: the
    // global BA's poses and points too.
    if (corrected && global_ba_) {
      // Beside local mapping; the update after it ends carries the whole map.
      size_t index = 0;
      {
        std::lock_guard<std::mutex> lock(map_->mutex());
        index = corrections_.size() - 1;
      }
      global_ba_->start(params_.ba, loop_params_.global_ba_max_keyframes, loop_params_.global_ba_factors,
                        [this, index](int iterations) {
                          std::lock_guard<std::mutex> lock(map_->mutex());
                          corrections_[index].global_ba_iterations = iterations;
                          whole_map_update_ = true;
                        });
    } else if (corrected && loop_params_.global_ba) {
      corrections_.back().global_ba_iterations =
          globalBundleAdjustmentAfterLoop(*map_, cam_, scales_, params_.ba, loop_params_.global_ba_max_keyframes,
                                          loop_params_.global_ba_factors, timing_);
    }
  });
}

void MappingServer::load(const MapSnapshot& snapshot) {
  reset();
  try {
    std::lock_guard<std::mutex> lock(map_->mutex());
    loadMapSnapshot(snapshot, *map_, cam_);
  } catch (...) {
    reset();
    throw;
  }
  startLoopDetection();  // its keyframes into the detector's database
  uint64_t next_even = 2;
  for (const PointState& p : snapshot.points) next_even = std::max(next_even, (p.id + 2) & ~uint64_t{1});
  map_->setMapPointIds(next_even, 2);
  // Culled keyframes were already reported to tracking (it sent them culled).
  for (size_t k = 0; k < snapshot.keyframes.size(); ++k) {
    if (snapshot.graph[k].culled) reported_bad_.insert(snapshot.keyframes[k].id);
  }
  last_id_ = snapshot.newestKeyFrame();
  ++loads_;
}

MapUpdatePacket MappingServer::process(const KeyFramePacket& packet) {
  if (packet.id <= last_id_) {
    throw Error("keyframe " + std::to_string(packet.id) + " is not newer than keyframe " + std::to_string(last_id_));
  }
  map::KeyFramePtr kf;
  {
    std::lock_guard<std::mutex> lock(map_->mutex());
    kf = unpackKeyFrame(packet, *map_, cam_, scales_, replaced_);
  }
  last_id_ = packet.id;
  erased_.clear();
  mapper_->processKeyFrame(kf);
  ++processed_;
  std::lock_guard<std::mutex> lock(map_->mutex());
  // Remember fusions so that later keyframes naming a fused point find its
  // survivor (tracking may have matched it before it heard of the fusion).
  for (const ErasedPoint& e : erased_) {
    if (!e.replacement) continue;
    replaced_[e.id] = e.replacement;
    fusion_order_.emplace_back(packet.id, e.id);
  }
  while (!fusion_order_.empty() && fusion_order_.front().first + kForgetFusionsAfter < packet.id) {
    replaced_.erase(fusion_order_.front().second);
    fusion_order_.pop_front();
  }
  MapUpdatePacket update = collectMapUpdate(*map_, *kf, erased_, reported_bad_, whole_map_update_);
  whole_map_update_ = false;
  return update;
}

MappingWorker::MappingWorker(MappingServer& server, UpdateSink sink)
    : server_(server), sink_(std::move(sink)), thread_(&MappingWorker::run, this) {}

MappingWorker::~MappingWorker() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void MappingWorker::submit(KeyFramePacket packet) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(packet));
  }
  cv_.notify_one();
}

void MappingWorker::drain() {
  std::unique_lock<std::mutex> lock(mutex_);
  drained_cv_.wait(lock, [this] { return queue_.empty() && !busy_; });
}

void MappingWorker::run() {
  for (;;) {
    KeyFramePacket packet;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping, all answered
      packet = std::move(queue_.front());
      queue_.pop_front();
      busy_ = true;
    }
    try {
      sink_(server_.process(packet));
    } catch (const std::exception& e) {
      if (++refused_ <= 5) std::fprintf(stderr, "geoyolo: local mapping refused keyframe %lu: %s\n",
                                        static_cast<unsigned long>(packet.id), e.what());
    }
    std::lock_guard<std::mutex> lock(mutex_);
    busy_ = false;
    if (queue_.empty()) drained_cv_.notify_all();
  }
}

}  // namespace geoyolo::mapping
