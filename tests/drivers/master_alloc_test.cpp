// Proof that Master::cycle() does not allocate: tests/support/alloc_counter counts every
// allocation, and the test compares the cycling thread's count before and after (the fake
// drives' threads allocate as they like).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>

#include "alloc_counter.hpp"
#include "drivers/master.hpp"
#include "master_rig.hpp"

using namespace ff::drivers;
using namespace ff::drivers::testing;

void* volatile g_sink;  // the allocations below escape, so the compiler may not elide them

TEST(MasterAlloc, counter_sees_allocations) {
  const std::size_t before = ff::testing::thread_allocation_count();
  auto* p = new int(3);
  g_sink = p;
  void* q = std::malloc(16);
  g_sink = q;
  const std::size_t after = ff::testing::thread_allocation_count();
  delete p;
  std::free(q);
  EXPECT_EQ(after - before, 2U);
}

// Counts what happened instead of requiring a rate: each cycle may wait up to 200 ms for the
// fake drives (collect() returns as soon as every TPDO is in, so an idle machine is not slowed),
// and every cycle's result is tallied. The point is allocation on every path: a degraded cycle
// (a late TPDO) takes the same code as an Ok one, and both are counted and shown.
TEST(MasterAlloc, thousand_cycles_allocate_nothing) {
  RigOptions o;
  o.master.sdo_timeout = std::chrono::seconds(5);  // start-up SDOs: the fake drives may be starved
  Rig rig(o);
  ASSERT_TRUE(rig.master) << rig.error;
  std::string err;
  ASSERT_TRUE(rig.master->startup(err)) << err;
  Targets in{};
  Actuals out{};
  for (std::size_t i = 0; i < 6; ++i) in.drive[i].tau_Nm = 10.0;
  int ok = 0, degraded = 0, other = 0, fresh_reads = 0;
  const std::size_t allocations_before = ff::testing::thread_allocation_count();
  for (int k = 0; k < 1000; ++k) {
    const auto t0 = Clock::now();
    const CycleResult r = rig.master->cycle(in, out, t0 + std::chrono::milliseconds(200));
    ok += r == CycleResult::Ok ? 1 : 0;
    degraded += r == CycleResult::Degraded ? 1 : 0;
    other += r != CycleResult::Ok && r != CycleResult::Degraded ? 1 : 0;
    for (std::size_t i = 0; i < 6; ++i) fresh_reads += out.drive[i].freshness == Freshness::Fresh ? 1 : 0;
    MasterEvent e;
    while (rig.master->pop_event(e)) {}
    std::this_thread::sleep_until(t0 + std::chrono::milliseconds(1));
  }
  EXPECT_EQ(ff::testing::thread_allocation_count() - allocations_before, 0U) << "cycle() allocated";
  EXPECT_EQ(ok + degraded + other, 1000);
  EXPECT_EQ(other, 0) << "a cycle lost the drives or faulted (ok " << ok << ", degraded " << degraded << ")";
  EXPECT_GT(ok, 0) << "no cycle took the all-fresh path";
  EXPECT_GT(fresh_reads, 0);
  EXPECT_EQ(out.drive[5].state, cia402::State::OperationEnabled);
  std::printf("1000 cycles: %d ok, %d degraded, %d fresh TPDO1 reads of 6000, 0 allocations\n", ok, degraded, fresh_reads);
}
