// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/ros/link_relay.h"

#include <chrono>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::ros_io {

namespace {

double monotonicNow() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double param(const ros::NodeHandle& pnh, const char* name, double fallback) {
  double v = fallback;
  pnh.param(name, v, fallback);
  return v;
}

}  // namespace

LinkRelay::LinkRelay(ros::NodeHandle nh, ros::NodeHandle pnh)
    : nh_(nh),
      line_(param(pnh, "delay_s", 0.0), param(pnh, "loss", 0.0), static_cast<uint32_t>(param(pnh, "seed", 1.0)),
            static_cast<size_t>(std::max(1.0, param(pnh, "max_waiting", 1000.0)))) {
  pnh.param("queue_size", queue_size_, 100);
  pnh.param("latch", latch_, false);
  pnh.param("connect_wait_s", connect_wait_s_, 2.0);
  if (queue_size_ < 1) throw Error("~queue_size must be at least 1");
  in_ = nh_.resolveName("in");
  out_ = nh_.resolveName("out");
  if (in_ == out_) throw Error("'in' and 'out' resolve to the same topic " + in_ + ": remap them");
  sub_ = nh_.subscribe("in", static_cast<uint32_t>(queue_size_), &LinkRelay::onMessage, this,
                                                   ros::TransportHints().tcpNoDelay());
  thread_ = std::thread([this] { deliver(); });
  ROS_INFO("geoyolo link relay: %s -> %s, delay %.1f ms, loss %.2f %%", in_.c_str(), out_.c_str(),
           line_.delay() * 1e3, line_.loss() * 100.0);
}

LinkRelay::~LinkRelay() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void LinkRelay::onMessage(const topic_tools::ShapeShifter::ConstPtr& msg) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!pub_) {
      // The type is known with the first message: advertise it then.
      ros::AdvertiseOptions opts(out_, static_cast<uint32_t>(queue_size_), msg->getMD5Sum(), msg->getDataType(),
                                 msg->getMessageDefinition());
      opts.latch = latch_;
      pub_ = nh_.advertise(opts);
      advertised_at_ = monotonicNow();
    }
    line_.push(msg, monotonicNow());
  }
  wake_.notify_all();
}

void LinkRelay::deliver() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_) {
    double due = 0;
    if (!line_.nextDue(due)) {
      wake_.wait(lock);
      continue;
    }
    const double now = monotonicNow();
    if (pub_.getNumSubscribers() == 0 && now < advertised_at_ + connect_wait_s_) {
      // Just advertised: the subscribers connect after the first message
      // came (a link loses nothing for want of a connection).
      wake_.wait_for(lock, std::chrono::milliseconds(10));
      continue;
    }
    if (due > now) {
      wake_.wait_for(lock, std::chrono::duration<double>(due - now));
      continue;
    }
    topic_tools::ShapeShifter::ConstPtr msg;
    if (!line_.popDue(now, msg)) continue;
    delay_sum_s_ += now - due + line_.delay();
    ros::Publisher pub = pub_;
    lock.unlock();  // publishing serializes into the subscribers' queues
    pub.publish(*msg);
    lock.lock();
  }
}

void LinkRelay::writeOutputs() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (summarized_) return;
  summarized_ = true;
  const auto& s = line_.stats();
  std::fprintf(stderr,
               "geoyolo link relay %s -> %s: %zu received, %zu lost (%.2f %%), %zu dropped waiting, %zu delivered, "
               "mean delay %.1f ms\n",
               in_.c_str(), out_.c_str(), s.received, s.lost, s.received ? 100.0 * s.lost / s.received : 0.0,
               s.overflowed, s.delivered, s.delivered ? 1e3 * delay_sum_s_ / s.delivered : 0.0);
}

}  // namespace geoyolo::ros_io
