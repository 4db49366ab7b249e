// Benchmark of `ffmodel fit` (tools/ffmodel/lab/fit.hpp) on a generated 600 000-row, 6-joint
// log: the shipped industrial robot simulated (model::PlantSim, tests/tools/lab_sim.hpp) for
// 600 s at 1 kHz with every joint moving and two effects its config lacks (Stribeck on J1, a
// position ripple on J4), 1 % current noise. The whole command in process (read, ddq, 70/30
// split, the rounds of diagnose/add/validate, splice, re-load, scoring), wall and CPU seconds.
// Target (issue 9): < 10 s on the 2-core machine. Prints "figure fit_600k_6j_s: ...". Not a test.
#include "lab_sim.hpp"
#include "tools/ffmodel/commands.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <string>
#include <vector>

#include <unistd.h>

namespace {

double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main() {
  namespace fs = std::filesystem;
  using ff::model::VecJ;
  const fs::path tmp = fs::temp_directory_path() / ("ff_bench_fit_" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  const std::string config = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";
  const std::string log = (tmp / "log_600k_6j.csv").string();
  {
    const auto t0 = std::chrono::steady_clock::now();
    const auto cfg = ff::testing::build(ff::testing::industrial_description());
    auto truth = cfg;
    truth = ff::testing::with_effect(truth, 0, {"stribeck", {{"delta_fs_Nm", 12.0}, {"vs_rad_s", 0.1}, {"exponent", 1.3}}});
    truth = ff::testing::with_effect(truth, 3, {"position_ripple", {{"period_rad", 2 * M_PI / 16}, {"a1_Nm", 0.4}, {"b1_Nm", 0.2}}});
    ff::testing::SimOptions o;
    o.duration_s = 600.0;
    for (int j = 0; j < 6; ++j) o.current_noise_A.push_back(0.01 * cfg.joint(j).rated_current_A);
    const ff::model::ConstantVelocitySteps s1(-0.3, 0.3, {0.6, 0.3, 0.15, 0.08}, 4.0), s4(-0.7, 0.7, {0.3, 0.6}, 3.0);
    const auto ref = [s1, s4](double t, VecJ& q, VecJ& dq, VecJ& ddq) {
      q = VecJ::Zero(6);
      q << 0.0, 0.4, -0.5, 0.0, 0.6, 0.0;
      dq = VecJ::Zero(6);
      ddq = VecJ::Zero(6);
      const auto a = s1.sample(std::fmod(t, s1.duration_s())), b = s4.sample(std::fmod(t, s4.duration_s()));
      q[0] += a.q, dq[0] = a.dq, ddq[0] = a.ddq;
      q[3] += b.q, dq[3] = b.dq, ddq[3] = b.ddq;
      // Slow sines on J2, J3, J5, J6 (gravity and inertia change along the log).
      const struct { int j; double amp, w, ph; } s[] = {{1, 0.4, 0.5, 0.0}, {2, 0.5, 0.37, 1.0}, {4, 0.5, 0.61, 0.5}, {5, 0.8, 0.83, 2.0}};
      for (const auto& x : s) {
        q[x.j] += x.amp * std::sin(x.w * t + x.ph);
        dq[x.j] = x.amp * x.w * std::cos(x.w * t + x.ph);
        ddq[x.j] = -x.amp * x.w * x.w * std::sin(x.w * t + x.ph);
      }
    };
    const auto lg = ff::testing::simulate(truth, cfg, ref, o);
    ff::testing::write_log(lg, log);
    std::printf("generated %s (%zu rows, 6 joints, %.0f MB) in %.1f s\n", log.c_str(), lg.rows,
                static_cast<double>(fs::file_size(log)) / 1e6, seconds_since(t0));
  }
  const std::string out = (tmp / "out.yaml").string(), hist = (tmp / "hist").string();
  std::vector<std::string> args = {"ffmodel", "fit", "--config", config, "--log", log, "--holdout", "0.3",
                                   "--out", out, "--history", hist};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = cpu_seconds();
  int rc = 1;
  try {
    rc = ff::ffmodel::cmd_fit(static_cast<int>(argv.size()), argv.data(), 2);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fit failed: %s\n", e.what());
  }
  const double wall = seconds_since(t0), cpu = cpu_seconds() - c0;
  if (rc != 0) {
    std::fprintf(stderr, "fit failed: exit %d\n", rc);
    fs::remove_all(tmp);
    return 1;
  }
  std::printf("figure fit_600k_6j_s: %.2f s wall, %.2f s CPU (target < 10 s)\n", wall, cpu);
  fs::remove_all(tmp);
  return 0;
}
