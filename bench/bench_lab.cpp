// Benchmarks of the model lab core (tools/ffmodel/lab) and the ffmodel engine:
//   - compare + diagnose (in process, as the commands run them) on the generated log with the
//     shipped industrial robot: wall and CPU seconds, peak RSS (target < 2 s, < 1 GB);
//   - parsing a generated 600 000-row, 6-joint v1 log (current effort, temperatures,
//     commanded torques, mode, seq: what the recorder writes), MB/s and rows/s, peak RSS;
//   - the streamed least-squares core on a 600 000 x 10 regressor, and numpy's
//     np.linalg.lstsq on the same regressor (Debian python3-numpy; skipped if absent).
// Generated data lives in a temp dir that is removed at exit. Figures are printed as
// "figure NAME: VALUE UNIT" lines, then Google Benchmark runs the same work repeatedly.
#include <benchmark/benchmark.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <ctime>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "log/log_v1.hpp"
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/lab/least_squares.hpp"

namespace {

constexpr std::size_t kRows = 600000;
constexpr int kJoints = 6;
constexpr int kParams = 10;

std::filesystem::path g_dir;
std::filesystem::path g_log;
std::vector<double> g_x;  // kRows x kParams, row-major
std::vector<double> g_y;

double peak_rss_MB() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// CPU seconds of this process: less sensitive than wall time on a shared 2-core machine.
double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

void make_temp_dir() {
  std::string tmpl = (std::filesystem::temp_directory_path() / "ff_bench_lab.XXXXXX").string();
  if (!::mkdtemp(tmpl.data())) {
    std::perror("mkdtemp");
    std::exit(1);
  }
  g_dir = tmpl;
  g_log = g_dir / "log_600k_6j.csv";
}

// A plausible arm log: Fourier joint trajectories, currents with friction-like terms and
// noise, slowly rising temperatures. Streamed through LogWriter (no data held in memory).
void generate_log() {
  std::FILE* f = std::fopen(g_log.c_str(), "w");
  if (!f) {
    std::perror("fopen");
    std::exit(1);
  }
  ff::log::LogColumns cols;
  cols.joints = kJoints;
  cols.effort_kind = ff::log::EffortKind::current_A;
  cols.temp = cols.tau_cmd = cols.mode = cols.seq = true;
  ff::log::LogWriter w(f, cols, {{"rate_hz", "1000"}, {"robot", "bench-6"}});
  std::mt19937_64 rng(42);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::vector<double> q(kJoints), dq(kJoints), cur(kJoints), temp(kJoints), cmd(kJoints);
  for (std::size_t i = 0; i < kRows; ++i) {
    const double t = 1e-3 * static_cast<double>(i) + 2e-5 * nd(rng);
    for (int j = 0; j < kJoints; ++j) {
      const auto ju = static_cast<std::size_t>(j);
      const double wf = 0.3 + 0.1 * j;
      q[ju] = 0.8 * std::sin(wf * t + j) + 0.2 * std::sin(3 * wf * t);
      dq[ju] = 0.8 * wf * std::cos(wf * t + j) + 0.6 * wf * std::cos(3 * wf * t);
      cmd[ju] = 12.0 * std::cos(q[ju]) + 2.0 * std::tanh(20 * dq[ju]) + 0.5 * dq[ju];
      cur[ju] = cmd[ju] / 1.7 + 0.02 * nd(rng);
      temp[ju] = 25.0 + 15.0 * static_cast<double>(i) / kRows + 0.05 * nd(rng);
    }
    ff::log::LogRow r;
    r.t_s = 1e-3 * static_cast<double>(i);
    (void)t;
    r.q_rad = q;
    r.dq_rad_s = dq;
    r.effort = cur;
    r.temp_C = temp;
    r.tau_cmd_Nm = cmd;
    r.mode = i < kRows / 2 ? "teach" : "playback";
    r.seq = static_cast<std::int64_t>(i);
    w.write(r);
  }
  std::fclose(f);
}

void generate_regressor() {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> nd(0.0, 1.0);
  g_x.resize(kRows * kParams);
  g_y.resize(kRows);
  for (std::size_t i = 0; i < kRows; ++i) {
    const double v = std::sin(1e-3 * static_cast<double>(i));
    double* x = &g_x[i * kParams];
    // Friction-style regressors: sign, v, v^2 sign, v^3, ripple, offset, ...
    x[0] = v > 0 ? 1.0 : -1.0;
    x[1] = v;
    x[2] = v * std::abs(v);
    x[3] = v * v * v;
    x[4] = std::sin(7.0 * v);
    x[5] = std::cos(7.0 * v);
    x[6] = 1.0;
    x[7] = nd(rng);
    x[8] = std::tanh(30 * v);
    x[9] = std::exp(-std::abs(v) / 0.1) * x[0];
    double y = 0.0;
    for (int k = 0; k < kParams; ++k) y += (0.5 + 0.1 * k) * x[k];
    g_y[i] = y + 0.05 * nd(rng);
  }
}

ff::lab::LsResult ls_core() {
  ff::lab::LsAccumulator ne(kParams);
  for (std::size_t i = 0; i < kRows; ++i) {
    ne.add_row(std::span<const double>(&g_x[i * kParams], kParams), g_y[i]);
  }
  return ff::lab::solve(ne);
}

void write_npy(const std::filesystem::path& path, const double* data, std::size_t rows, std::size_t cols) {
  std::string dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (" + std::to_string(rows) +
                     (cols > 1 ? ", " + std::to_string(cols) + ")" : ",)") + ", }";
  const std::size_t preamble = 10;
  std::size_t total = preamble + dict.size() + 1;
  dict.append((64 - total % 64) % 64, ' ');
  dict += '\n';
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return;
  const unsigned char magic[8] = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0};
  std::fwrite(magic, 1, 8, f);
  const auto hl = static_cast<std::uint16_t>(dict.size());
  const unsigned char len[2] = {static_cast<unsigned char>(hl & 0xff), static_cast<unsigned char>(hl >> 8)};
  std::fwrite(len, 1, 2, f);
  std::fwrite(dict.data(), 1, dict.size(), f);
  std::fwrite(data, sizeof(double), rows * cols, f);
  std::fclose(f);
}

// Best-of-3 seconds of np.linalg.lstsq, or a negative value when numpy is not available.
double numpy_lstsq_seconds(std::string* why) {
  // The python3 on PATH may not be Debian's (pyenv, venv): fall back to /usr/bin/python3.
  std::string py;
  for (const char* cand : {"python3", "/usr/bin/python3"}) {
    const std::string probe = std::string(cand) + " -c 'import numpy' >/dev/null 2>&1";
    if (std::system(probe.c_str()) == 0) {
      py = cand;
      break;
    }
  }
  if (py.empty()) {
    *why = "numpy not importable by python3 or /usr/bin/python3 (Debian: python3-numpy)";
    return -1.0;
  }
  const auto xp = g_dir / "x.npy";
  const auto yp = g_dir / "y.npy";
  write_npy(xp, g_x.data(), kRows, kParams);
  write_npy(yp, g_y.data(), kRows, 1);
  const std::string cmd =
      py + " -c \"import numpy as np, time, sys; X=np.load(sys.argv[1]); y=np.load(sys.argv[2]); "
      "b=min((lambda t0: (np.linalg.lstsq(X, y, rcond=None), time.perf_counter()-t0)[1])(time.perf_counter()) "
      "for _ in range(3)); print(b)\" " +
      xp.string() + " " + yp.string();
  std::FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) {
    *why = "popen failed";
    return -1.0;
  }
  char buf[128] = {};
  const bool got = std::fgets(buf, sizeof buf, p) != nullptr;
  const int rc = ::pclose(p);
  if (!got || rc != 0) {
    *why = "numpy run failed";
    return -1.0;
  }
  return std::strtod(buf, nullptr);
}

