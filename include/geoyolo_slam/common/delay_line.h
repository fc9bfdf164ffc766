// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <random>
#include <utility>

#include "geoyolo_slam/common/error.h"

namespace geoyolo {

/// A link that delays what passes it by a fixed time and loses a share of it
/// at random (docs/reliability.md, "More than one host": this kernel has no
/// netem, so the link relay node injects both on the cross-host topics).
/// Items leave in the order they came; the loss is a Bernoulli draw per item
/// from a seeded generator, so a run is repeatable for one arrival order.
/// Not thread-safe: the caller locks.
template <typename T>
class DelayLine {
 public:
  struct Stats {
    size_t received = 0, lost = 0, delivered = 0, overflowed = 0;
  };

  /// delay_s >= 0, loss in [0, 1), capacity >= 1 items waiting (the oldest
  /// are dropped beyond it, counted as overflowed).
  DelayLine(double delay_s, double loss, uint32_t seed, size_t capacity = 1000)
      : delay_s_(delay_s), loss_(loss), capacity_(capacity), rng_(seed) {
    if (!(delay_s >= 0)) throw Error("link delay must be 0 s or more");
    if (!(loss >= 0 && loss < 1)) throw Error("link loss must be in [0, 1)");
    if (capacity < 1) throw Error("link queue must hold at least 1 item");
  }

  /// An item arriving at time `now` (seconds on any monotonic clock).
  /// Returns false when the link lost it.
  bool push(T item, double now) {
    ++stats_.received;
    if (loss_ > 0 && std::uniform_real_distribution<double>(0.0, 1.0)(rng_) < loss_) {
      ++stats_.lost;
      return false;
    }
    if (queue_.size() >= capacity_) {
      queue_.pop_front();
      ++stats_.overflowed;
    }
    queue_.push_back({now + delay_s_, std::move(item)});
    return true;
  }

  /// The next item due at or before `now`, if any (moved into `out`).
  bool popDue(double now, T& out) {
    if (queue_.empty() || queue_.front().first > now) return false;
    out = std::move(queue_.front().second);
    queue_.pop_front();
    ++stats_.delivered;
    return true;
  }

  /// When the next item is due (a wait's deadline); false when none waits.
  bool nextDue(double& due) const {
    if (queue_.empty()) return false;
    due = queue_.front().first;
    return true;
  }

  size_t waiting() const { return queue_.size(); }
  const Stats& stats() const { return stats_; }
  double delay() const { return delay_s_; }
  double loss() const { return loss_; }

 private:
  double delay_s_, loss_;
  size_t capacity_;
  std::mt19937 rng_;
  std::deque<std::pair<double, T>> queue_;
  Stats stats_;
};

}  // namespace geoyolo
