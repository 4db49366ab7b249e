// Wake-up latency of forcefreed's RT loop against cyclictest (Debian rt-tests), same
// priority, period and duration, in one run, idle and with the other core loaded
// (stress-ng). Prints p50, p99, p99.9, max and wake-ups later than one period for both, and
// `ratio` lines (ours / cyclictest: <= 1 is as good). Not a CTest test: it takes minutes and
// only means something with root (SCHED_FIFO). On a shared VM without PREEMPT_RT only the
// ratios mean anything.
//
//   build/bench/bench_latency [--seconds 60] [--priority 80] [--period-us 1000] [--cpu 1]
//
// Our side is the real loop: rt::RtThread (SCHED_FIFO, mlockall, prefaulted stack) running
// daemon::RtLoop over a ControlCycle of the shipped robot in disabled mode with a drive
// seam that answers at once (no bus), so the figure is the loop's own wake-up latency.
#include "config/robot_loader.hpp"
#include "daemon/rt_loop.hpp"
#include "rt/rt_thread.hpp"

#include <cmath>
#include <limits>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace ff;

struct NullIo final : daemon::DriveIo {
  int n;
  explicit NullIo(int joints) : n(joints) {}
  int joints() const noexcept override { return n; }
  daemon::DriveIoStatus read(std::array<daemon::JointActual, daemon::kJ>& out, std::int64_t) noexcept override {
    for (int j = 0; j < n; ++j) out[j].fresh = true;
    return {};
  }
  daemon::DriveIoStatus write(const std::array<double, daemon::kJ>&, daemon::PowerRequest) noexcept override { return {}; }
};

struct Stats {
  double p50 = 0, p99 = 0, p999 = 0, max = 0;
  std::uint64_t late = 0, n = 0;
};

Stats from_bins(const std::vector<std::uint64_t>& bins, double max_us, double period_us) {
  Stats s;
  for (auto b : bins) s.n += b;
  auto pct = [&](double p) {
    const auto rank = static_cast<std::uint64_t>(p * static_cast<double>(s.n - 1)) + 1;
    std::uint64_t seen = 0;
    for (size_t i = 0; i < bins.size(); ++i) {
      seen += bins[i];
      if (seen >= rank) return static_cast<double>(i);
    }
    return max_us;
  };
  if (s.n == 0) return s;
  s.p50 = pct(0.5);
  s.p99 = pct(0.99);
  s.p999 = pct(0.999);
  s.max = max_us;
  for (size_t i = static_cast<size_t>(period_us); i < bins.size(); ++i) s.late += bins[i];
  return s;
}

