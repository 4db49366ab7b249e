// Benchmark of `ffmodel identify --rigid-body` on the Franka Panda log (shared/data/real/
// panda_gaz2019: 20 544 rows, 7 joints): the whole command in process (read, ddq, split
// 70/30, regressor, base parameters, physical fit, splice, re-load, scoring), wall and CPU
// seconds, best of 3, with the defaults and with the options that reach issue 9's 0.85 x
// (--friction-form coulomb-viscous --inertia). Target (issue 9): < 2 s on the 2-core machine.
// Prints "figure identify_rigid_body_panda_s: ..." and "figure
// identify_rigid_body_panda_cv_inertia_s: ..." (skipped, saying so, without the data). Not a test.
#include "tools/ffmodel/commands.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include <unistd.h>

namespace {

double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

}  // namespace

int main() {
  namespace fs = std::filesystem;
  const char* env = std::getenv("FF_SHARED_DIR");
  const fs::path shared = env ? fs::path(env) : fs::path(FF_SOURCE_DIR) / ".." / "shared";
  const std::string log = (shared / "data/real/panda_gaz2019/panda_exciting_traj_1.csv").string();
  if (!fs::exists(log)) {
    std::printf("figure identify_rigid_body_panda_s: skipped (no %s; set FF_SHARED_DIR)\n", log.c_str());
    return 0;
  }
  const fs::path tmp = fs::temp_directory_path() / ("ff_bench_rb_" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  const std::string config = std::string(FF_SOURCE_DIR) + "/config/robots/franka-panda.yaml";
  const std::string out = (tmp / "out.yaml").string(), hist = (tmp / "hist").string();
  const std::vector<std::string> base = {"ffmodel", "identify", "--rigid-body", "--config", config, "--log", log,
                                         "--holdout", "0.3", "--out", out, "--history", hist};
  const std::pair<const char*, std::vector<std::string>> variants[] = {
      {"identify_rigid_body_panda_s", {}},
      {"identify_rigid_body_panda_cv_inertia_s", {"--friction-form", "coulomb-viscous", "--inertia"}}};
  for (const auto& [figure, extra] : variants) {
    std::vector<std::string> args = base;
    args.insert(args.end(), extra.begin(), extra.end());
    double best = 1e30, best_cpu = 1e30;
    for (int rep = 0; rep < 3; ++rep) {
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      const auto t0 = std::chrono::steady_clock::now();
      const double c0 = cpu_seconds();
      const int rc = ff::ffmodel::cmd_identify(static_cast<int>(argv.size()), argv.data(), 2);
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const double cpu = cpu_seconds() - c0;
      if (rc != 0) {
        std::fprintf(stderr, "identify --rigid-body failed: exit %d\n", rc);
        return 1;
      }
      best = std::min(best, wall);
      best_cpu = std::min(best_cpu, cpu);
    }
    std::printf("figure %s: %.3f s wall, %.3f s CPU (best of 3; target < 2 s)\n", figure, best, best_cpu);
  }
  fs::remove_all(tmp);
  return 0;
}
