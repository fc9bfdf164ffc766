// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/map/map_point.h"

#include <algorithm>
#include <cmath>

#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/map/keyframe.h"

namespace geoyolo::map {

MapPoint::MapPoint(uint64_t id, const Eigen::Vector3d& position_w, KeyFrame* reference)
    : id_(id), position_(position_w), first_kf_id_(reference ? reference->id() : 0), reference_(reference) {}

void MapPoint::eraseObservation(KeyFrame* kf, bool cull_lonely) {
  if (!observations_.erase(kf)) return;
  if (reference_ == kf) reference_ = observations_.empty() ? nullptr : observations_.begin()->first;
  // A point seen by fewer than two keyframes carries no geometric constraint.
  if (cull_lonely && observations_.size() <= 1) setBad();
}

void MapPoint::setBad() {
  if (bad_) return;
  bad_ = true;
  const auto obs = observations_;
  observations_.clear();
  for (const auto& [kf, idx] : obs) {
    if (kf->mapPoint(idx).get() == this) kf->eraseMapPoint(idx);
  }
}

void MapPoint::replaceWith(const std::shared_ptr<MapPoint>& other, const std::shared_ptr<MapPoint>& self) {
  if (other.get() == this || bad_) return;
  const auto obs = observations_;
  observations_.clear();
  bad_ = true;
  replaced_by_ = other;
  for (const auto& [kf, idx] : obs) {
    if (kf->mapPoint(idx) != self) continue;
    if (!other->isObservedBy(kf)) {
      kf->setMapPoint(idx, other);
      other->addObservation(kf, idx);
    } else {
      kf->eraseMapPoint(idx);
    }
  }
  other->increaseFound(found_);
  other->increaseVisible(visible_);
  other->computeDistinctiveDescriptor();
}

void MapPoint::computeDistinctiveDescriptor() {
  std::vector<const uint8_t*> descs;
  descs.reserve(observations_.size());
  for (const auto& [kf, idx] : observations_) {
    if (!kf->isBad()) descs.push_back(kf->features().descriptor(idx));
  }
  if (descs.empty()) return;
  const size_t n = descs.size();
  size_t best = 0;
  int best_median = 256;
  std::vector<int> row(n);
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = 0; j < n; ++j) row[j] = i == j ? 0 : features::descriptorDistance(descs[i], descs[j]);
    std::nth_element(row.begin(), row.begin() + static_cast<long>((n - 1) / 2), row.end());
    const int median = row[(n - 1) / 2];
    if (median < best_median) best_median = median, best = i;
  }
  descriptor_.create(1, 32, CV_8U);
  std::copy(descs[best], descs[best] + 32, descriptor_.ptr<uint8_t>());
}

void MapPoint::updateNormalAndDepth(const features::ScaleInfo& scales) {
  if (observations_.empty() || !reference_) return;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  for (const auto& [kf, idx] : observations_) normal += (position_ - kf->cameraCenter()).normalized();
  normal_ = normal.normalized();
  const auto it = observations_.find(reference_);
  if (it == observations_.end()) return;
  const float dist = static_cast<float>((position_ - reference_->cameraCenter()).norm());
  const int level = reference_->features().keypoints[it->second].octave;
  max_distance_ = dist * scales.scale[static_cast<size_t>(level)];
  min_distance_ = max_distance_ / scales.scale[static_cast<size_t>(scales.levels - 1)];
}

void MapPoint::setDescriptor(const uint8_t* d) {
  descriptor_.create(1, 32, CV_8U);
  std::copy(d, d + 32, descriptor_.ptr<uint8_t>());
}

void MapPoint::setDistanceRange(float distance, int level, const features::ScaleInfo& scales) {
  max_distance_ = distance * scales.scale[static_cast<size_t>(level)];
  min_distance_ = max_distance_ / scales.scale[static_cast<size_t>(scales.levels - 1)];
}

int MapPoint::predictLevel(float distance, const features::ScaleInfo& scales) const {
  const float ratio = max_distance_ / std::max(distance, 1e-6f);
  const int level = static_cast<int>(std::ceil(std::log(ratio) / scales.log_scale_factor));
  return std::clamp(level, 0, scales.levels - 1);
}

}  // namespace geoyolo::map
