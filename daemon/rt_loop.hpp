// The body of the RT thread: periodic wake-ups on absolute deadlines (rt/periodic_clock),
// one ControlCycle::step() per period, wake-up latency and compute-time histograms that
// any thread may read, and a heartbeat counter the systemd watchdog feeder checks.
// run() is RT: no allocation, no locks, no syscalls but the clock (and the bus inside
// step()).
#pragma once

#include "daemon/cycle.hpp"
#include "rt/histogram.hpp"
#include "rt/periodic_clock.hpp"

#include <atomic>

namespace ff::daemon {

class RtLoop {
 public:
  RtLoop(ControlCycle& cycle, std::chrono::nanoseconds period) : cycle_(cycle), period_(period) {}

  // Runs until stop is set. The bus deadline is 60 % into the period: what the drives have
  // not sent by then counts as late, leaving the rest of the period for the law and writes.
  void run(const std::atomic<bool>& stop) noexcept {
    rt::PeriodicClock clock(period_);
    std::int64_t missed_before = 0;
    while (!stop.load(std::memory_order_relaxed)) {
      const std::chrono::nanoseconds latency = clock.wait();
      wakeup_.record(latency);
      const std::int64_t woke = clock.deadline().count() + latency.count();
      const std::int64_t missed = clock.missed_deadlines() - missed_before;
      missed_before = clock.missed_deadlines();
      cycle_.step(woke, clock.deadline().count() + period_.count() * 6 / 10, missed);
      compute_.record(rt::monotonic_now() - std::chrono::nanoseconds(woke));
      clock.finish_cycle();
      cycles_.fetch_add(1, std::memory_order_release);
    }
  }

  const rt::LatencyHistogram& wakeup_latency() const noexcept { return wakeup_; }
  const rt::LatencyHistogram& compute_time() const noexcept { return compute_; }
  std::uint64_t cycles() const noexcept { return cycles_.load(std::memory_order_acquire); }

 private:
  ControlCycle& cycle_;
  std::chrono::nanoseconds period_;
  rt::LatencyHistogram wakeup_, compute_;
  std::atomic<std::uint64_t> cycles_{0};
};

}  // namespace ff::daemon