Stats run_ours(int seconds, int priority, int cpu, int period_us) {
  const auto r = config::load_robot_file(std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml");
  std::string err;
  auto model = model::Model::build(*r.robot, &err);
  NullIo io(model->joints());
  auto cycle = std::make_unique<daemon::ControlCycle>(*model, io, daemon::CycleConfig{}, true);
  daemon::RtLoop loop(*cycle, std::chrono::microseconds(period_us));
  std::atomic<bool> stop{false};
  rt::RtConfig cfg;
  cfg.priority = priority;
  cfg.cpu = cpu;
  rt::RtThread t;
  rt::RtReport report;
  if (!t.start(cfg, [&] { loop.run(stop); }, true, report)) {
    std::fprintf(stderr, "cannot start the loop: %s\n", report.summary().c_str());
    std::exit(1);
  }
  std::printf("our loop: %s\n", report.summary().c_str());
  // Drain the telemetry ring like the recorder does, so the cycle's pushes succeed.
  auto until = std::chrono::steady_clock::now() + std::chrono::seconds(seconds);
  daemon::TelemetrySample s;
  while (std::chrono::steady_clock::now() < until) {
    while (cycle->telemetry().pop(s)) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  stop = true;
  t.join();
  const auto& h = loop.wakeup_latency();
  std::vector<std::uint64_t> bins;
  // rt::LatencyHistogram has 1 us bins; rebuild them through count_above.
  std::uint64_t above_prev = h.count();
  for (int us = 1; us <= rt::LatencyHistogram::kBins; ++us) {
    const std::uint64_t above = h.count_above(std::chrono::microseconds(us));
    bins.push_back(above_prev - above);
    above_prev = above;
  }
  bins.push_back(above_prev);
  return from_bins(bins, static_cast<double>(h.max().count()) / 1000.0, period_us);
}

Stats run_cyclictest(int seconds, int priority, int cpu, int period_us) {
  char cmd[256];
  std::snprintf(cmd, sizeof cmd, "cyclictest -m -q -p %d -i %d -D %d -a %d -h 10000 2>/dev/null", priority, period_us,
                seconds, cpu);
  std::FILE* p = popen(cmd, "r");
  Stats none;
  if (p == nullptr) return none;
  std::vector<std::uint64_t> bins(10001, 0);
  char line[512];
  double max_us = 0;
  while (std::fgets(line, sizeof line, p)) {
    unsigned long bin = 0, count = 0;
    if (line[0] != '#' && std::sscanf(line, "%lu %lu", &bin, &count) == 2 && bin < bins.size()) bins[bin] += count;
    unsigned long m = 0;
    if (std::sscanf(line, "# Max Latencies: %lu", &m) == 1) max_us = static_cast<double>(m);
  }
  if (pclose(p) != 0 && max_us == 0) return none;
  return from_bins(bins, max_us, period_us);
}

void print(const char* who, const Stats& s) {
  std::printf("%-11s n=%8llu p50 %6.0f us  p99 %6.0f us  p99.9 %6.0f us  max %7.0f us  late(>period) %llu\n", who,
              static_cast<unsigned long long>(s.n), s.p50, s.p99, s.p999, s.max, static_cast<unsigned long long>(s.late));
}

void compare(const char* label, const Stats& ours, const Stats& cyc) {
  auto ratio = [](double a, double b) { return b > 0 ? a / b : (a > 0 ? std::numeric_limits<double>::infinity() : 1.0); };
  std::printf("ratio %s_p50: %.2f\nratio %s_p99: %.2f\nratio %s_p999: %.2f (target <= 1.2)\nratio %s_max: %.2f\n", label,
              ratio(ours.p50, cyc.p50), label, ratio(ours.p99, cyc.p99), label, ratio(ours.p999, cyc.p999), label,
              ratio(ours.max, cyc.max));
  std::printf("figure %s_late_ours: %llu\nfigure %s_late_cyclictest: %llu (target: ours <= cyclictest)\n", label,
              static_cast<unsigned long long>(ours.late), label, static_cast<unsigned long long>(cyc.late));
}

}  // namespace

int main(int argc, char** argv) {
  int seconds = 60, priority = 80, period_us = 1000, cpu = 1;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    const int v = std::atoi(argv[i + 1]);
    if (a == "--seconds") seconds = v;
    else if (a == "--priority") priority = v;
    else if (a == "--period-us") period_us = v;
    else if (a == "--cpu") cpu = v;
    else {
      std::fprintf(stderr, "usage: bench_latency [--seconds S] [--priority P] [--period-us U] [--cpu C]\n");
      return 2;
    }
  }
  if (std::system("command -v cyclictest >/dev/null") != 0) {
    std::fprintf(stderr, "cyclictest not found: apt-get install rt-tests\n");
    return 1;
  }
  const bool have_stress = std::system("command -v stress-ng >/dev/null") == 0;
  for (const bool loaded : {false, true}) {
    if (loaded && !have_stress) {
      std::printf("loaded run skipped: apt-get install stress-ng\n");
      break;
    }
    const char* label = loaded ? "loaded" : "idle";
    if (loaded) {
      char cmd[160];
      std::snprintf(cmd, sizeof cmd, "stress-ng --cpu 1 --taskset %d --timeout %ds --quiet &", cpu == 0 ? 1 : 0, 2 * seconds + 5);
      if (std::system(cmd) != 0) std::printf("stress-ng failed to start\n");
    }
    std::printf("== %s, %d s, priority %d, period %d us, cpu %d\n", label, seconds, priority, period_us, cpu);
    const Stats ours = run_ours(seconds, priority, cpu, period_us);
    const Stats cyc = run_cyclictest(seconds, priority, cpu, period_us);
    print("forcefreed", ours);
    print("cyclictest", cyc);
    compare(label, ours, cyc);
    if (loaded && std::system("pkill -x stress-ng") != 0) {
    }
  }
  return 0;
}
