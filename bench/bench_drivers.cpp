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

#include "config/plant_loader.hpp"
#include "daemon/master_drive_io.hpp"
#include "drivers/ffsim/emulator.hpp"
#include "master_rig.hpp"
#include "model/rnea.hpp"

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

double g_ffsim_rtf = 0, g_ffsim_cycle_us = 0, g_plant_step_us = 0, g_paced_fresh = 0;
std::uint32_t g_paced_worst_missed = 0;

// ffsim's real-time factor: the 6-axis demo plant (config/plants/demo.yaml) behind 6 emulated
// drives on a sim bus (emulator thread), the master in lockstep as fast as it goes (no pacing:
// each cycle ends when every TPDO is in), all drives enabled holding gravity (RNEA in the
// loop, as the daemon's hold law would). RTF = simulated seconds / wall seconds.
void BM_ffsim_lockstep_demo_plant(benchmark::State& state) {
  const auto r = ff::config::load_plant_file(std::string(FF_SOURCE_DIR) + "/config/plants/demo.yaml");
  if (!r.plant) {
    state.SkipWithError("demo.yaml does not load");
    return;
  }
  const std::string name = "bench-ffsim-" + std::to_string(getpid());
  ff::ffsim::EmulatorOptions eo;
  eo.bus = "sim:" + name;
  eo.period = std::chrono::microseconds(1000);
  std::string err;
  auto em = ff::ffsim::Emulator::make(*r.plant, eo, err);
  if (!em) {
    state.SkipWithError(err.c_str());
    return;
  }
  std::atomic<bool> stop{false};
  em->boot();
  std::thread emu([&] { em->run(stop); });
  ff::daemon::MasterDriveIoOptions mo;
  mo.master.period = eo.period;
  auto io = ff::daemon::make_master_drive_io(r.plant->model, eo.bus, mo, err);
  std::optional<ff::model::Model> model, truth;
  bool ok = io && io->bring_up(err) && ff::config::build_plant(*r.plant, model, truth, &err);
  if (ok) {
    auto& m = io->master();
    ff::model::Workspace ws(*model);
    ff::model::VecJ q(6);
    Targets in{};
    Actuals out{};
    m.set_power(Power::enable);
    auto step = [&] {
      (void)m.collect(out, Clock::now() + std::chrono::milliseconds(20));
      for (int j = 0; j < 6; ++j) q[j] = out.drive[static_cast<std::size_t>(j)].q_rad;
      ff::model::gravity_torque(*model, ws, q);
      for (int j = 0; j < 6; ++j) in.drive[static_cast<std::size_t>(j)].tau_Nm = ws.tau[j];
      (void)m.send_targets(in);
    };
    for (int k = 0; k < 50; ++k) step();  // enable
    // Paced like forcefreed first (1 kHz, bus deadline 60 % into the period): how often is a
    // drive's TPDO1 not in time, and the longest run of such cycles (the daemon faults at 3).
    {
      std::uint64_t fresh = 0, total = 0;
      auto next = Clock::now();
      for (int k = 0; k < 3000; ++k) {
        next += std::chrono::milliseconds(1);
        const auto wake = Clock::now();
        (void)m.collect(out, wake + std::chrono::microseconds(600));
        for (std::size_t i = 0; i < 6; ++i) fresh += out.drive[i].freshness == Freshness::Fresh ? 1 : 0;
        total += 6;
        (void)m.send_targets(in);
        std::this_thread::sleep_until(next);
      }
      std::uint32_t worst = 0;
      for (std::size_t i = 0; i < 6; ++i) worst = std::max(worst, m.health(i).max_consecutive_missed);
      g_paced_fresh = static_cast<double>(fresh) / static_cast<double>(total);
      g_paced_worst_missed = worst;
    }
    const auto steps0 = em->steps();
    const auto t0 = Clock::now();
    for (auto _ : state) step();
    const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
    const double sim = static_cast<double>(em->steps() - steps0) * 1e-3;
    g_ffsim_rtf = sim / wall;
    g_ffsim_cycle_us = 1e6 * wall / static_cast<double>(state.iterations());
    state.counters["rtf"] = g_ffsim_rtf;
  } else {
    state.SkipWithError(err.c_str());
  }
  io.reset();
  stop.store(true);
  emu.join();
  em.reset();
  (void)unlink_sim_bus(name, err);
  // The plant alone (PlantSim::step of one 1 ms period, 4 substeps), for comparison.
  if (truth) {
    ff::model::PlantSim p(*truth, r.plant->options);
    for (int j = 0; j < 6; ++j) p.set_current_command(j, 0.5);
    const auto t1 = Clock::now();
    for (int k = 0; k < 5000; ++k) p.step(std::chrono::milliseconds(1));
    g_plant_step_us = std::chrono::duration<double, std::micro>(Clock::now() - t1).count() / 5000;
  }
}
BENCHMARK(BM_ffsim_lockstep_demo_plant)->Iterations(5000)->Unit(benchmark::kMicrosecond);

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
  if (g_ffsim_rtf > 0) {
    std::printf("figure ffsim_real_time_factor_demo_6axis: %.1f\n", g_ffsim_rtf);
    std::printf("figure ffsim_lockstep_cycle_us: %.1f\n", g_ffsim_cycle_us);
  }
  if (g_plant_step_us > 0) std::printf("figure plant_step_1ms_us: %.1f\n", g_plant_step_us);
  if (g_paced_fresh > 0) {
    std::printf("figure ffsim_paced_1khz_fresh_ratio: %.4f\n", g_paced_fresh);
    std::printf("figure ffsim_paced_1khz_max_consecutive_missed: %u\n", g_paced_worst_missed);
  }
  return 0;
}
