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

// When the cycle talks to the bus within a period (drivers/master.hpp, "Per cycle"):
//   wait_for_inputs  SYNC at the wake-up, then wait for the drives' TPDOs until 60 % into the
//                    period (what has not come by then counts as late), the law, the RPDOs.
//                    A wake-up more than ~40 % late, or drives slow to answer, overrun.
//   sync_last        (EtherCAT-style; drivers::MasterConfig::sync_last) the inputs that arrived
//                    since the last SYNC, the law, the RPDOs, then the SYNC: no wait at all, so
//                    only a wake-up later than the period minus the compute time overruns. The
//                    inputs are one period old (sampled at the previous SYNC); the targets act at
//                    this SYNC: one period from sample to action, as in wait_for_inputs.
// The master must be configured to match (forcefreed --schedule sets both).
enum class BusSchedule : std::uint8_t { wait_for_inputs, sync_last };

class RtLoop {
 public:
  RtLoop(ControlCycle& cycle, std::chrono::nanoseconds period, BusSchedule schedule = BusSchedule::wait_for_inputs)
      : cycle_(cycle), period_(period), schedule_(schedule) {}

  // Runs until stop is set. The bus deadline: 60 % into the period (wait_for_inputs), or the
  // wake-up itself (sync_last: nothing to wait for).
  void run(const std::atomic<bool>& stop) noexcept {
    rt::PeriodicClock clock(period_);
    std::int64_t missed_before = 0;
    while (!stop.load(std::memory_order_relaxed)) {
      const std::chrono::nanoseconds latency = clock.wait();
      wakeup_.record(latency);
      const std::int64_t woke = clock.deadline().count() + latency.count();
      const std::int64_t missed = clock.missed_deadlines() - missed_before;
      missed_before = clock.missed_deadlines();
      const std::int64_t bus_deadline =
          schedule_ == BusSchedule::sync_last ? woke : clock.deadline().count() + period_.count() * 6 / 10;
      cycle_.step(woke, bus_deadline, missed);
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
  BusSchedule schedule_;
  rt::LatencyHistogram wakeup_, compute_;
  std::atomic<std::uint64_t> cycles_{0};
};

}  // namespace ff::daemon
