// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <map>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace geoyolo::place {

/// A bag-of-words vector: word id -> TF-IDF weight, L1-normalised.
using BowVector = std::map<uint32_t, double>;
/// The direct index: vocabulary node (at a fixed level) -> feature indices,
/// for matching only features that fell under the same node.
using FeatureVector = std::map<uint32_t, std::vector<uint32_t>>;

struct VocabularyParams {
  int branching = 10;       ///< k, children per node
  int levels = 5;           ///< depth of the tree below the root (k^L words at most)
  int max_iterations = 10;  ///< k-majority rounds per node
  uint32_t seed = 1;        ///< k-means++ seeding: the same seed, the same tree
};

/// A vocabulary of binary words (ORB, 32-byte descriptors): a tree built by
/// hierarchical k-majority clustering (k-means with Hamming distance and a
/// bitwise majority as the centre), the leaves are the words, each with an
/// inverse document frequency weight from the training images.
///
/// Scores are the L1 score of normalised TF-IDF vectors,
/// s(a, b) = 1 - 0.5 |a - b|_1, in [0, 1].
class Vocabulary {
 public:
  Vocabulary() = default;

  /// Trains on the descriptors of a set of images (one CV_8UC1 N x 32 matrix
  /// per image). Deterministic for params.seed. Throws geoyolo::Error when
  /// there is nothing to train on or a matrix is not N x 32 CV_8U.
  static Vocabulary train(const std::vector<cv::Mat>& images, const VocabularyParams& params);

  /// The versioned binary file (magic, version, shape, nodes, a checksum over
  /// the payload), written atomically. load() refuses a file that is not one,
  /// of another version, truncated or with a wrong checksum, naming it.
  void save(const std::string& path) const;
  static Vocabulary load(const std::string& path);

  bool empty() const { return words_.empty(); }
  size_t size() const { return words_.size(); }
  int branching() const { return branching_; }
  int levels() const { return levels_; }
  /// A 64-bit digest of the tree and weights: what a saved map records of its vocabulary.
  uint64_t checksum() const { return checksum_; }

  /// The word of one descriptor (32 bytes) and, optionally, its ancestor
  /// `levels_up` levels above the leaf (the direct index's node).
  uint32_t wordOf(const uint8_t* descriptor) const;
  uint32_t wordOf(const uint8_t* descriptor, int levels_up, uint32_t* node) const;
  double weight(uint32_t word) const { return words_.at(word).idf; }

  /// The BoW vector of a set of descriptors (rows of `descriptors`; only the
  /// rows with use[i] != 0 when `use` is given) and, optionally, its direct
  /// index at `levels_up` levels above the words.
  void transform(const cv::Mat& descriptors, BowVector& bow, FeatureVector* features = nullptr, int levels_up = 2,
                 const std::vector<uint8_t>* use = nullptr) const;

  static double score(const BowVector& a, const BowVector& b);

 private:
  struct Node {
    std::vector<uint32_t> children;  ///< node indices
    uint8_t descriptor[32] = {};
    int32_t word = -1;               ///< leaf: its word id
    uint32_t parent = 0;
  };
  struct Word {
    uint32_t node;
    double idf;
  };
  void grow(uint32_t node, const std::vector<const uint8_t*>& descriptors, int level, uint32_t& rng_state);
  void computeChecksum();
  std::string payload() const;  ///< the file's body (little-endian), what the checksum covers

  int branching_ = 0, levels_ = 0;
  VocabularyParams params_;
  std::vector<Node> nodes_;  ///< nodes_[0] is the root
  std::vector<Word> words_;
  uint64_t checksum_ = 0;
};

}  // namespace geoyolo::place
