// rt/: SPSC ring under two threads, histogram percentiles, deadline arithmetic without
// catch-up bursts, RT thread start with its fallback reported.
#include "rt/histogram.hpp"
#include "rt/periodic_clock.hpp"
#include "rt/rt_thread.hpp"
#include "rt/spsc_ring.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

namespace ff::rt {
namespace {

using namespace std::chrono_literals;

TEST(SpscRing, delivers_every_element_in_order_across_threads) {
  static SpscRing<std::uint64_t, 1024> ring;
  constexpr std::uint64_t kN = 2'000'000;
  std::thread producer([] {
    for (std::uint64_t i = 0; i < kN;)
      if (ring.push(i)) ++i;
  });
  std::uint64_t expect = 0, v = 0;
  while (expect < kN)
    if (ring.pop(v)) {
      ASSERT_EQ(v, expect++);
    }
  producer.join();
  EXPECT_FALSE(ring.pop(v));
}

TEST(SpscRing, full_ring_drops_and_counts) {
  SpscRing<int, 4> ring;
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(ring.push(i));
  EXPECT_FALSE(ring.push(99));
  EXPECT_EQ(ring.dropped(), 1u);
  int v = -1;
  EXPECT_TRUE(ring.pop(v));
  EXPECT_EQ(v, 0);
  EXPECT_TRUE(ring.push(4));
}

TEST(LatencyHistogram, percentiles_and_counts_above) {
  static LatencyHistogram h;
  for (int i = 0; i < 990; ++i) h.record(50us);
  for (int i = 0; i < 10; ++i) h.record(3ms);
  EXPECT_EQ(h.count(), 1000u);
  EXPECT_EQ(h.percentile_us(0.5), 51.0);   // upper edge of the 50 us bin
  EXPECT_EQ(h.percentile_us(0.999), 3001.0);
  EXPECT_EQ(h.count_above(1ms), 10u);
  EXPECT_EQ(h.max(), 3ms);
  h.record(20ms);  // overflow bin
  EXPECT_EQ(h.percentile_us(1.0), 20000.0);
}

TEST(LatencyHistogram, the_difference_of_two_copies_describes_the_interval_between_them) {
  static LatencyHistogram h;
  static HistogramCounts before, after;
  for (int i = 0; i < 100; ++i) h.record(900us);  // earlier phase, with the larger max
  h.copy_to(before);
  EXPECT_EQ(before.count, 100u);
  for (int i = 0; i < 99; ++i) h.record(20us);
  h.record(40500ns);
  h.copy_to(after);
  const HistogramCounts d = after.since(before);
  EXPECT_EQ(d.count, 100u);
  EXPECT_EQ(d.percentile_us(0.5), 21.0);
  EXPECT_EQ(d.count_from_us(40), 1u);
  // The maximum did not rise: the upper edge of the highest bin of the interval, not 900 us.
  EXPECT_EQ(d.max_ns, 41'000);
  h.record(5ms);  // now it rises: exact
  h.copy_to(after);
  EXPECT_EQ(after.since(before).max_ns, 5'000'000);
  EXPECT_EQ(HistogramCounts{}.since(HistogramCounts{}).count, 0u);
}

TEST(PeriodicClock, on_time_cycles_advance_by_one_period) {
  constexpr auto a = advance_deadline(10ms, 10ms + 300us, 1ms);
  static_assert(a.next == 11ms && a.missed == 0);
}

TEST(PeriodicClock, an_overrun_skips_missed_deadlines_instead_of_bursting) {
  // Woke for the 10 ms deadline, work ran until 13.4 ms: 11, 12, 13 ms are gone.
  constexpr auto a = advance_deadline(10ms, 13400us, 1ms);
  static_assert(a.next == 14ms && a.missed == 3);
  // Exactly on the next deadline counts as missed (it cannot be slept for any more).
  constexpr auto b = advance_deadline(10ms, 11ms, 1ms);
  static_assert(b.next == 12ms && b.missed == 1);
}

TEST(PeriodicClock, keeps_the_mean_rate) {
  PeriodicClock clock(1ms);
  const auto start = monotonic_now();
  for (int i = 0; i < 100; ++i) {
    clock.wait();
    clock.finish_cycle();
  }
  const auto elapsed = monotonic_now() - start;
  // Behaviour, not jitter: 100 cycles take at least 99 periods and skipped ones are counted.
  EXPECT_GE(elapsed, 99ms);
  EXPECT_LE(elapsed, 100ms + clock.missed_deadlines() * 1ms + 50ms);
}

TEST(RtThread, starts_realtime_or_reports_why_not) {
  RtConfig cfg;
  cfg.lock_memory = false;  // keep the test runner's memory unlocked
  std::atomic<int> policy{-1};
  RtThread t;
  RtReport report;
  ASSERT_TRUE(t.start(cfg, [&] {
    int p = 0;
    sched_param sp{};
    pthread_getschedparam(pthread_self(), &p, &sp);
    policy = p;
  }, /*allow_non_rt=*/true, report));
  t.join();
  if (report.realtime) {
    EXPECT_EQ(policy.load(), SCHED_FIFO);
  } else {
    EXPECT_FALSE(report.problems.empty()) << "a fallback must say why";
    EXPECT_EQ(policy.load(), SCHED_OTHER);
  }
  std::printf("RT thread: %s\n", report.summary().c_str());
}

}  // namespace
}  // namespace ff::rt

#include "rt/seqlock.hpp"

namespace ff::rt {
namespace {

struct Snapshot {
  std::uint64_t a, b, c;  // invariant: b == 2a, c == 3a
};

TEST(SeqLock, readers_never_see_a_torn_snapshot) {
  static SeqLock<Snapshot> lock;
  Snapshot s{};
  EXPECT_FALSE(lock.load(s));
  std::atomic<bool> stop{false};
  std::thread writer([&] {
    for (std::uint64_t i = 1; !stop.load(std::memory_order_relaxed); ++i) lock.store({i, 2 * i, 3 * i});
  });
  std::uint64_t reads = 0;
  while (reads < 200000) {
    if (lock.load(s)) {
      ASSERT_EQ(s.b, 2 * s.a);
      ASSERT_EQ(s.c, 3 * s.a);
      ++reads;
    }
  }
  stop = true;
  writer.join();
}

}  // namespace
}  // namespace ff::rt
