// Proof that Master::cycle() does not allocate: this binary replaces malloc/calloc/realloc and
// the global operator new (glibc: the executable's definitions interpose libc's) and counts
// calls made by the thread that runs the cycles while counting is armed.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <new>

#include "drivers/master.hpp"
#include "master_rig.hpp"

extern "C" void* __libc_malloc(std::size_t);
extern "C" void* __libc_calloc(std::size_t, std::size_t);
extern "C" void* __libc_realloc(void*, std::size_t);
extern "C" void __libc_free(void*);

namespace {
thread_local bool t_armed = false;
thread_local std::size_t t_count = 0;
inline void note() noexcept {
  if (t_armed) ++t_count;
}
}  // namespace

extern "C" void* malloc(std::size_t n) {
  note();
  return __libc_malloc(n);
}
extern "C" void* calloc(std::size_t a, std::size_t b) {
  note();
  return __libc_calloc(a, b);
}
extern "C" void* realloc(void* p, std::size_t n) {
  note();
  return __libc_realloc(p, n);
}
extern "C" void free(void* p) { __libc_free(p); }

void* operator new(std::size_t n) {
  note();
  if (void* p = __libc_malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { __libc_free(p); }
void operator delete[](void* p) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t) noexcept { __libc_free(p); }

using namespace ff::drivers;
using namespace ff::drivers::testing;

TEST(MasterAlloc, counter_sees_allocations) {
  t_count = 0;
  t_armed = true;
  auto* p = new int(3);
  void* q = std::malloc(16);
  t_armed = false;
  delete p;
  std::free(q);
  EXPECT_EQ(t_count, 2U);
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
  t_count = 0;
  t_armed = true;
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
  t_armed = false;
  EXPECT_EQ(t_count, 0U) << "cycle() allocated";
  EXPECT_EQ(ok + degraded + other, 1000);
  EXPECT_EQ(other, 0) << "a cycle lost the drives or faulted (ok " << ok << ", degraded " << degraded << ")";
  EXPECT_GT(ok, 0) << "no cycle took the all-fresh path";
  EXPECT_GT(fresh_reads, 0);
  EXPECT_EQ(out.drive[5].state, cia402::State::OperationEnabled);
  std::printf("1000 cycles: %d ok, %d degraded, %d fresh TPDO1 reads of 6000, 0 allocations\n", ok, degraded, fresh_reads);
}
