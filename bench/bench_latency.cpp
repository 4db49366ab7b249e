// Wake-up latency of forcefreed's RT loop against cyclictest (Debian rt-tests), same
// priority, period, CPU and duration, idle and with the other core loaded (stress-ng).
// Prints p50, p99, p99.9, max and wake-ups later than one period for both, and `ratio` lines
// (ours / cyclictest: <= 1 is as good). Not a CTest test: it takes minutes and only means
// something with root (SCHED_FIFO). On a shared VM without PREEMPT_RT only the ratios mean
// anything.
//
//   build/bench/bench_latency [--seconds 60] [--slice-seconds 5] [--priority 80] [--period-us 1000]
//                             [--cpu 1] [--helper-cpu C] [--only ours|cyclictest]
//
// --seconds is the measured time of EACH side per condition. The two sides take turns in
// slices of --slice-seconds (ours, cyclictest, cyclictest, ours, ...: ABBA, so neither always
// goes first) and each side's slices are summed: on a shared machine the noise drifts over
// tens of seconds, and two 20 s windows one after the other once gave an idle p99.9 of 728 us
// for ours and 121 us for cyclictest although the loops behave alike (cyclictest against
// itself in consecutive 10 s windows varies 2-6x at p99.9 on the same VM). The per-slice
// p99.9 of both sides is printed so the spread is visible, and the median of the per-slice
// ratios. cyclictest's histogram overflows (>= 10 ms) count in its overflow bin like ours.
// cyclictest also holds /dev/cpu_dma_latency at 0 and pins its main thread to the measured
// CPU; on the 2-vCPU VM (no cpuidle driver) neither changed its figures in A/B runs, nor did
// where our helper thread runs.
//
// Our side is the real loop: rt::RtThread (SCHED_FIFO, mlockall, prefaulted stack) running
// daemon::RtLoop over a ControlCycle of the shipped robot in disabled mode with a drive
// seam that answers at once (no bus), so the figure is the loop's own wake-up latency. The
// bench's helper (this thread, draining the telemetry ring every 5 ms like the recorder) runs
// on the other CPUs (--helper-cpu: one CPU for it, -1 any CPU), not on the measured one.
#include "config/robot_loader.hpp"
#include "daemon/rt_loop.hpp"
#include "rt/rt_thread.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <sched.h>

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

// 1 us bins 0..9999 and the overflow bin (>= 10 ms), like rt::LatencyHistogram and cyclictest -h 10000.
struct Bins {
  std::vector<std::uint64_t> bins = std::vector<std::uint64_t>(rt::kHistogramBins + 1, 0);
  double max_us = 0;
  void add(const Bins& o) {
    for (std::size_t i = 0; i < bins.size(); ++i) bins[i] += o.bins[i];
    max_us = std::max(max_us, o.max_us);
  }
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

// Pins the calling thread (the helper) to `cpu`, or to every CPU but `avoid` for cpu == -2;
// -1 leaves it alone. Restores the old affinity on destruction.
class HelperAffinity {
 public:
  HelperAffinity(int cpu, int avoid) {
    if (cpu == -1 || sched_getaffinity(0, sizeof old_, &old_) != 0) return;
    cpu_set_t set;
    CPU_ZERO(&set);
    if (cpu >= 0) {
      CPU_SET(cpu, &set);
    } else {
      set = old_;
      CPU_CLR(avoid, &set);
      if (CPU_COUNT(&set) == 0) return;  // one CPU only: nowhere else to go
    }
    changed_ = sched_setaffinity(0, sizeof set, &set) == 0;
  }
  ~HelperAffinity() {
    if (changed_) (void)sched_setaffinity(0, sizeof old_, &old_);
  }

