// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/map/map.h"

namespace geoyolo::map {

void Map::addKeyFrame(const KeyFramePtr& kf) { all_keyframes_.push_back(kf); }

std::vector<KeyFramePtr> Map::keyframes() const {
  std::vector<KeyFramePtr> out;
  out.reserve(all_keyframes_.size());
  for (const KeyFramePtr& kf : all_keyframes_) {
    if (!kf->isBad()) out.push_back(kf);
  }
  return out;
}

size_t Map::numActiveKeyFrames() const {
  size_t n = 0;
  for (const KeyFramePtr& kf : all_keyframes_) n += kf->isBad() ? 0 : 1;
  return n;
}

KeyFramePtr Map::keyframeById(uint64_t id) const {
  // Ids are dense and increasing, so the index is a good first guess.
  if (id >= 1 && id <= all_keyframes_.size() && all_keyframes_[id - 1]->id() == id) return all_keyframes_[id - 1];
  for (const KeyFramePtr& kf : all_keyframes_) {
    if (kf->id() == id) return kf;
  }
  return nullptr;
}

}  // namespace geoyolo::map
