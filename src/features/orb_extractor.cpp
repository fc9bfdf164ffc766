// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/features/orb_extractor.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <list>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace geoyolo::features {

TestPattern gaussianTestPattern(uint32_t seed) {
  TestPattern pattern;
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.0f, OrbExtractor::kPatchSize / 5.0f);
  for (auto& pt : pattern) {
    // Clipped to a radius that stays inside the patch after any rotation.
    do {
      pt = cv::Point2f(std::round(g(rng)), std::round(g(rng)));
    } while (pt.x * pt.x + pt.y * pt.y > 13.0f * 13.0f);
  }
  return pattern;
}

namespace {
#include "orb_pattern_table.inc"
}  // namespace

const TestPattern& learnedTestPattern() {
  static const TestPattern pattern = [] {
    TestPattern p;
    static_assert(sizeof(kLearnedPattern) / sizeof(kLearnedPattern[0]) == 1024, "256 tests x 2 points x (x, y)");
    for (size_t i = 0; i < p.size(); ++i) p[i] = cv::Point2f(kLearnedPattern[2 * i], kLearnedPattern[2 * i + 1]);
    return p;
  }();
  return pattern;
}

// The x86-64 baseline has no popcnt instruction: without a clone for it,
// __builtin_popcountll is libgcc's table routine, 2 % of a run's samples in
// `perf` (matching calls this millions of times). The loader picks the clone
// for the CPU it runs on (GCC function multiversioning), so the build stays
// portable.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
__attribute__((target_clones("popcnt", "default")))
#endif
int descriptorDistance(const uint8_t* a, const uint8_t* b) {
  uint64_t wa[4], wb[4];
  std::memcpy(wa, a, sizeof wa);
  std::memcpy(wb, b, sizeof wb);
  int d = 0;
  for (int i = 0; i < 4; ++i) d += __builtin_popcountll(wa[i] ^ wb[i]);
  return d;
}

OrbExtractor::OrbExtractor(const OrbParams& p, const TestPattern& pattern) : params_(p), pattern_(pattern) {
  for (size_t k = 0; k < pattern.size(); ++k) pattern_x_[k] = pattern[k].x, pattern_y_[k] = pattern[k].y;
  const int L = p.n_levels;
  scale_.resize(L);
  inv_scale_.resize(L);
  sigma2_.resize(L);
  inv_sigma2_.resize(L);
  for (int i = 0; i < L; ++i) {
    scale_[i] = static_cast<float>(std::pow(p.scale_factor, i));
    inv_scale_[i] = 1.0f / scale_[i];
    sigma2_[i] = scale_[i] * scale_[i];
    inv_sigma2_[i] = 1.0f / sigma2_[i];
  }
  // Features per level proportional to the level's area share (geometric series).
  const double f = 1.0 / p.scale_factor;
  double per = p.n_features * (1 - f) / (1 - std::pow(f, L));
  int total = 0;
  features_per_level_.resize(L);
  for (int i = 0; i < L - 1; ++i) {
    features_per_level_[i] = static_cast<int>(std::round(per));
    total += features_per_level_[i];
    per *= f;
  }
  features_per_level_[L - 1] = std::max(p.n_features - total, 0);

  // Half-width of the circular patch per row (symmetric in both axes).
  umax_.resize(kHalfPatch + 1);
  const int vmax = static_cast<int>(std::floor(kHalfPatch * std::sqrt(2.0) / 2 + 1));
  const int vmin = static_cast<int>(std::ceil(kHalfPatch * std::sqrt(2.0) / 2));
  const double hp2 = kHalfPatch * kHalfPatch;
  for (int v = 0; v <= vmax; ++v) umax_[v] = static_cast<int>(std::round(std::sqrt(hp2 - v * v)));
  for (int v = kHalfPatch, v0 = 0; v >= vmin; --v) {
    while (umax_[v0] == umax_[v0 + 1]) ++v0;
    umax_[v] = v0;
    ++v0;
  }

}

void OrbExtractor::buildPyramid(const cv::Mat& grey) {
  pyramid_.resize(params_.n_levels);
  smoothed_.resize(params_.n_levels);
  for (int i = 0; i < params_.n_levels; ++i) {
    if (i == 0) {
      grey.copyTo(pyramid_[0]);
    } else {
      const cv::Size sz(cvRound(grey.cols * inv_scale_[i]), cvRound(grey.rows * inv_scale_[i]));
      cv::resize(pyramid_[i - 1], pyramid_[i], sz, 0, 0, cv::INTER_LINEAR);
    }
  }
}

