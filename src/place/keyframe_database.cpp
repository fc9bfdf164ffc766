// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/place/keyframe_database.h"

#include <algorithm>
#include <cmath>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::place {

std::vector<uint8_t> staticFeatures(const map::KeyFrame& kf, double moving_threshold) {
  const features::FeatureSet& fs = kf.features();
  std::vector<uint8_t> use(fs.size(), 1);
  for (size_t i = 0; i < fs.size(); ++i) {
    if (i < fs.excluded.size() && fs.excluded[i]) {
      use[i] = 0;
      continue;
    }
    const map::MapPointPtr& mp = kf.mapPoint(i);
    if (mp && !mp->isBad() && mp->movingProbability() > moving_threshold) use[i] = 0;
  }
  return use;
}

void KeyFrameDatabase::add(uint64_t keyframe_id, const BowVector& bow) {
  for (const auto& [w, v] : bow) {
    if (w >= inverted_.size())
      throw Error("keyframe database: word " + std::to_string(w) + " is not in the vocabulary (" +
                  std::to_string(inverted_.size()) + " words)");
  }
  erase(keyframe_id);
  for (const auto& [w, v] : bow) inverted_[w].emplace_back(keyframe_id, v);
  bows_[keyframe_id] = bow;
}

void KeyFrameDatabase::erase(uint64_t keyframe_id) {
  const auto it = bows_.find(keyframe_id);
  if (it == bows_.end()) return;
  for (const auto& [w, v] : it->second) {
    auto& list = inverted_[w];
    list.erase(std::remove_if(list.begin(), list.end(), [&](const auto& e) { return e.first == keyframe_id; }),
               list.end());
  }
  bows_.erase(it);
}

const BowVector* KeyFrameDatabase::bow(uint64_t keyframe_id) const {
  const auto it = bows_.find(keyframe_id);
  return it == bows_.end() ? nullptr : &it->second;
}

std::vector<KeyFrameDatabase::Candidate> KeyFrameDatabase::query(const BowVector& bow, const Query& q) const {
  // The L1 score accumulated over the shared words only (Vocabulary::score).
  std::unordered_map<uint64_t, Candidate> acc;
  for (const auto& [w, a] : bow) {
    if (w >= inverted_.size()) continue;
    for (const auto& [id, b] : inverted_[w]) {
      if (q.exclude && q.exclude->count(id)) continue;
      Candidate& c = acc[id];
      c.id = id;
      c.score += 0.5 * (std::abs(a) + std::abs(b) - std::abs(a - b));
      ++c.common;
    }
  }
  size_t most_common = 0;
  for (const auto& [id, c] : acc) most_common = std::max(most_common, c.common);
  std::vector<Candidate> out;
  for (const auto& [id, c] : acc) {
    if (c.score < q.min_score || static_cast<double>(c.common) < q.min_common_ratio * most_common) continue;
    out.push_back(c);
  }
  std::sort(out.begin(), out.end(), [](const Candidate& a, const Candidate& b) {
    return a.score != b.score ? a.score > b.score : a.id < b.id;
  });
  if (q.max_results > 0 && out.size() > q.max_results) out.resize(q.max_results);
  return out;
}

}  // namespace geoyolo::place
