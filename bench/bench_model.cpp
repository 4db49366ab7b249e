// Model benchmarks, side by side in one binary on the same robot and the same random
// states: our full RNEA, our gravity-only G(q), the whole 6-joint teaching law, and Orocos
// KDL's ChainIdSolver_RNE. Prints `ratio <name>: <value>` (how many times faster we are)
// and `figure <name>: <value>` lines after Google Benchmark's table.
#include "bench_common.hpp"
#include "kdl_chain.hpp"

#include "model/compensation.hpp"
#include "model/cpu_dispatch.hpp"
#include "model/rnea.hpp"

#include <benchmark/benchmark.h>
#include <kdl/chainidsolver_recursive_newton_euler.hpp>

#include <random>
#include <vector>

namespace {

using namespace ff::model;

struct Fixture {
  Model model;
  Workspace ws;
  std::vector<VecJ> q, dq, ddq;
  explicit Fixture(Model m) : model(std::move(m)), ws(model) {
    std::mt19937 rng(42);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    const int n = model.joints();
    for (int k = 0; k < 1024; ++k) {
      VecJ a(n), b(n), c(n);
      for (int i = 0; i < n; ++i) {
        a[i] = 2.5 * u(rng);
        b[i] = 1.5 * u(rng);
        c[i] = 5.0 * u(rng);
      }
      q.push_back(a);
      dq.push_back(b);
      ddq.push_back(c);
    }
  }
};

Fixture& fixture() {
  static Fixture f(ff::bench::paper_robot());
  return f;
}

void BM_rnea_full(benchmark::State& st) {
  Fixture& f = fixture();
  size_t k = 0;
  for (auto _ : st) {
    inverse_dynamics(f.model, f.ws, f.q[k], f.dq[k], f.ddq[k]);
    benchmark::DoNotOptimize(f.ws.tau.data());
    k = (k + 1) & 1023;
  }
}

void BM_gravity(benchmark::State& st) {
  Fixture& f = fixture();
  size_t k = 0;
  for (auto _ : st) {
    gravity_torque(f.model, f.ws, f.q[k]);
    benchmark::DoNotOptimize(f.ws.tau.data());
    k = (k + 1) & 1023;
  }
}

void BM_teach_law_6j(benchmark::State& st) {
  Fixture& f = fixture();
  const TeachSettings s = TeachSettings::from_model(f.model);
  ShaperState shaper;
  TeachOutput out;
  TeachInput in;
  in.temp_C = VecJ::Constant(f.model.joints(), 40.0);
  size_t k = 0;
  for (auto _ : st) {
    in.q_rad = f.q[k];
    in.dq_rad_s = f.dq[k] * 0.1;
    in.t += std::chrono::milliseconds(1);
    teach_torque(f.model, f.ws, s, in, std::chrono::milliseconds(1), shaper, out);
    benchmark::DoNotOptimize(out.tau_Nm.data());
    k = (k + 1) & 1023;
  }
}

void BM_kdl_rne(benchmark::State& st) {
  Fixture& f = fixture();
  const int n = f.model.joints();
  const KDL::Chain chain = ff::testing::to_kdl(f.model);
  const auto& g = f.model.gravity();
  KDL::ChainIdSolver_RNE solver(chain, KDL::Vector(g.x(), g.y(), g.z()));
  std::vector<KDL::JntArray> th, dth, ddth;
  for (size_t k = 0; k < 1024; ++k) {
    KDL::JntArray a(n), b(n), c(n);
    ff::testing::to_kdl_joints(f.model, f.q[k], f.dq[k], f.ddq[k], a, b, c);
    th.push_back(a);
    dth.push_back(b);
    ddth.push_back(c);
  }
  KDL::JntArray tau(n);
  KDL::Wrenches none(n, KDL::Wrench::Zero());
  size_t k = 0;
  for (auto _ : st) {
    solver.CartToJnt(th[k], dth[k], ddth[k], none, tau);
    benchmark::DoNotOptimize(tau.data.data());
    k = (k + 1) & 1023;
  }
}

BENCHMARK(BM_rnea_full)->Repetitions(9)->ReportAggregatesOnly(true);
BENCHMARK(BM_gravity)->Repetitions(9)->ReportAggregatesOnly(true);
BENCHMARK(BM_teach_law_6j)->Repetitions(9)->ReportAggregatesOnly(true);
BENCHMARK(BM_kdl_rne)->Repetitions(9)->ReportAggregatesOnly(true);

}  // namespace

int main(int argc, char** argv) {
  // Repetitions of ours and KDL's interleaved in random order, so that a load change on this
  // shared machine hits both sides of a ratio alike (a flag given on the command line wins).
  std::vector<char*> args(argv, argv + argc);
  char interleave[] = "--benchmark_enable_random_interleaving=true";
  args.insert(args.begin() + 1, interleave);
  int args_n = static_cast<int>(args.size());
  benchmark::Initialize(&args_n, args.data());
  ff::bench::MedianReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  const double rnea = reporter.median_ns("BM_rnea_full"), grav = reporter.median_ns("BM_gravity");
  const double teach = reporter.median_ns("BM_teach_law_6j"), kdl = reporter.median_ns("BM_kdl_rne");
  std::printf("figure hot_path_isa: %s (model/cpu_dispatch.hpp; KDL as Debian builds it)\n", hot_path_isa());
  std::printf("figure rnea_full_median_ns: %.1f\n", rnea);
  std::printf("figure gravity_median_ns: %.1f\n", grav);
  std::printf("figure teach_law_6j_median_ns: %.1f (target <= 1000)\n", teach);
  std::printf("figure kdl_rne_median_ns: %.1f\n", kdl);
  std::printf("ratio rnea_vs_kdl: %.2f (target >= 5)\n", kdl / rnea);
  std::printf("ratio gravity_vs_kdl: %.2f\n", kdl / grav);
  benchmark::Shutdown();
  return 0;
}
