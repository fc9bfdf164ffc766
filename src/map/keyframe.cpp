// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/map/keyframe.h"

#include <algorithm>

namespace geoyolo::map {

bool KeyFrameIdLess::operator()(const KeyFrame* a, const KeyFrame* b) const { return a->id() < b->id(); }

KeyFrame::KeyFrame(uint64_t id, uint64_t frame_id, double stamp, features::FeatureSet features,
                   std::vector<MapPointPtr> map_points, const Eigen::Isometry3d& T_cw)
    : id_(id), frame_id_(frame_id), stamp_(stamp), features_(std::move(features)),
      map_points_(std::move(map_points)), T_cw_(T_cw), anchor_(id == 1) {}

int KeyFrame::weight(KeyFrame* other) const {
  const auto it = weights_.find(other);
  return it == weights_.end() ? 0 : it->second;
}

void KeyFrame::eraseConnection(KeyFrame* other) {
  if (weights_.erase(other)) {
    ordered_.erase(std::remove(ordered_.begin(), ordered_.end(), other), ordered_.end());
  }
}

std::vector<KeyFrame*> KeyFrame::bestCovisible(size_t n) const {
  return std::vector<KeyFrame*>(ordered_.begin(), ordered_.begin() + static_cast<long>(std::min(n, ordered_.size())));
}

void KeyFrame::updateConnections() {
  std::map<KeyFrame*, int, KeyFrameIdLess> counter;
  for (const MapPointPtr& mp : map_points_) {
    if (!mp || mp->isBad()) continue;
    for (const auto& [kf, idx] : mp->observations()) {
      if (kf != this && !kf->isBad()) ++counter[kf];
    }
  }
  if (counter.empty()) return;
  // Edges need 15 shared points (ORB-SLAM's threshold); keep the best one anyway.
  constexpr int kMinWeight = 15;
  KeyFrame* best = nullptr;
  int best_w = 0;
  std::vector<std::pair<KeyFrame*, int>> edges;
  for (const auto& [kf, w] : counter) {
    if (w > best_w) best_w = w, best = kf;
    if (w >= kMinWeight) edges.emplace_back(kf, w);
  }
  if (edges.empty()) edges.emplace_back(best, best_w);
  setConnections(edges);
}

void KeyFrame::setConnections(std::vector<std::pair<KeyFrame*, int>> edges) {
  if (edges.empty()) return;
  for (const auto& [kf, w] : edges) {
    kf->weights_[this] = w;
    kf->ordered_.clear();
    for (const auto& [k2, w2] : kf->weights_) kf->ordered_.push_back(k2);
    std::stable_sort(kf->ordered_.begin(), kf->ordered_.end(),
                     [kf](KeyFrame* a, KeyFrame* b) { return kf->weights_[a] > kf->weights_[b]; });
  }
  std::stable_sort(edges.begin(), edges.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  weights_.clear();
  ordered_.clear();
  for (const auto& [kf, w] : edges) {
    weights_[kf] = w;
    ordered_.push_back(kf);
  }
  if (first_connection_ && !anchor_ && !ordered_.empty()) {
    parent_ = ordered_.front();
    parent_->addChild(this);
    first_connection_ = false;
  }
}

void KeyFrame::setBad() {
  if (bad_ || anchor_) return;  // an anchor holds its map in place
  for (auto& [kf, w] : weights_) kf->eraseConnection(this);
  for (size_t i = 0; i < map_points_.size(); ++i) {
    if (map_points_[i]) map_points_[i]->eraseObservation(this);
  }
  // Re-parent each child to its most covisible keyframe among the candidates
  // (this keyframe's parent and already re-parented siblings).
  std::set<KeyFrame*, KeyFrameIdLess> candidates;
  if (parent_) candidates.insert(parent_);
  std::set<KeyFrame*, KeyFrameIdLess> remaining = children_;
  while (!remaining.empty()) {
    KeyFrame *best_child = nullptr, *best_parent = nullptr;
    int best_w = -1;
    for (KeyFrame* child : remaining) {
      if (child->isBad()) continue;
      for (KeyFrame* cand : candidates) {
        const int w = child->weight(cand);
        if (w > best_w) best_w = w, best_child = child, best_parent = cand;
      }
    }
    if (!best_child || best_w <= 0) break;
    best_child->parent_ = best_parent;
    best_parent->addChild(best_child);
    candidates.insert(best_child);
    remaining.erase(best_child);
  }
  for (KeyFrame* child : remaining) {
    child->parent_ = parent_;
    if (parent_) parent_->addChild(child);
  }
  if (parent_) {
    parent_->eraseChild(this);
    T_cp_ = T_cw_ * parent_->pose().inverse();
  }
  weights_.clear();
  ordered_.clear();
  bad_ = true;
  // A culled keyframe stays only for the trajectory (its pose through the
  // spanning tree, T_cp_): its features and point associations go, about
  // 0.2 MB each, and the points it alone kept alive with them. Without
  // this, a long run's memory grew with every keyframe ever culled
  // (docs/reliability.md, "Memory on long runs").
  features_ = features::FeatureSet();
  std::vector<MapPointPtr>().swap(map_points_);
  std::vector<EpipolarLink>().swap(epipolar_links);
}

void KeyFrame::restoreGraph(std::vector<std::pair<KeyFrame*, int>> ordered_edges, KeyFrame* parent, bool culled,
                            const Eigen::Isometry3d& T_cp) {
  weights_.clear();
  ordered_.clear();
  for (const auto& [kf, w] : ordered_edges) {
    weights_[kf] = w;
    ordered_.push_back(kf);
  }
  parent_ = parent;
  if (parent_) first_connection_ = false;
  bad_ = culled;
  T_cp_ = T_cp;
  if (parent_ && !bad_) parent_->addChild(this);
}

Eigen::Isometry3d KeyFrame::poseThroughTree() const {
  if (!bad_ || !parent_) return T_cw_;
  return T_cp_ * parent_->poseThroughTree();
}

}  // namespace geoyolo::map
