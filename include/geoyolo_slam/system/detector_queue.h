// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstddef>
#include <deque>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

namespace geoyolo::system {

/// When the detector answers the keyframe images of the real-time timing,
/// counted in frames, for the runner and the tests (the ROS graph's answer
/// is whenever the detection node finishes).
///
/// period 0: every image is answered `delay` frames after it was asked for.
/// period P > 0: the detection node on a loaded machine. It is busy P frames
/// per image and holds one waiting image, the newest (its subscriber queue of
/// one): an image asked for while it is busy waits, and a newer one takes its
/// place, so the older is never segmented (counted in skipped()).
///
/// Job: what the caller needs to segment the image when its answer is due
/// (the stamp and a copy of the image).
template <class Job>
class DetectorQueue {
 public:
  static constexpr size_t kEnd = std::numeric_limits<size_t>::max();

  DetectorQueue(size_t period, size_t delay) : period_(period), delay_(delay) {}

  /// A keyframe's image, asked for at frame `now`.
  void request(size_t now, Job job) {
    if (period_ == 0) {
      in_flight_.emplace_back(now + delay_, std::move(job));
    } else if (busy_until_ <= now) {
      busy_until_ = now + period_;
      in_flight_.emplace_back(busy_until_, std::move(job));
    } else {
      skipped_ += waiting_.has_value();
      waiting_ = std::move(job);
    }
  }

  /// The jobs answered by frame `now`, oldest first (kEnd: all, the waiting
  /// one included: the end of the run).
  std::vector<Job> due(size_t now) {
    std::vector<Job> out;
    for (;;) {
      while (!in_flight_.empty() && in_flight_.front().first <= now) {
        out.push_back(std::move(in_flight_.front().second));
        in_flight_.pop_front();
      }
      if (!waiting_ || busy_until_ > now) break;
      busy_until_ = (now == kEnd ? busy_until_ : now) + period_;  // free: it takes the waiting image
      in_flight_.emplace_back(busy_until_, std::move(*waiting_));
      waiting_.reset();
    }
    return out;
  }

  size_t skipped() const { return skipped_; }

 private:
  size_t period_, delay_;
  size_t busy_until_ = 0, skipped_ = 0;
  std::deque<std::pair<size_t, Job>> in_flight_;
  std::optional<Job> waiting_;
};

}  // namespace geoyolo::system
