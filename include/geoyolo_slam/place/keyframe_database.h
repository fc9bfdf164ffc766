// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "geoyolo_slam/map/keyframe.h"
#include "geoyolo_slam/place/vocabulary.h"

namespace geoyolo::place {

/// Which features of a keyframe count as evidence of the place: not on an
/// excluded (moving or undecided prior-dynamic) object, and not observing a
/// map point whose moving probability is above `moving_threshold`. A walking
/// person must never make two places look alike.
std::vector<uint8_t> staticFeatures(const map::KeyFrame& kf, double moving_threshold = 0.5);

/// An inverted file over keyframes' BoW vectors: for each word, the
/// keyframes that have it and their weight there. Queries touch only the
/// keyframes sharing a word with the query.
class KeyFrameDatabase {
 public:
  explicit KeyFrameDatabase(size_t words) : inverted_(words) {}

  /// Adds (or replaces) a keyframe's vector. Words beyond the vocabulary
  /// throw geoyolo::Error.
  void add(uint64_t keyframe_id, const BowVector& bow);
  void erase(uint64_t keyframe_id);
  size_t size() const { return bows_.size(); }
  const BowVector* bow(uint64_t keyframe_id) const;

  struct Candidate {
    uint64_t id = 0;
    double score = 0;      ///< L1 score with the query, in [0, 1]
    size_t common = 0;     ///< words shared with the query
  };
  struct Query {
    double min_score = 0;           ///< candidates scoring less are left out
    double min_common_ratio = 0.8;  ///< and those sharing fewer words than this share of the best one's
    size_t max_results = 0;         ///< 0: all
    const std::unordered_set<uint64_t>* exclude = nullptr;  ///< e.g. the query keyframe and its covisible ones
  };
  /// Candidates best first.
  std::vector<Candidate> query(const BowVector& bow, const Query& q) const;

 private:
  std::vector<std::vector<std::pair<uint64_t, double>>> inverted_;  ///< by word
  std::unordered_map<uint64_t, BowVector> bows_;
};

}  // namespace geoyolo::place
