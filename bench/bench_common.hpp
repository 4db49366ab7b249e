// Shared by the benchmarks: a reporter that keeps each benchmark's median, the paper's
// robot, and the KDL chain of a model (same mapping as tests/model/rnea_test.cpp).
#pragma once

#include "model/robot_model.hpp"

#include <benchmark/benchmark.h>
#include <kdl/chain.hpp>

#include <map>
#include <string>

namespace ff::bench {

class MedianReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs)
      if (r.aggregate_name == "median" || (r.aggregate_name.empty() && !medians_.count(r.run_name.function_name)))
        medians_[r.run_name.function_name] = r.GetAdjustedRealTime() * unit_ns(r.time_unit);
    ConsoleReporter::ReportRuns(runs);
  }
  double median_ns(const std::string& name) const {
    const auto it = medians_.find(name);
    return it == medians_.end() ? 0.0 : it->second;
  }

 private:
  static double unit_ns(benchmark::TimeUnit u) {
    switch (u) {
      case benchmark::kNanosecond: return 1.0;
      case benchmark::kMicrosecond: return 1e3;
      case benchmark::kMillisecond: return 1e6;
      default: return 1e9;
    }
  }
  std::map<std::string, double> medians_;
};

model::Model paper_robot();
KDL::Chain to_kdl(const model::Model& m);

}  // namespace ff::bench