namespace {

struct QuadNode {
  cv::Point2i tl, br;
  std::vector<cv::KeyPoint> kps;
};

void splitNode(const QuadNode& n, std::vector<QuadNode>& children) {
  const int hx = (n.tl.x + n.br.x) / 2, hy = (n.tl.y + n.br.y) / 2;
  QuadNode c[4];
  c[0].tl = n.tl, c[0].br = {hx, hy};
  c[1].tl = {hx, n.tl.y}, c[1].br = {n.br.x, hy};
  c[2].tl = {n.tl.x, hy}, c[2].br = {hx, n.br.y};
  c[3].tl = {hx, hy}, c[3].br = n.br;
  for (const cv::KeyPoint& k : n.kps) {
    const int i = (k.pt.x >= hx ? 1 : 0) + (k.pt.y >= hy ? 2 : 0);
    c[i].kps.push_back(k);
  }
  for (auto& ch : c) {
    if (!ch.kps.empty()) children.push_back(std::move(ch));
  }
}

// Quadtree distribution: split the most populated nodes until there are as
// many nodes as wanted features, then keep the strongest corner of each.
std::vector<cv::KeyPoint> distributeQuadtree(std::vector<cv::KeyPoint> kps, int x0, int y0, int x1,
                                             int y1, int wanted) {
  if (kps.empty() || wanted <= 0) return {};
  const int n_roots = std::max(1, static_cast<int>(std::round(double(x1 - x0) / (y1 - y0))));
  const int root_w = (x1 - x0 + n_roots - 1) / n_roots;
  std::vector<QuadNode> nodes(n_roots);
  for (int i = 0; i < n_roots; ++i) {
    nodes[i].tl = {x0 + i * root_w, y0};
    nodes[i].br = {std::min(x1, x0 + (i + 1) * root_w), y1};
  }
  for (const cv::KeyPoint& k : kps) {
    const int i = std::min(n_roots - 1, static_cast<int>((k.pt.x - x0) / root_w));
    nodes[i].kps.push_back(k);
  }
  nodes.erase(std::remove_if(nodes.begin(), nodes.end(), [](const QuadNode& n) { return n.kps.empty(); }),
              nodes.end());
  while (static_cast<int>(nodes.size()) < wanted) {
    // Split the most populated splittable nodes first.
    std::sort(nodes.begin(), nodes.end(), [](const QuadNode& a, const QuadNode& b) { return a.kps.size() > b.kps.size(); });
    std::vector<QuadNode> next;
    next.reserve(nodes.size() * 4);
    bool split_any = false;
    size_t i = 0;
    for (; i < nodes.size(); ++i) {
      QuadNode& n = nodes[i];
      const int remaining = wanted - static_cast<int>(next.size() + (nodes.size() - i));
      if (remaining <= 0) break;
      if (n.kps.size() > 1 && n.br.x - n.tl.x > 1 && n.br.y - n.tl.y > 1) {
        splitNode(n, next);
        split_any = true;
      } else {
        next.push_back(std::move(n));
      }
    }
    for (; i < nodes.size(); ++i) next.push_back(std::move(nodes[i]));
    nodes.swap(next);
    if (!split_any) break;
  }
  std::vector<cv::KeyPoint> out;
  out.reserve(nodes.size());
  for (const QuadNode& n : nodes) {
    out.push_back(*std::max_element(n.kps.begin(), n.kps.end(),
                                    [](const cv::KeyPoint& a, const cv::KeyPoint& b) { return a.response < b.response; }));
  }
  if (static_cast<int>(out.size()) > wanted) {
    std::nth_element(out.begin(), out.begin() + wanted, out.end(),
                     [](const cv::KeyPoint& a, const cv::KeyPoint& b) { return a.response > b.response; });
    out.resize(wanted);
  }
  return out;
}

}  // namespace