void print_figures() {
  // Parse.
  const double file_MB = static_cast<double>(std::filesystem::file_size(g_log)) / 1e6;
  double best = 1e30;
  std::size_t rows = 0;
  std::size_t stored_doubles = 0;
  double best_cpu = 1e30;
  for (int rep = 0; rep < 3; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = cpu_seconds();
    const ff::log::Log log = ff::log::read_log_v1(g_log.string());
    best = std::min(best, seconds_since(t0));
    best_cpu = std::min(best_cpu, cpu_seconds() - c0);
    rows = log.rows;
    stored_doubles = log.t_s.size();
    for (const auto* g : {&log.q_rad, &log.dq_rad_s, &log.effort, &log.temp_C, &log.tau_cmd_Nm})
      for (const auto& c : *g) stored_doubles += c.size();
  }
  std::printf("figure log_file_MB: %.1f MB (%zu rows, %d joints)\n", file_MB, rows, kJoints);
  std::printf("figure parse_MB_s: %.0f MB/s (wall, best of 3)\n", file_MB / best);
  std::printf("figure parse_MB_s_cpu: %.0f MB/s (process CPU time)\n", file_MB / best_cpu);
  std::printf("figure parse_rows_s: %.3g rows/s\n", static_cast<double>(rows) / best);
  std::printf("figure parse_s: %.3f s\n", best);
  std::printf("figure parsed_columns_MB: %.0f MB\n", static_cast<double>(stored_doubles) * 8.0 / 1e6);
  std::printf("figure peak_rss_after_parse_MB: %.0f MB\n", peak_rss_MB());

  // compare + diagnose on the same log with the shipped 6-joint robot.
  {
    const auto lr = ff::ffmodel::load_robot(std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml");
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = cpu_seconds();
    const ff::log::Log log = ff::ffmodel::load_log(g_log.string(), lr.model, {});
    const double t_load = seconds_since(t0);
    const ff::ffmodel::Prediction p = ff::ffmodel::predict(lr.model, log);
    const double t_pred = seconds_since(t0);
    std::vector<int> joints{0, 1, 2, 3, 4, 5};
    const auto cj = ff::ffmodel::compare_json(lr.model, log, p, joints);
    const double t_cmp = seconds_since(t0);
    const auto d = ff::ffmodel::diagnose(lr.model, log, p, joints);
    const auto dj = ff::ffmodel::diagnose_json(log, d);
    const double wall = seconds_since(t0), cpu = cpu_seconds() - c0;
    std::printf("figure compare_diagnose_600k_6j_s: %.2f s wall (%.2f s CPU; read+ddq %.2f, predict %.2f, compare %.2f, "
                "diagnose %.2f)\n",
                wall, cpu, t_load, t_pred - t_load, t_cmp - t_pred, wall - t_cmp);
    std::printf("figure compare_diagnose_peak_rss_MB: %.0f MB\n", peak_rss_MB());
    benchmark::DoNotOptimize(cj.size() + dj.size());
  }

  // Least squares core.
  generate_regressor();
  double ls_best = 1e30;
  ff::lab::LsResult r;
  for (int rep = 0; rep < 3; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    r = ls_core();
    ls_best = std::min(ls_best, seconds_since(t0));
  }
  std::printf("figure ls_600k_x10_s: %.4f s (rank %d, condition %.3g)\n", ls_best, r.rank, r.condition);
  std::string why;
  const double np_s = numpy_lstsq_seconds(&why);
  if (np_s > 0.0) {
    std::printf("figure numpy_lstsq_600k_x10_s: %.4f s\n", np_s);
    std::printf("ratio ls_vs_numpy: %.2f (numpy time / ours: how many times faster we are)\n", np_s / ls_best);
  } else {
    std::printf("ratio ls_vs_numpy: skipped (%s)\n", why.c_str());
  }
  std::fflush(stdout);
}

void BM_ParseLog600k6j(benchmark::State& state) {
  const auto bytes = static_cast<std::int64_t>(std::filesystem::file_size(g_log));
  std::size_t rows = 0;
  for (auto _ : state) {
    const ff::log::Log log = ff::log::read_log_v1(g_log.string());
    rows = log.rows;
    benchmark::DoNotOptimize(log.t_s.data());
  }
  state.SetBytesProcessed(state.iterations() * bytes);
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(rows));
  state.counters["peak_rss_MB"] = peak_rss_MB();
}
BENCHMARK(BM_ParseLog600k6j)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_LsCore600kx10(benchmark::State& state) {
  for (auto _ : state) {
    const ff::lab::LsResult r = ls_core();
    benchmark::DoNotOptimize(r.params.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(kRows));
}
BENCHMARK(BM_LsCore600kx10)->Unit(benchmark::kMillisecond)->Iterations(5);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  make_temp_dir();
  const auto t0 = std::chrono::steady_clock::now();
  generate_log();
  std::printf("generated %s in %.2f s\n", g_log.c_str(), seconds_since(t0));
  print_figures();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::error_code ec;
  std::filesystem::remove_all(g_dir, ec);
  return 0;
}
