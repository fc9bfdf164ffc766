// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/place/vocabulary.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <random>

#include "geoyolo_slam/common/binary_io.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/io/atomic_file.h"

namespace geoyolo::place {
namespace {

using binary::fnv1a;
using binary::put;

constexpr char kMagic[8] = {'G', 'Y', 'V', 'O', 'C', 'A', 'B', '\n'};
constexpr uint32_t kVersion = 1;
constexpr size_t kDescriptorBytes = 32;

/// The bitwise majority of a set of descriptors (ties give 0).
void majority(const std::vector<const uint8_t*>& members, uint8_t* out) {
  int ones[kDescriptorBytes * 8] = {};
  for (const uint8_t* d : members) {
    for (size_t byte = 0; byte < kDescriptorBytes; ++byte) {
      for (int bit = 0; bit < 8; ++bit) ones[byte * 8 + bit] += (d[byte] >> bit) & 1;
    }
  }
  const int n = static_cast<int>(members.size());
  for (size_t byte = 0; byte < kDescriptorBytes; ++byte) {
    uint8_t v = 0;
    for (int bit = 0; bit < 8; ++bit) v |= static_cast<uint8_t>((2 * ones[byte * 8 + bit] > n) << bit);
    out[byte] = v;
  }
}

}  // namespace

Vocabulary Vocabulary::train(const std::vector<cv::Mat>& images, const VocabularyParams& params) {
  if (params.branching < 2 || params.branching > 64) throw Error("vocabulary: branching must be 2 to 64");
  if (params.levels < 1 || params.levels > 8) throw Error("vocabulary: levels must be 1 to 8");
  if (params.max_iterations < 1) throw Error("vocabulary: max_iterations must be >= 1");
  std::vector<const uint8_t*> all;
  for (const cv::Mat& m : images) {
    if (m.empty()) continue;
    if (m.type() != CV_8UC1 || m.cols != static_cast<int>(kDescriptorBytes) || !m.isContinuous())
      throw Error("vocabulary: descriptors must be continuous N x 32 CV_8UC1 matrices (ORB)");
    for (int r = 0; r < m.rows; ++r) all.push_back(m.ptr<uint8_t>(r));
  }
  if (all.empty()) throw Error("vocabulary: no descriptors to train on");
  Vocabulary v;
  v.branching_ = params.branching;
  v.levels_ = params.levels;
  v.params_ = params;
  v.nodes_.emplace_back();
  uint32_t rng = params.seed;
  v.grow(0, all, 0, rng);
  // Inverse document frequency over the training images: idf = ln(N / n_w).
  std::vector<uint32_t> images_with(v.words_.size(), 0);
  std::vector<uint32_t> last_image(v.words_.size(), UINT32_MAX);
  uint32_t n_images = 0;
  for (const cv::Mat& m : images) {
    if (m.empty()) continue;
    for (int r = 0; r < m.rows; ++r) {
      const uint32_t w = v.wordOf(m.ptr<uint8_t>(r));
      if (last_image[w] != n_images) {
        last_image[w] = n_images;
        ++images_with[w];
      }
    }
    ++n_images;
  }
  for (size_t w = 0; w < v.words_.size(); ++w) {
    v.words_[w].idf = images_with[w] ? std::log(static_cast<double>(n_images) / images_with[w]) : 0.0;
  }
  v.computeChecksum();
  return v;
}

void Vocabulary::grow(uint32_t node, const std::vector<const uint8_t*>& descriptors, int level, uint32_t& rng_state) {
  auto makeLeaf = [&] {
    nodes_[node].word = static_cast<int32_t>(words_.size());
    words_.push_back({node, 0.0});
  };
  if (level == levels_ || descriptors.size() <= 1) {
    makeLeaf();
    return;
  }
  const size_t k = static_cast<size_t>(branching_);
  std::vector<std::vector<const uint8_t*>> clusters;
  std::vector<std::array<uint8_t, kDescriptorBytes>> centres;
  if (descriptors.size() <= k) {
    // As many clusters as descriptors: each its own child.
    for (const uint8_t* d : descriptors) {
      clusters.push_back({d});
      std::array<uint8_t, kDescriptorBytes> c;
      std::memcpy(c.data(), d, kDescriptorBytes);
      centres.push_back(c);
    }
  } else {
    // k-means++ seeding. The generator state goes from node to node in the
    // fixed order the tree is grown in: the same seed, the same tree.
    std::mt19937 gen(rng_state);
    rng_state = gen();
    std::vector<int> nearest(descriptors.size(), INT32_MAX);
    std::uniform_int_distribution<size_t> pick(0, descriptors.size() - 1);
    size_t first = pick(gen);
    auto addCentre = [&](size_t idx) {
      std::array<uint8_t, kDescriptorBytes> c;
      std::memcpy(c.data(), descriptors[idx], kDescriptorBytes);
      centres.push_back(c);
      for (size_t i = 0; i < descriptors.size(); ++i) {
        nearest[i] = std::min(nearest[i], features::descriptorDistance(descriptors[i], c.data()));
      }
    };
    addCentre(first);
    while (centres.size() < k) {
      double total = 0;
      for (int d : nearest) total += static_cast<double>(d) * d;
      if (total <= 0) break;  // all remaining descriptors equal a centre
      std::uniform_real_distribution<double> u(0.0, total);
      double target = u(gen), acc = 0;
      size_t idx = descriptors.size() - 1;
      for (size_t i = 0; i < descriptors.size(); ++i) {
        acc += static_cast<double>(nearest[i]) * nearest[i];
        if (acc >= target && nearest[i] > 0) {
          idx = i;
          break;
        }
      }
      addCentre(idx);
    }
    std::vector<uint32_t> assign(descriptors.size(), UINT32_MAX);
    for (int it = 0; it < params_.max_iterations; ++it) {
      bool changed = false;
      for (size_t i = 0; i < descriptors.size(); ++i) {
        uint32_t best = 0;
        int best_d = INT32_MAX;
        for (size_t c = 0; c < centres.size(); ++c) {
          const int d = features::descriptorDistance(descriptors[i], centres[c].data());
          if (d < best_d) best_d = d, best = static_cast<uint32_t>(c);
        }
        if (assign[i] != best) assign[i] = best, changed = true;
      }
      clusters.assign(centres.size(), {});
      for (size_t i = 0; i < descriptors.size(); ++i) clusters[assign[i]].push_back(descriptors[i]);
      if (!changed) break;
      for (size_t c = 0; c < centres.size(); ++c) {
        if (!clusters[c].empty()) majority(clusters[c], centres[c].data());
      }
    }
  }
  for (size_t c = 0; c < clusters.size(); ++c) {
    if (clusters[c].empty()) continue;
    const uint32_t child = static_cast<uint32_t>(nodes_.size());
    nodes_.emplace_back();
    nodes_[child].parent = node;
    std::memcpy(nodes_[child].descriptor, centres[c].data(), kDescriptorBytes);
    nodes_[node].children.push_back(child);
    // A single cluster (all descriptors alike) cannot split further.
    if (centres.size() == 1) {
      nodes_[child].word = static_cast<int32_t>(words_.size());
      words_.push_back({child, 0.0});
      continue;
    }
    grow(child, clusters[c], level + 1, rng_state);
  }
}

uint32_t Vocabulary::wordOf(const uint8_t* descriptor) const { return wordOf(descriptor, 0, nullptr); }

uint32_t Vocabulary::wordOf(const uint8_t* descriptor, int levels_up, uint32_t* node_out) const {
  if (nodes_.empty()) throw Error("vocabulary: empty (not trained or loaded)");
  const int index_level = std::max(1, levels_ - levels_up);
  uint32_t node = 0, at_level = 0;
  int level = 0;
  while (!nodes_[node].children.empty()) {
    uint32_t best = nodes_[node].children.front();
    int best_d = INT32_MAX;
    for (uint32_t c : nodes_[node].children) {
      const int d = features::descriptorDistance(descriptor, nodes_[c].descriptor);
      if (d < best_d) best_d = d, best = c;
    }
    node = best;
    if (++level <= index_level) at_level = node;
  }
  if (node_out) *node_out = at_level;
  return static_cast<uint32_t>(nodes_[node].word);
}

void Vocabulary::transform(const cv::Mat& descriptors, BowVector& bow, FeatureVector* features, int levels_up,
                           const std::vector<uint8_t>* use) const {
  bow.clear();
  if (features) features->clear();
  if (descriptors.empty()) return;
  if (descriptors.type() != CV_8UC1 || descriptors.cols != static_cast<int>(kDescriptorBytes))
    throw Error("vocabulary: descriptors must be N x 32 CV_8UC1 (ORB)");
  for (int r = 0; r < descriptors.rows; ++r) {
    if (use && (static_cast<size_t>(r) >= use->size() || !(*use)[static_cast<size_t>(r)])) continue;
    uint32_t node = 0;
    const uint32_t w = wordOf(descriptors.ptr<uint8_t>(r), levels_up, &node);
    const double idf = words_[w].idf;
    if (idf > 0) bow[w] += idf;
    if (features) (*features)[node].push_back(static_cast<uint32_t>(r));
  }
  double sum = 0;
  for (const auto& [w, v] : bow) sum += std::abs(v);
  if (sum > 0) {
    for (auto& [w, v] : bow) v /= sum;
  }
}

double Vocabulary::score(const BowVector& a, const BowVector& b) {
  // For L1-normalised vectors, 1 - 0.5 |a - b|_1 = 0.5 sum over the common
  // words of (|a_i| + |b_i| - |a_i - b_i|).
  double s = 0;
  auto ia = a.begin(), ib = b.begin();
  while (ia != a.end() && ib != b.end()) {
    if (ia->first < ib->first) {
      ++ia;
    } else if (ib->first < ia->first) {
      ++ib;
    } else {
      s += std::abs(ia->second) + std::abs(ib->second) - std::abs(ia->second - ib->second);
      ++ia, ++ib;
    }
  }
  return 0.5 * s;
}

std::string Vocabulary::payload() const {
  std::string out;
  put(out, static_cast<int32_t>(branching_));
  put(out, static_cast<int32_t>(levels_));
  put(out, static_cast<int32_t>(params_.max_iterations));
  put(out, static_cast<uint32_t>(params_.seed));
  put(out, static_cast<uint32_t>(nodes_.size()));
  put(out, static_cast<uint32_t>(words_.size()));
  for (const Node& n : nodes_) {
    put(out, n.parent);
    put(out, n.word);
    out.append(reinterpret_cast<const char*>(n.descriptor), kDescriptorBytes);
    put(out, static_cast<uint32_t>(n.children.size()));
    for (uint32_t c : n.children) put(out, c);
  }
  for (const Word& w : words_) {
    put(out, w.node);
    put(out, w.idf);
  }
  return out;
}

void Vocabulary::computeChecksum() { checksum_ = fnv1a(payload()); }

void Vocabulary::save(const std::string& path) const {
  if (nodes_.empty()) throw Error("vocabulary: nothing to save (not trained or loaded)");
  io::writeFileAtomically(path, binary::framed(kMagic, kVersion, payload()));
}

Vocabulary Vocabulary::load(const std::string& path) {
  const std::string body = binary::readFramed(path, kMagic, kVersion, "vocabulary", "scripts/geoyolo train-vocabulary");
  binary::Reader p(body, 0, path + ": vocabulary file");
  Vocabulary v;
  v.branching_ = p.get<int32_t>();
  v.levels_ = p.get<int32_t>();
  v.params_.branching = v.branching_;
  v.params_.levels = v.levels_;
  v.params_.max_iterations = p.get<int32_t>();
  v.params_.seed = p.get<uint32_t>();
  const uint32_t n_nodes = p.get<uint32_t>(), n_words = p.get<uint32_t>();
  if (v.branching_ < 2 || v.levels_ < 1 || n_nodes == 0 || n_words == 0 || n_words > n_nodes)
    throw Error(path + ": vocabulary header is inconsistent");
  v.nodes_.resize(n_nodes);
  for (Node& n : v.nodes_) {
    n.parent = p.get<uint32_t>();
    n.word = p.get<int32_t>();
    p.bytes(n.descriptor, kDescriptorBytes);
    const uint32_t nc = p.get<uint32_t>();
    if (nc > static_cast<uint32_t>(v.branching_)) throw Error(path + ": vocabulary node with too many children");
    for (uint32_t c = 0; c < nc; ++c) {
      const uint32_t child = p.get<uint32_t>();
      if (child == 0 || child >= n_nodes) throw Error(path + ": vocabulary child index out of range");
      n.children.push_back(child);
    }
    if (n.children.empty() != (n.word >= 0) || n.word >= static_cast<int32_t>(n_words))
      throw Error(path + ": vocabulary leaf and word ids disagree");
  }
  v.words_.resize(n_words);
  for (Word& w : v.words_) {
    w.node = p.get<uint32_t>();
    w.idf = p.get<double>();
    if (w.node >= n_nodes || !std::isfinite(w.idf)) throw Error(path + ": vocabulary word out of range");
  }
  for (size_t w = 0; w < n_words; ++w) {
    if (v.nodes_[v.words_[w].node].word != static_cast<int32_t>(w)) throw Error(path + ": vocabulary word index broken");
  }
  v.computeChecksum();
  return v;
}

}  // namespace geoyolo::place