 private:
  cpu_set_t old_{};
  bool changed_ = false;
};

Bins run_ours(int seconds, int priority, int cpu, int helper_cpu, int period_us, bool say) {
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
  if (say) std::printf("our loop: %s\n", report.summary().c_str());
  // Drain the telemetry ring like the recorder does, so the cycle's pushes succeed.
  const HelperAffinity away(helper_cpu, cpu);
  auto until = std::chrono::steady_clock::now() + std::chrono::seconds(seconds);
  daemon::TelemetrySample s;
  while (std::chrono::steady_clock::now() < until) {
    while (cycle->telemetry().pop(s)) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  stop = true;
  t.join();
  auto counts = std::make_unique<rt::HistogramCounts>();
  loop.wakeup_latency().copy_to(*counts);
  Bins b;
  b.bins.assign(counts->bins.begin(), counts->bins.end());
  b.max_us = static_cast<double>(counts->max_ns) / 1000.0;
  return b;
}

Bins run_cyclictest(int seconds, int priority, int cpu, int period_us) {
  char cmd[256];
  std::snprintf(cmd, sizeof cmd, "cyclictest -m -q -p %d -i %d -D %d -a %d -h %d 2>/dev/null", priority, period_us,
                seconds, cpu, rt::kHistogramBins);
  std::FILE* p = popen(cmd, "r");
  Bins b;
  if (p == nullptr) return b;
  char line[512];
  while (std::fgets(line, sizeof line, p)) {
    unsigned long bin = 0, count = 0, m = 0;
    if (line[0] != '#' && std::sscanf(line, "%lu %lu", &bin, &count) == 2 && bin < b.bins.size() - 1) b.bins[bin] += count;
    if (std::sscanf(line, "# Max Latencies: %lu", &m) == 1) b.max_us = static_cast<double>(m);
    // Wake-ups of 10 ms and more are not in the histogram lines, only counted here.
    if (std::sscanf(line, "# Histogram Overflows: %lu", &m) == 1) b.bins.back() += m;
  }
  if (pclose(p) != 0 && b.max_us == 0) return Bins{};
  return b;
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

double p999_us(const Bins& b, int period_us) { return from_bins(b.bins, b.max_us, period_us).p999; }

}  // namespace

int main(int argc, char** argv) {
  int seconds = 60, slice = 5, priority = 80, period_us = 1000, cpu = 1, helper_cpu = -2;
  bool ours_on = true, cyc_on = true;
  for (int i = 1; i < argc; i += 2) {
    const std::string a = argv[i];
    const std::string v = i + 1 < argc ? argv[i + 1] : "";
    char* end = nullptr;
    const long n = std::strtol(v.c_str(), &end, 10);
    const bool num = !v.empty() && *end == '\0';
    if (a == "--seconds" && num && n >= 1) seconds = static_cast<int>(n);
    else if (a == "--slice-seconds" && num && n >= 1) slice = static_cast<int>(n);
    else if (a == "--priority" && num && n >= 1 && n <= 99) priority = static_cast<int>(n);
    else if (a == "--period-us" && num && n >= 50) period_us = static_cast<int>(n);
    else if (a == "--cpu" && num && n >= 0) cpu = static_cast<int>(n);
    else if (a == "--helper-cpu" && num && n >= -1) helper_cpu = static_cast<int>(n);
    else if (a == "--only" && (v == "ours" || v == "cyclictest")) {
      ours_on = v == "ours";
      cyc_on = !ours_on;
    } else {
      std::fprintf(stderr,
                   "usage: bench_latency [--seconds S] [--slice-seconds S] [--priority P] [--period-us U] [--cpu C] [--helper-cpu C]"
                   " [--only ours|cyclictest]\n");
      return 2;
    }
  }
  const int ncpu = static_cast<int>(std::thread::hardware_concurrency());
  if (cpu >= ncpu || helper_cpu >= ncpu) {
    std::fprintf(stderr, "bench_latency: this machine has %d CPUs\n", ncpu);
    return 2;
  }
  if (cyc_on && std::system("command -v cyclictest >/dev/null") != 0) {
    std::fprintf(stderr, "cyclictest not found: apt-get install rt-tests\n");
    return 1;
  }
  slice = std::min(slice, seconds);
  const int slices = (seconds + slice - 1) / slice;
  const bool have_stress = std::system("command -v stress-ng >/dev/null") == 0;
  for (const bool loaded : {false, true}) {
    if (loaded && !have_stress) {
      std::printf("loaded run skipped: apt-get install stress-ng\n");
      break;
    }
    const char* label = loaded ? "loaded" : "idle";
    if (loaded) {
      char cmd[160];
      std::snprintf(cmd, sizeof cmd, "stress-ng --cpu 1 --taskset %d --timeout %ds --quiet &", cpu == 0 ? 1 : 0, 2 * seconds + 5 * slices + 5);
      if (std::system(cmd) != 0) std::printf("stress-ng failed to start\n");
    }
    std::printf("== %s, %d s each in %d slices, priority %d, period %d us, cpu %d\n", label, seconds, slices, priority, period_us, cpu);
    Bins ours, cyc;
    std::string per_slice_ours, per_slice_cyc;
    std::vector<double> p999_ours, p999_cyc;
    for (int k = 0; k < slices; ++k) {
      const int s = std::min(slice, seconds - k * slice);
      const bool ours_first = k % 4 == 0 || k % 4 == 3;  // ABBA
      for (int turn = 0; turn < 2; ++turn) {
        char buf[32];
        if ((turn == 0) == ours_first) {
          if (!ours_on) continue;
          const Bins b = run_ours(s, priority, cpu, helper_cpu, period_us, k == 0);
          ours.add(b);
          p999_ours.push_back(p999_us(b, period_us));
          std::snprintf(buf, sizeof buf, " %.0f", p999_ours.back());
          per_slice_ours += buf;
        } else {
          if (!cyc_on) continue;
          const Bins b = run_cyclictest(s, priority, cpu, period_us);
          cyc.add(b);
          p999_cyc.push_back(p999_us(b, period_us));
          std::snprintf(buf, sizeof buf, " %.0f", p999_cyc.back());
          per_slice_cyc += buf;
        }
      }
    }
    const Stats so = from_bins(ours.bins, ours.max_us, period_us), sc = from_bins(cyc.bins, cyc.max_us, period_us);
    if (ours_on) print("forcefreed", so);
    if (cyc_on) print("cyclictest", sc);
    if (ours_on) std::printf("p99.9 per slice, forcefreed [us]:%s\n", per_slice_ours.c_str());
    if (cyc_on) std::printf("p99.9 per slice, cyclictest [us]:%s\n", per_slice_cyc.c_str());
    if (ours_on && cyc_on) {
      compare(label, so, sc);
      // The median over slices of ours / cyclictest in the same slice: robust against the one
      // slice in which the host stalled for one side only.
      std::vector<double> r;
      for (std::size_t k = 0; k < p999_ours.size() && k < p999_cyc.size(); ++k)
        r.push_back(p999_cyc[k] > 0 ? p999_ours[k] / p999_cyc[k] : 1.0);
      std::sort(r.begin(), r.end());
      if (!r.empty())
        std::printf("ratio %s_p999_slice_median: %.2f (range %.2f .. %.2f)\n", label,
                    r.size() % 2 ? r[r.size() / 2] : 0.5 * (r[r.size() / 2 - 1] + r[r.size() / 2]), r.front(), r.back());
    }
    if (loaded && std::system("pkill -x stress-ng") != 0) {
    }
  }
  return 0;
}
