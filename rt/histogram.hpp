// Lock-free latency histogram (cyclictest-style): 1 us bins up to 10 ms plus an overflow
// bin, written by one thread (the cycle) with relaxed atomics, read by any thread at any
// time. RT-safe: record() is a few instructions, no allocation.
//
// HistogramCounts: a plain copy of the bins (copy_to(), any thread, not RT: 80 kB). The
// difference of two copies (since()) describes the interval between them: benchmarks report
// one phase of a long run that way without stopping the cycle.
#pragma once

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>

namespace ff::rt {

inline constexpr int kHistogramBins = 10000;  // 1 us bins: 0 .. 9999 us, then overflow

struct HistogramCounts {
  std::array<std::uint64_t, kHistogramBins + 1> bins{};
  std::uint64_t count = 0;   // sum of bins
  std::int64_t max_ns = 0;   // see since()

  // Upper edge of the bin holding quantile p (0..1) in microseconds, max_ns for p = 1 or in
  // the overflow bin (same convention as LatencyHistogram::percentile_us).
  double percentile_us(double p) const noexcept {
    if (count == 0) return 0.0;
    const double max_us = static_cast<double>(max_ns) / 1000.0;
    if (p >= 1.0) return max_us;
    const auto rank = static_cast<std::uint64_t>(p * static_cast<double>(count - 1)) + 1;
    std::uint64_t seen = 0;
    for (int b = 0; b <= kHistogramBins; ++b) {
      seen += bins[static_cast<std::size_t>(b)];
      if (seen >= rank) return b == kHistogramBins ? max_us : b + 1.0;
    }
    return max_us;
  }
  std::uint64_t count_from_us(int us) const noexcept {
    std::uint64_t c = 0;
    for (int b = us < 0 ? 0 : (us > kHistogramBins ? kHistogramBins : us); b <= kHistogramBins; ++b) c += bins[static_cast<std::size_t>(b)];
    return c;
  }
  // What was recorded between `earlier` and this copy (both of the same histogram). max_ns is
  // exact when the maximum rose in between; otherwise it is the upper edge of the highest
  // non-empty bin (an upper bound, 1 us coarse; the old maximum for the overflow bin).
  HistogramCounts since(const HistogramCounts& earlier) const noexcept {
    HistogramCounts d;
    int top = -1;
    for (std::size_t b = 0; b < bins.size(); ++b) {
      d.bins[b] = bins[b] >= earlier.bins[b] ? bins[b] - earlier.bins[b] : 0;
      d.count += d.bins[b];
      if (d.bins[b] != 0) top = static_cast<int>(b);
    }
    if (max_ns > earlier.max_ns) d.max_ns = max_ns;
    else if (top < 0) d.max_ns = 0;
    else if (top == kHistogramBins) d.max_ns = max_ns;
    else d.max_ns = std::min<std::int64_t>(max_ns, (top + 1) * std::int64_t{1000});
    return d;
  }
};

class LatencyHistogram {
 public:
  static constexpr int kBins = kHistogramBins;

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
  // Any thread. count is the sum of the copied bins, so the copy is consistent in itself even
  // while the writer records.
  void copy_to(HistogramCounts& out) const noexcept {
    out.count = 0;
    for (std::size_t b = 0; b < out.bins.size(); ++b) {
      out.bins[b] = bins_[b].load(std::memory_order_relaxed);
      out.count += out.bins[b];
    }
    out.max_ns = max_ns_.load(std::memory_order_relaxed);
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
