// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <chrono>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace geoyolo {

/// Per-stage wall-clock durations (milliseconds), one sample per call, for
/// the benchmark table and timing.csv. Thread-safe (tracking and local
/// mapping both report into it); recording is a short locked push_back.
class TimingLog {
 public:
  void add(const std::string& stage, double ms);
  struct Summary {
    size_t count = 0;
    double median = 0, p90 = 0, mean = 0, max = 0, total = 0;
  };
  Summary summary(const std::string& stage) const;
  std::vector<std::string> stages() const;
  /// `stage,count,median_ms,p90_ms,mean_ms,max_ms,total_ms` rows.
  std::string csv() const;
  /// A fixed-width table of the same.
  std::string table() const;

 private:
  mutable std::mutex mutex_;
  std::vector<std::string> order_;
  std::map<std::string, std::vector<double>> samples_;
};

/// Measures a scope into a TimingLog (no-op when the log is null).
class ScopedTimer {
 public:
  ScopedTimer(TimingLog* log, const char* stage) : log_(log), stage_(stage), t0_(std::chrono::steady_clock::now()) {}
  ~ScopedTimer() { stop(); }
  double stop() {
    if (!stage_) return 0;
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0_).count();
    if (log_) log_->add(stage_, ms);
    stage_ = nullptr;
    return ms;
  }

 private:
  TimingLog* log_;
  const char* stage_;
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace geoyolo
