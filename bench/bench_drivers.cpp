// One master cycle on the sim bus: SYNC out, 6 fake drives answer (6 TPDO1 + the due TPDO2/3),
// 6 RPDOs out. Paced at 1 kHz like the daemon (the fake drives sleep on the futex between
// cycles, so the wake-up path is included). Prints
//   figure master_cycle_p50_us: X
//   figure master_cycle_p999_us: X
// The fake drives run in a thread of this process on the same 2 cores: figures include their
// scheduling, which is pessimistic compared with ffsim in its own process on another core.
#include <benchmark/benchmark.h>

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <vector>

#include "master_rig.hpp"

using namespace ff::drivers;
using namespace ff::drivers::testing;

namespace {

std::vector<double> g_samples_us;

void BM_master_cycle_sim_6_drives(benchmark::State& state) {
  RigOptions o;
  o.buses = 1;
  o.drives_per_bus = 6;
  o.bitrate_bps = 0;  // sim bus without a bit-rate model: unbudgeted
  Rig rig(o);
  if (!rig.master) {
    state.SkipWithError(rig.error.c_str());
    return;
  }
  std::string err;
  if (!rig.master->startup(err)) {
    state.SkipWithError(err.c_str());
    return;
  }
  Targets in{};
  for (std::size_t i = 0; i < 6; ++i) in.drive[i].tau_Nm = 5.0;
  Actuals out{};
  g_samples_us.clear();
  g_samples_us.reserve(static_cast<std::size_t>(state.max_iterations));
  std::int64_t incomplete = 0;
  auto next = Clock::now();
  for (auto _ : state) {
    next += std::chrono::milliseconds(1);
    const auto t0 = Clock::now();
    const auto r = rig.master->cycle(in, out, t0 + std::chrono::microseconds(900));
    const auto t1 = Clock::now();
    benchmark::DoNotOptimize(out);
    if (r != CycleResult::Ok) ++incomplete;
    const double us = std::chrono::duration<double, std::micro>(t1 - t0).count();
    g_samples_us.push_back(us);
    state.SetIterationTime(us * 1e-6);
    std::this_thread::sleep_until(next);
  }
  state.counters["incomplete"] = static_cast<double>(incomplete);
  MasterEvent e;
  while (rig.master->pop_event(e)) {}
}
BENCHMARK(BM_master_cycle_sim_6_drives)->UseManualTime()->Iterations(5000)->Unit(benchmark::kMicrosecond);

std::vector<double> g_rtt_us;

// Round trip of one frame between two sim-bus nodes in two threads, paced at 1 kHz so the echo
// thread sleeps on the futex between frames (the wake-up path is what the cycle pays twice).
void BM_sim_bus_round_trip(benchmark::State& state) {
  std::string err;
  const std::string name = std::string("sim:bench-rtt-").append(std::to_string(getpid()));
  auto a = open_bus(name, {}, err);
  auto b = open_bus(name, {}, err);
  if (!a || !b) {
    state.SkipWithError(err.c_str());
    return;
  }
  std::atomic<bool> stop{false};
  std::thread echo([&] {
    can_frame f{};
    while (!stop.load(std::memory_order_relaxed)) {
      if (b->receive(f, Clock::now() + std::chrono::milliseconds(5)) == RecvStatus::Ok) {
        f.can_id = 0x181;
        (void)b->send(f);
      }
    }
  });
  g_rtt_us.clear();
  g_rtt_us.reserve(static_cast<std::size_t>(state.max_iterations));
  can_frame f{};
  f.can_id = 0x080;
  f.len = 1;
  auto next = Clock::now();
  for (auto _ : state) {
    next += std::chrono::milliseconds(1);
    const auto t0 = Clock::now();
    (void)a->send(f);
    const auto st = a->receive(f, t0 + std::chrono::milliseconds(10));
    const auto t1 = Clock::now();
    if (st != RecvStatus::Ok) state.SkipWithError("echo lost");
    const double us = std::chrono::duration<double, std::micro>(t1 - t0).count();
    g_rtt_us.push_back(us);
    state.SetIterationTime(us * 1e-6);
    std::this_thread::sleep_until(next);
  }
  stop.store(true, std::memory_order_relaxed);
  echo.join();
  (void)unlink_sim_bus(name, err);
}
BENCHMARK(BM_sim_bus_round_trip)->UseManualTime()->Iterations(2000)->Unit(benchmark::kMicrosecond);

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto k = static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(k, v.size() - 1)];
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  if (!g_samples_us.empty()) {
    std::printf("figure master_cycle_p50_us: %.1f\n", percentile(g_samples_us, 0.5));
    std::printf("figure master_cycle_p999_us: %.1f\n", percentile(g_samples_us, 0.999));
    std::printf("figure master_cycle_max_us: %.1f\n", percentile(g_samples_us, 1.0));
    std::printf("figure master_cycle_samples: %zu\n", g_samples_us.size());
  }
  if (!g_rtt_us.empty()) {
    std::printf("figure sim_bus_round_trip_p50_us: %.1f\n", percentile(g_rtt_us, 0.5));
    std::printf("figure sim_bus_round_trip_p999_us: %.1f\n", percentile(g_rtt_us, 0.999));
  }
  return 0;
}
