// Periodic wake-ups on absolute CLOCK_MONOTONIC deadlines (clock_nanosleep TIMER_ABSTIME,
// as cyclictest). An overrun (woken after the next deadline already passed) is counted
// and the missed deadlines are skipped: never a burst of catch-up cycles.
// RT-safe: wait() makes only clock syscalls.
#pragma once

#include <chrono>
#include <cstdint>
#include <ctime>

namespace ff::rt {

inline std::chrono::nanoseconds monotonic_now() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return std::chrono::seconds(ts.tv_sec) + std::chrono::nanoseconds(ts.tv_nsec);
}

// The next deadline after `deadline` given the time now: deadline + period, or, when that
// is already past, the first deadline of the grid after now (missed ones are skipped).
struct Advance {
  std::chrono::nanoseconds next;
  std::int64_t missed;  // deadlines skipped
};
constexpr Advance advance_deadline(std::chrono::nanoseconds deadline, std::chrono::nanoseconds now,
                                   std::chrono::nanoseconds period) noexcept {
  std::chrono::nanoseconds next = deadline + period;
  if (next > now) return {next, 0};
  const std::int64_t behind = (now - next) / period + 1;
  return {next + behind * period, behind};
}

class PeriodicClock {
 public:
  explicit PeriodicClock(std::chrono::nanoseconds period) noexcept
      : period_(period), deadline_(monotonic_now() + period) {}

  // Sleeps until the current deadline; returns the wake-up latency (now - deadline).
  std::chrono::nanoseconds wait() noexcept {
    timespec ts{};
    ts.tv_sec = static_cast<time_t>(deadline_.count() / 1'000'000'000);
    ts.tv_nsec = static_cast<long>(deadline_.count() % 1'000'000'000);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
      // EINTR: sleep again towards the same absolute deadline.
    }
    const std::chrono::nanoseconds now = monotonic_now();
    const std::chrono::nanoseconds latency = now - deadline_;
    woke_ = deadline_;
    return latency;
  }

  // Call after the cycle's work: moves to the next deadline, counting overruns.
  void finish_cycle() noexcept {
    const Advance a = advance_deadline(woke_, monotonic_now(), period_);
    deadline_ = a.next;
    overruns_ += a.missed > 0 ? 1 : 0;
    missed_ += a.missed;
  }

  std::chrono::nanoseconds period() const noexcept { return period_; }
  std::chrono::nanoseconds deadline() const noexcept { return deadline_; }
  std::uint64_t overruns() const noexcept { return overruns_; }
  std::int64_t missed_deadlines() const noexcept { return missed_; }

 private:
  std::chrono::nanoseconds period_;
  std::chrono::nanoseconds deadline_;
  std::chrono::nanoseconds woke_{0};
  std::uint64_t overruns_ = 0;
  std::int64_t missed_ = 0;
};

}  // namespace ff::rt
