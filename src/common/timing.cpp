// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/common/timing.h"

#include <algorithm>
#include <cstdio>
#include <numeric>

namespace geoyolo {

void TimingLog::add(const std::string& stage, double ms) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = samples_.find(stage);
  if (it == samples_.end()) {
    order_.push_back(stage);
    it = samples_.emplace(stage, std::vector<double>{}).first;
    it->second.reserve(4096);
  }
  it->second.push_back(ms);
}

TimingLog::Summary TimingLog::summary(const std::string& stage) const {
  std::vector<double> v;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = samples_.find(stage);
    if (it == samples_.end()) return {};
    v = it->second;
  }
  Summary s;
  s.count = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  auto quantile = [&](double q) { return v[std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5))]; };
  s.median = quantile(0.5);
  s.p90 = quantile(0.9);
  s.total = std::accumulate(v.begin(), v.end(), 0.0);
  s.mean = s.total / v.size();
  s.max = v.back();
  return s;
}

std::vector<std::string> TimingLog::stages() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return order_;
}

std::string TimingLog::csv() const {
  std::string out = "stage,count,median_ms,p90_ms,mean_ms,max_ms,total_ms\n";
  char buf[256];
  for (const std::string& s : stages()) {
    const Summary m = summary(s);
    std::snprintf(buf, sizeof(buf), "%s,%zu,%.3f,%.3f,%.3f,%.3f,%.1f\n", s.c_str(), m.count, m.median, m.p90, m.mean,
                  m.max, m.total);
    out += buf;
  }
  return out;
}

std::string TimingLog::table() const {
  std::string out;
  char buf[256];
  std::snprintf(buf, sizeof(buf), "%-26s %7s %10s %10s %10s %10s\n", "stage", "count", "median ms", "p90 ms", "mean ms",
                "max ms");
  out += buf;
  for (const std::string& s : stages()) {
    const Summary m = summary(s);
    std::snprintf(buf, sizeof(buf), "%-26s %7zu %10.2f %10.2f %10.2f %10.2f\n", s.c_str(), m.count, m.median, m.p90,
                  m.mean, m.max);
    out += buf;
  }
  return out;
}

}  // namespace geoyolo
