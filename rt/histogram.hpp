// Lock-free latency histogram (cyclictest-style): 1 us bins up to 10 ms plus an overflow
// bin, written by one thread (the cycle) with relaxed atomics, read by any thread at any
// time. RT-safe: record() is a few instructions, no allocation.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>

namespace ff::rt {

class LatencyHistogram {
 public:
  static constexpr int kBins = 10000;  // 0 .. 9999 us, then overflow

  void record(std::chrono::nanoseconds d) noexcept {
    const std::int64_t us = d.count() < 0 ? 0 : d.count() / 1000;
    const int bin = us >= kBins ? kBins : static_cast<int>(us);
    bins_[static_cast<std::size_t>(bin)].fetch_add(1, std::memory_order_relaxed);
    count_.fetch_add(1, std::memory_order_relaxed);
    std::int64_t prev = max_ns_.load(std::memory_order_relaxed);
    while (d.count() > prev && !max_ns_.compare_exchange_weak(prev, d.count(), std::memory_order_relaxed)) {
    }
  }

  std::uint64_t count() const noexcept { return count_.load(std::memory_order_relaxed); }
  std::chrono::nanoseconds max() const noexcept { return std::chrono::nanoseconds(max_ns_.load(std::memory_order_relaxed)); }
  // Upper edge of the bin holding quantile p (0..1), in microseconds; the max for p = 1.
  double percentile_us(double p) const noexcept {
    const std::uint64_t n = count();
    if (n == 0) return 0.0;
    if (p >= 1.0) return static_cast<double>(max_ns_.load(std::memory_order_relaxed)) / 1000.0;
    const auto rank = static_cast<std::uint64_t>(p * static_cast<double>(n - 1)) + 1;
    std::uint64_t seen = 0;
    for (int b = 0; b <= kBins; ++b) {
      seen += bins_[static_cast<std::size_t>(b)].load(std::memory_order_relaxed);
      if (seen >= rank) return b == kBins ? static_cast<double>(max_ns_.load(std::memory_order_relaxed)) / 1000.0 : b + 1.0;
    }
    return static_cast<double>(max_ns_.load(std::memory_order_relaxed)) / 1000.0;
  }
  std::uint64_t count_above(std::chrono::nanoseconds d) const noexcept {
    const std::int64_t us = d.count() / 1000;
    std::uint64_t c = 0;
    for (int b = static_cast<int>(us < kBins ? us : kBins); b <= kBins; ++b) c += bins_[static_cast<std::size_t>(b)].load(std::memory_order_relaxed);
    return c;
  }

 private:
  std::array<std::atomic<std::uint64_t>, kBins + 1> bins_{};
  std::atomic<std::uint64_t> count_{0};
  std::atomic<std::int64_t> max_ns_{0};
};

}  // namespace ff::rt