void OrbExtractor::detectLevel(int level, std::vector<cv::KeyPoint>& out) const {
  const cv::Mat& img = pyramid_[level];
  const int min_x = kEdgeThreshold - 3, min_y = kEdgeThreshold - 3;
  const int max_x = img.cols - kEdgeThreshold + 3, max_y = img.rows - kEdgeThreshold + 3;
  if (max_x - min_x < 16 || max_y - min_y < 16) return;
  const int cells_x = std::max(1, (max_x - min_x) / params_.cell_size_px);
  const int cells_y = std::max(1, (max_y - min_y) / params_.cell_size_px);
  const int cw = (max_x - min_x + cells_x - 1) / cells_x, ch = (max_y - min_y + cells_y - 1) / cells_y;
  std::vector<cv::KeyPoint> all, cell;
  for (int iy = 0; iy < cells_y; ++iy) {
    const int y0 = min_y + iy * ch;
    if (y0 >= max_y - 3) continue;
    const int y1 = std::min(y0 + ch + 6, max_y);  // 3 px overlap: FAST needs a 3 px ring
    for (int ix = 0; ix < cells_x; ++ix) {
      const int x0 = min_x + ix * cw;
      if (x0 >= max_x - 6) continue;
      const int x1 = std::min(x0 + cw + 6, max_x);
      const cv::Mat roi = img(cv::Range(y0, y1), cv::Range(x0, x1));
      cell.clear();
      cv::FAST(roi, cell, params_.fast_threshold_high, true);
      if (cell.empty()) cv::FAST(roi, cell, params_.fast_threshold_low, true);
      for (cv::KeyPoint& k : cell) {
        k.pt.x += x0;
        k.pt.y += y0;
        // Keep only corners whose patch fits (the ring overlap creates duplicates at borders).
        if (k.pt.x < kEdgeThreshold || k.pt.y < kEdgeThreshold || k.pt.x >= img.cols - kEdgeThreshold ||
            k.pt.y >= img.rows - kEdgeThreshold)
          continue;
        all.push_back(k);
      }
    }
  }
  out = distributeQuadtree(std::move(all), kEdgeThreshold, kEdgeThreshold, img.cols - kEdgeThreshold,
                           img.rows - kEdgeThreshold, features_per_level_[level]);
  for (cv::KeyPoint& k : out) {
    k.octave = level;
    k.size = kPatchSize * scale_[level];
    k.angle = orientation(img, k.pt);
  }
}

float OrbExtractor::orientation(const cv::Mat& img, const cv::Point2f& pt) const {
  // Intensity centroid of the circular patch (Rosin 1999), as in ORB.
  const uint8_t* center = &img.at<uint8_t>(cvRound(pt.y), cvRound(pt.x));
  const int step = static_cast<int>(img.step1());
  int m01 = 0, m10 = 0;
  for (int u = -kHalfPatch; u <= kHalfPatch; ++u) m10 += u * center[u];
  for (int v = 1; v <= kHalfPatch; ++v) {
    int v_sum = 0;
    const int d = umax_[v];
    for (int u = -d; u <= d; ++u) {
      const int top = center[u + v * step], bottom = center[u - v * step];
      v_sum += top - bottom;
      m10 += u * (top + bottom);
    }
    m01 += v * v_sum;
  }
  float a = cv::fastAtan2(static_cast<float>(m01), static_cast<float>(m10));
  return a;
}

