// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/system/slam_system.h"

#include <algorithm>
#include <cstdio>
#include <cstring>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/atomic_file.h"
#include "geoyolo_slam/mapping/map_file.h"

namespace geoyolo::system {

SlamSystem::SlamSystem(const SlamConfig& config, MappingMode mode)
    : config_(config), mode_(mode), camera_(config.camera) {
  tracker_ = std::make_unique<tracking::Tracker>(map_, camera_, config_.orb, config_.tracking, &timing_);
  std::shared_ptr<const place::Vocabulary> vocabulary;
  if (!config_.vocabulary.empty()) {
    vocabulary = std::make_shared<const place::Vocabulary>(place::Vocabulary::load(config_.vocabulary));
    tracker_->setVocabulary(vocabulary);
    vocabulary_checksum_ = vocabulary->checksum();
  } else if (!config_.vocabulary_note.empty()) {
    std::fprintf(stderr, "geoyolo: no place recognition: %s; relocalization tries the %d newest keyframes only\n",
                 config_.vocabulary_note.c_str(), config_.tracking.relocalization_candidates);
  }
  if (mode_ == MappingMode::kRemote) {
    map_.setMapPointIds(1, 2);  // local mapping's are even
    tracker_->setRecordCheckedKeyFrames(true);
    tracker_->setKeyFrameSink([this](const map::KeyFramePtr& kf) { sendKeyFrame(kf); },
                              [this]() -> size_t {
                                if (remoteMappingWaited()) {
                                  const uint64_t sent = last_sent_.load(), answered = last_answered_.load();
                                  return sent > answered ? sent - answered : 0;  // a snapshot may run ahead
                                }
                                const bool busy = remote_lockstep_ &&
                                                  frames_ < last_keyframe_frame_ + static_cast<size_t>(
                                                                config_.tracking.lockstep_mapping_busy_frames);
                                return busy ? 1 : 0;
                              });
    return;
  }
  mapper_ = std::make_unique<mapping::LocalMapper>(map_, camera_, tracker_->scales(), config_.mapping, &timing_);
  if (vocabulary && config_.loop.enabled) {
    loop_detector_ = std::make_unique<mapping::LoopDetector>(vocabulary, camera_, tracker_->scales(), config_.loop, &timing_);
  }
  if (loop_detector_ && mode_ == MappingMode::kThreaded && config_.loop.correct && config_.loop.global_ba &&
      config_.loop.global_ba_thread) {
    global_ba_ = std::make_unique<mapping::GlobalBaThread>(map_, camera_, tracker_->scales(), &timing_);
  }
  if (loop_detector_ || mode_ == MappingMode::kThreaded) {
    mapper_->setKeyFrameDone([this](const map::KeyFramePtr& kf) {
      const bool corrected = [&] {
        std::lock_guard<std::mutex> lock(map_.mutex());
        // Threaded: the frames tracked while local mapping worked on kf (in
        // lockstep there are none).
        if (mode_ == MappingMode::kThreaded) tracker_->refineRecentFrames(kf->frameId());
        if (!loop_detector_) return false;
        auto loop = loop_detector_->process(kf, map_);
        if (!loop) return false;
        bool applied = false;
        if (config_.loop.correct) {
          if (global_ba_) global_ba_->requestAbort();  // its result predates this correction
          corrections_.push_back(mapping::correctLoop(*loop, map_, camera_, tracker_->scales(), loop_edges_, &timing_));
          applied = corrections_.back().applied;
        }
        loops_.push_back(std::move(*loop));
        return applied;
      }();
      // It takes the map's lock itself (not while it solves).
      if (corrected && global_ba_) {
        size_t index = 0;
        {
          std::lock_guard<std::mutex> lock(map_.mutex());
          index = corrections_.size() - 1;
        }
        global_ba_->start(config_.mapping.ba, config_.loop.global_ba_max_keyframes, config_.loop.global_ba_factors,
                          [this, index](int iterations) {
                            std::lock_guard<std::mutex> lock(map_.mutex());
                            corrections_[index].global_ba_iterations = iterations;
                          });
      } else if (corrected && config_.loop.global_ba) {
        const int iterations = mapping::globalBundleAdjustmentAfterLoop(
            map_, camera_, tracker_->scales(), config_.mapping.ba, config_.loop.global_ba_max_keyframes,
            config_.loop.global_ba_factors, &timing_);
        std::lock_guard<std::mutex> lock(map_.mutex());  // as corrections_ grows
        corrections_.back().global_ba_iterations = iterations;
      }
    });
  }
  if (mode_ == MappingMode::kThreaded) {
    mapper_->start();
    tracker_->setKeyFrameSink([this](const map::KeyFramePtr& kf) { mapper_->enqueue(kf); },
                              [this]() -> size_t { return mapper_->idle() ? 0 : mapper_->queued() + 1; });
  } else {
    tracker_->setKeyFrameSink(
        [this](const map::KeyFramePtr& kf) {
          last_keyframe_frame_ = frames_;
          mapper_->processKeyFrame(kf);
        },
        [this]() -> size_t {
          return frames_ < last_keyframe_frame_ + static_cast<size_t>(config_.tracking.lockstep_mapping_busy_frames);
        });
  }
}

SlamSystem::~SlamSystem() { finish(); }

tracking::TrackingResult SlamSystem::processFrame(const cv::Mat& bgr, const cv::Mat& depth_m, double stamp,
                                                  const detection::Segmentation* masks) {
  ++frames_;
  return tracker_->track(bgr, depth_m, stamp, masks);
}

void SlamSystem::finish() {
  if (mapper_) mapper_->stop();
  if (global_ba_) global_ba_->wait();  // its result belongs to the run's map
  // The trajectory's frames against the map as it ends (a second call finds
  // none left to pose).
  std::lock_guard<std::mutex> lock(map_.mutex());
  tracker_->refineAllFrames();
}

uint64_t SlamSystem::addKeyFrameMasks(double stamp, const detection::Segmentation& masks,
                                      std::vector<map::TrackedObject>* objects) {
  const uint64_t id = tracker_->applyKeyFrameMasks(stamp, masks, objects);
  if (id != 0 && mode_ == MappingMode::kRemote) {
    std::lock_guard<std::mutex> lock(map_.mutex());
    late_masks_.push_back(id);  // its points' beliefs go out with the next packet
  }
  return id;
}

size_t SlamSystem::saveMap(const std::string& path) {
  mapping::MapSnapshot snapshot;
  {
    std::lock_guard<std::mutex> lock(map_.mutex());
    snapshot = mapping::takeMapSnapshot(map_);
  }
  if (snapshot.keyframes.empty()) throw Error(path + ": no map to save (tracking never started one)");
  return mapping::saveMapFile(path, mapping::mapFileHeader(config_.camera, tracker_->scales(), vocabulary_checksum_),
                              snapshot);
}

SlamSystem::LoadedMap SlamSystem::loadMap(const std::string& path, bool localization_only) {
  mapping::MapFile file = mapping::loadMapFile(path);
  LoadedMap loaded;
  loaded.note = mapping::checkMapFileCompatible(
      file.header, mapping::mapFileHeader(config_.camera, tracker_->scales(), vocabulary_checksum_), path);
  loaded.bytes = file.bytes;
  loaded.points = file.snapshot.points.size();
  {
    std::lock_guard<std::mutex> lock(map_.mutex());
    if (!map_.allKeyFrames().empty()) throw Error(path + ": a map can only be loaded before the first frame");
    try {
      mapping::loadMapSnapshot(file.snapshot, map_, camera_);
    } catch (const Error& e) {
      throw Error(path + ": " + e.what());
    }
    uint64_t last_point = 0;
    for (const mapping::PointState& p : file.snapshot.points) last_point = std::max(last_point, p.id);
    map_.continueIdsAfter(file.snapshot.newestKeyFrame(), last_point);
    if (loop_detector_) {
      for (const map::KeyFramePtr& kf : map_.keyframes()) loop_detector_->add(*kf);
    }
  }
  // The map is not empty now: a failure here would leave it half adopted.
  loaded.keyframes = tracker_->adoptLoadedMap();
  tracker_->setLocalizationOnly(localization_only);
  if (mode_ == MappingMode::kRemote) {
    // Local mapping has none of it: it loads mapSnapshot() (the
    // local_mapping node does when the first keyframe does not follow the
    // ones it knows), and nothing in it waits for an answer.
    last_sent_ = std::max(last_sent_.load(), file.snapshot.newestKeyFrame());
    noteAnswer(file.snapshot.newestKeyFrame());
  }
  return loaded;
}

void SlamSystem::setRemoteMapping(RemoteSink sink, bool lockstep) {
  if (mode_ != MappingMode::kRemote) throw Error("setRemoteMapping needs MappingMode::kRemote");
  remote_sink_ = std::move(sink);
  remote_lockstep_ = lockstep;
}

void SlamSystem::sendKeyFrame(const map::KeyFramePtr& kf) {
  last_keyframe_frame_ = frames_;
  mapping::KeyFramePacket packet;
  {
    ScopedTimer t(&timing_, "tracking.keyframe_packet");
    std::lock_guard<std::mutex> lock(map_.mutex());
    // What local mapping's insertion does, done on the replica at once.
    mapping::connectKeyFrame(kf, tracker_->scales());
    // So do those of keyframes judged from another keyframe's masks.
    for (uint64_t id : tracker_->takeCheckedKeyFrames()) late_masks_.push_back(id);
    packet = mapping::packKeyFrame(*kf, map_, last_packet_frame_, late_masks_);
    late_masks_.clear();
    last_packet_frame_ = kf->frameId();
  }
  {
    std::lock_guard<std::mutex> lock(health_mutex_);
    if (!waiting_) waiting_since_ = std::chrono::steady_clock::now();
    waiting_ = true;
  }
  last_sent_ = kf->id();
  if (remote_sink_) remote_sink_(packet);
}

void SlamSystem::setRemoteMappingTimeout(double seconds) {
  std::lock_guard<std::mutex> lock(health_mutex_);
  remote_timeout_s_ = std::max(seconds, 0.0);
}

bool SlamSystem::remoteMappingWaited() {
  if (last_answered_.load() >= last_sent_.load()) return false;
  return !remoteMappingHealth().lost;
}

SlamSystem::RemoteMappingHealth SlamSystem::remoteMappingHealth() {
  std::lock_guard<std::mutex> lock(health_mutex_);
  const auto now = std::chrono::steady_clock::now();
  if (!health_.lost && waiting_ && remote_timeout_s_ > 0 &&
      std::chrono::duration<double>(now - waiting_since_).count() > remote_timeout_s_) {
    health_.lost = true;
    ++health_.losses;
    health_.waiting_since = last_answered_.load() + 1;
    lost_at_ = now;
  }
  RemoteMappingHealth h = health_;
  if (h.lost) h.lost_s += std::chrono::duration<double>(now - lost_at_).count();
  return h;
}

void SlamSystem::noteAnswer(uint64_t answered) {
  std::lock_guard<std::mutex> lock(health_mutex_);
  if (answered > last_answered_.load()) last_answered_ = answered;
  // Any answer is progress: the deadline starts again for what still waits.
  waiting_ = last_answered_.load() < last_sent_.load();
  waiting_since_ = std::chrono::steady_clock::now();
  if (health_.lost) {
    health_.lost = false;
    health_.lost_s += std::chrono::duration<double>(waiting_since_ - lost_at_).count();
  }
}

mapping::MapSnapshot SlamSystem::mapSnapshot() {
  if (mode_ != MappingMode::kRemote) throw Error("mapSnapshot needs MappingMode::kRemote");
  mapping::MapSnapshot snap;
  {
    ScopedTimer t(&timing_, "tracking.map_snapshot");
    std::lock_guard<std::mutex> lock(map_.mutex());
    snap = mapping::takeMapSnapshot(map_);
  }
  {
    std::lock_guard<std::mutex> lock(health_mutex_);
    ++health_.resyncs;
  }
  last_sent_ = std::max(last_sent_.load(), snap.newestKeyFrame());
  noteAnswer(snap.newestKeyFrame());
  return snap;
}

size_t SlamSystem::applyMapUpdate(const mapping::MapUpdatePacket& update) {
  if (mode_ != MappingMode::kRemote) throw Error("applyMapUpdate needs MappingMode::kRemote");
  size_t n = 0;
  {
    ScopedTimer t(&timing_, "tracking.apply_map_update");
    std::lock_guard<std::mutex> lock(map_.mutex());
    n = mapping::applyMapUpdate(update, map_);
    // The frames tracked while local mapping worked on this keyframe.
    if (const map::KeyFramePtr kf = map_.keyframeById(update.keyframe_id)) tracker_->refineRecentFrames(kf->frameId());
  }
  noteAnswer(update.keyframe_id);
  return n;
}

io::Trajectory SlamSystem::frameTrajectory() {
  std::lock_guard<std::mutex> lock(map_.mutex());
  return tracker_->frameTrajectory();
}

io::Trajectory SlamSystem::keyframeTrajectory() {
  std::lock_guard<std::mutex> lock(map_.mutex());
  return tracker_->keyframeTrajectory();
}

std::map<uint64_t, Eigen::Isometry3d> SlamSystem::keyframePoses() {
  std::lock_guard<std::mutex> lock(map_.mutex());
  std::map<uint64_t, Eigen::Isometry3d> out;
  for (const map::KeyFramePtr& kf : map_.allKeyFrames()) {
    out.emplace(kf->id(), (kf->isBad() ? kf->poseThroughTree() : kf->pose()).inverse());
  }
  return out;
}

size_t SlamSystem::writeMapPoints(const std::string& path) {
  std::string body;
  size_t n = 0;
  {
    std::lock_guard<std::mutex> lock(map_.mutex());
    const auto& points = map_.mapPoints();
    body.reserve(points.size() * 20);
    for (const map::MapPointPtr& mp : points) {
      if (mp->isBad()) continue;
      const float v[4] = {static_cast<float>(mp->position().x()), static_cast<float>(mp->position().y()),
                          static_cast<float>(mp->position().z()), static_cast<float>(mp->movingProbability())};
      const uint32_t obs = static_cast<uint32_t>(mp->numObservations());
      char rec[20];
      std::memcpy(rec, v, 16);
      std::memcpy(rec + 16, &obs, 4);
      body.append(rec, 20);
      ++n;
    }
  }
  const std::string header = "ply\nformat binary_little_endian 1.0\ncomment GeoYOLO-SLAM sparse map\nelement vertex " +
                             std::to_string(n) +
                             "\nproperty float x\nproperty float y\nproperty float z\nproperty float moving_probability\n"
                             "property uint observations\nend_header\n";
  io::writeFileAtomically(path, header + body);
  return n;
}

}  // namespace geoyolo::system
