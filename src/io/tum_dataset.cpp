// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/io/tum_dataset.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <tuple>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/number_parse.h"
#include "geoyolo_slam/io/depth.h"

namespace fs = std::filesystem;

namespace geoyolo::io {

std::vector<std::pair<double, std::string>> readImageList(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error("cannot open image list " + path);
  std::vector<std::pair<double, std::string>> out;
  std::map<double, int> seen;  // stamp -> line
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const std::string where = path + ":" + std::to_string(line_no);
    std::istringstream fields(line);
    std::string stamp_text, file;
    double stamp = 0;
    if (!(fields >> stamp_text >> file)) throw Error(where + ": expected 'timestamp filename'");
    if (!parseWholeNumber(stamp_text, stamp) || !std::isfinite(stamp) || stamp < 0) {
      throw Error(where + ": timestamp '" + stamp_text + "' is not a number of seconds");
    }
    const auto [it, fresh] = seen.emplace(stamp, line_no);
    if (!fresh) {
      throw Error(where + ": timestamp " + stamp_text + " repeats line " + std::to_string(it->second) +
                  " (each image needs a stamp of its own)");
    }
    out.emplace_back(stamp, file);
  }
  return out;
}

std::vector<std::pair<size_t, size_t>> associateStamps(const std::vector<double>& a,
                                                       const std::vector<double>& b,
                                                       double max_dt) {
  // Candidate pairs via a sorted view of b (O(n log n) instead of n*m).
  std::vector<size_t> b_order(b.size());
  for (size_t i = 0; i < b.size(); ++i) b_order[i] = i;
  std::sort(b_order.begin(), b_order.end(), [&](size_t x, size_t y) { return b[x] < b[y]; });
  std::vector<double> b_sorted(b.size());
  for (size_t i = 0; i < b.size(); ++i) b_sorted[i] = b[b_order[i]];

  std::vector<std::tuple<double, size_t, size_t>> candidates;
  for (size_t i = 0; i < a.size(); ++i) {
    auto it = std::lower_bound(b_sorted.begin(), b_sorted.end(), a[i] - max_dt);
    for (; it != b_sorted.end() && *it <= a[i] + max_dt; ++it) {
      const double diff = std::abs(*it - a[i]);
      if (diff < max_dt) {
        candidates.emplace_back(diff, i, b_order[static_cast<size_t>(it - b_sorted.begin())]);
      }
    }
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const auto& x, const auto& y) { return std::get<0>(x) < std::get<0>(y); });
  std::vector<char> used_a(a.size(), 0), used_b(b.size(), 0);
  std::vector<std::pair<size_t, size_t>> matches;
  for (const auto& [diff, i, j] : candidates) {
    if (used_a[i] || used_b[j]) continue;
    used_a[i] = used_b[j] = 1;
    matches.emplace_back(i, j);
  }
  std::sort(matches.begin(), matches.end(),
            [&](const auto& x, const auto& y) { return a[x.first] < a[y.first]; });
  return matches;
}

TumDatasetReader::TumDatasetReader(const std::string& folder, const Options& options)
    : folder_(folder), options_(options) {
  if (!fs::is_directory(folder)) throw Error("dataset folder not found: " + folder);
  const std::string rgb_list = (fs::path(folder) / "rgb.txt").string();
  const std::string depth_list = (fs::path(folder) / "depth.txt").string();
  if (!fs::is_regular_file(rgb_list)) throw Error("missing " + rgb_list);
  if (!fs::is_regular_file(depth_list)) throw Error("missing " + depth_list);
  const auto rgb = readImageList(rgb_list);
  const auto depth = readImageList(depth_list);
  if (rgb.empty()) throw Error("no frames listed in " + rgb_list);
  if (depth.empty()) throw Error("no frames listed in " + depth_list);

  std::vector<double> rgb_stamps, depth_stamps;
  for (const auto& r : rgb) rgb_stamps.push_back(r.first);
  for (const auto& d : depth) depth_stamps.push_back(d.first);
  const auto pairs = associateStamps(rgb_stamps, depth_stamps, options.max_association_dt_s);
  if (pairs.empty()) {
    throw Error("no rgb/depth pair within " + std::to_string(options.max_association_dt_s) +
                " s between " + rgb_list + " and " + depth_list);
  }
  unmatched_rgb_ = rgb.size() - pairs.size();
  records_.reserve(pairs.size());
  for (const auto& [i, j] : pairs) {
    FrameRecord rec;
    rec.rgb_stamp = rgb[i].first;
    rec.depth_stamp = depth[j].first;
    rec.rgb_path = (fs::path(folder) / rgb[i].second).string();
    rec.depth_path = (fs::path(folder) / depth[j].second).string();
    records_.push_back(std::move(rec));
  }
  const std::string gt = (fs::path(folder) / "groundtruth.txt").string();
  if (fs::is_regular_file(gt)) groundtruth_ = readTumTrajectory(gt);
}

RgbdFrame TumDatasetReader::load(size_t i) const {
  if (i >= records_.size()) throw Error("frame index out of range in " + folder_);
  const FrameRecord& rec = records_[i];
  RgbdFrame f;
  f.index = i;
  f.stamp = rec.rgb_stamp;
  f.rgb_path = rec.rgb_path;
  f.depth_path = rec.depth_path;
  f.bgr = cv::imread(rec.rgb_path, cv::IMREAD_COLOR);
  if (f.bgr.empty()) throw Error("cannot read image " + rec.rgb_path);
  const cv::Mat raw = cv::imread(rec.depth_path, cv::IMREAD_UNCHANGED);
  if (raw.empty()) throw Error("cannot read image " + rec.depth_path);
  f.depth_m = decodeDepth(raw, options_.depth, rec.depth_path);
  if (f.depth_m.size() != f.bgr.size()) {
    throw Error("depth " + rec.depth_path + " and colour " + rec.rgb_path +
                " differ in size");
  }
  return f;
}

bool TumDatasetReader::next(RgbdFrame& frame) {
  if (cursor_ >= records_.size()) return false;
  frame = load(cursor_++);
  return true;
}

}  // namespace geoyolo::io