void OrbExtractor::describe(const cv::Mat& smoothed, const cv::KeyPoint& kp, uint8_t* desc) const {
  const float angle = kp.angle * static_cast<float>(CV_PI / 180.0);
  const float a = std::cos(angle), b = std::sin(angle);
  const uint8_t* center = &smoothed.at<uint8_t>(cvRound(kp.pt.y), cvRound(kp.pt.x));
  const int step = static_cast<int>(smoothed.step1());
  // Offsets of the 512 rotated test points: row round(x b + y a), column
  // round(x a - y b), in float and rounded to nearest even either way, so the
  // SSE2 path gives the scalar path's bits.
  alignas(16) int rows[kPatternPoints], cols[kPatternPoints];
#if defined(__SSE2__)
  const __m128 va = _mm_set1_ps(a), vb = _mm_set1_ps(b);
  for (int k = 0; k < kPatternPoints; k += 4) {
    const __m128 x = _mm_load_ps(&pattern_x_[static_cast<size_t>(k)]);
    const __m128 y = _mm_load_ps(&pattern_y_[static_cast<size_t>(k)]);
    _mm_store_si128(reinterpret_cast<__m128i*>(rows + k),
                    _mm_cvtps_epi32(_mm_add_ps(_mm_mul_ps(x, vb), _mm_mul_ps(y, va))));
    _mm_store_si128(reinterpret_cast<__m128i*>(cols + k),
                    _mm_cvtps_epi32(_mm_sub_ps(_mm_mul_ps(x, va), _mm_mul_ps(y, vb))));
  }
#else
  for (int k = 0; k < kPatternPoints; ++k) {
    const float x = pattern_x_[static_cast<size_t>(k)], y = pattern_y_[static_cast<size_t>(k)];
    rows[k] = cvRound(x * b + y * a);
    cols[k] = cvRound(x * a - y * b);
  }
#endif
  for (int i = 0; i < 32; ++i) {
    uint8_t byte = 0;
    for (int bit = 0; bit < 8; ++bit) {
      const int k = (i * 8 + bit) * 2;
      const uint8_t v0 = center[rows[k] * step + cols[k]], v1 = center[rows[k + 1] * step + cols[k + 1]];
      byte |= static_cast<uint8_t>((v0 < v1) << bit);
    }
    desc[i] = byte;
  }
}

void OrbExtractor::steeredPatches(const cv::Mat& grey, std::vector<SteeredPatch>& out) {
  CV_Assert(grey.type() == CV_8UC1);
  buildPyramid(grey);
  constexpr int h = kSteeredSide / 2;
  for (int level = 0; level < params_.n_levels; ++level) {
    std::vector<cv::KeyPoint> kps;
    detectLevel(level, kps);
    cv::GaussianBlur(pyramid_[level], smoothed_[level], cv::Size(7, 7), 2, 2, cv::BORDER_REFLECT_101);
    const cv::Mat& img = smoothed_[level];
    for (const cv::KeyPoint& k : kps) {
      const float angle = k.angle * static_cast<float>(CV_PI / 180.0);
      const float a = std::cos(angle), b = std::sin(angle);
      SteeredPatch patch;
      for (int y = -h; y <= h; ++y) {
        for (int x = -h; x <= h; ++x) {
          // Same rotation as describe(): pattern point (x, y) -> image offset.
          const int dr = cvRound(x * b + y * a), dc = cvRound(x * a - y * b);
          patch[static_cast<size_t>((y + h) * kSteeredSide + (x + h))] =
              img.at<uint8_t>(cvRound(k.pt.y) + dr, cvRound(k.pt.x) + dc);
        }
      }
      out.push_back(patch);
    }
  }
}

void OrbExtractor::extract(const cv::Mat& grey, std::vector<cv::KeyPoint>& keypoints, cv::Mat& descriptors) {
  CV_Assert(grey.type() == CV_8UC1);
  buildPyramid(grey);
  std::vector<std::vector<cv::KeyPoint>> per_level(params_.n_levels);
  cv::parallel_for_(cv::Range(0, params_.n_levels), [&](const cv::Range& r) {
    for (int level = r.start; level < r.end; ++level) {
      detectLevel(level, per_level[level]);
      cv::GaussianBlur(pyramid_[level], smoothed_[level], cv::Size(7, 7), 2, 2, cv::BORDER_REFLECT_101);
    }
  });
  size_t n = 0;
  for (const auto& l : per_level) n += l.size();
  keypoints.clear();
  keypoints.reserve(n);
  descriptors.create(static_cast<int>(n), 32, CV_8U);
  int row = 0;
  for (int level = 0; level < params_.n_levels; ++level) {
    for (cv::KeyPoint k : per_level[level]) {
      describe(smoothed_[level], k, descriptors.ptr<uint8_t>(row++));
      k.pt *= scale_[level];
      keypoints.push_back(k);
    }
  }
}

features::ScaleInfo OrbExtractor::scaleInfo() const {
  features::ScaleInfo s;
  s.levels = params_.n_levels;
  s.scale_factor = static_cast<float>(params_.scale_factor);
  s.log_scale_factor = static_cast<float>(std::log(params_.scale_factor));
  s.scale = scale_;
  s.sigma2 = sigma2_;
  s.inv_sigma2 = inv_sigma2_;
  return s;
}

}  // namespace geoyolo::features
