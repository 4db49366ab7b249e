// Shared by the benchmarks: a reporter that keeps each benchmark's median, and the
// paper's robot.
#pragma once

#include "model/robot_model.hpp"

#include <benchmark/benchmark.h>

#include <map>
#include <string>

namespace ff::bench {

// CPU time, not wall time: on a shared machine preemption inflates wall time but not the
// work done. Both are in the table above the figures.
class MedianReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs)
      if (r.aggregate_name == "median" || (r.aggregate_name.empty() && !medians_.count(r.run_name.function_name)))
        medians_[r.run_name.function_name] = r.GetAdjustedCPUTime() * unit_ns(r.time_unit);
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

// The paper's robot as shipped (config/robots/industrial-6kg-1400mm.yaml).
model::Model paper_robot();

}  // namespace ff::bench
