// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "geoyolo_slam/features/orb_extractor.h"

namespace geoyolo::features {

struct PatternLearningStats {
  size_t patches = 0, candidates = 0;
  double mean_bit_balance = 0;   ///< mean |mean - 0.5| of the chosen tests (0 = perfectly balanced)
  double max_correlation = 0;    ///< threshold the greedy search ended at
};

/// Learns 256 binary tests the way ORB does (Rublee et al. 2011, 4.3): on
/// steered patches of FAST keypoints, candidate tests (random point pairs in
/// the patch disk, at least 3 px apart) are ordered by how close their mean is
/// to 0.5; a test is taken when its correlation with every taken test stays
/// below a threshold, raised step by step until 256 are found.
TestPattern learnTestPattern(const std::vector<OrbExtractor::SteeredPatch>& patches, size_t candidates,
                             uint32_t seed, PatternLearningStats* stats = nullptr);

/// The pattern as C++ source (the body of orb_pattern_table.inc).
std::string patternTableSource(const TestPattern& pattern, const std::string& provenance);

}  // namespace geoyolo::features
