// compare: the error of a model on a log, per joint (rmse, noise, whiteness, bins, worst
// regions). See tools/ffmodel/README.md for the figures. Not RT.
#pragma once

#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/lab/predict.hpp"
#include "tools/ffmodel/lab/stats.hpp"

#include <vector>

namespace ff::ffmodel::lablib {

struct JointScore {
  int joint = 0;  // 1-based
  lab::FitStats moving;  // rest excluded
  lab::FitStats all;
  lab::NoiseEstimate noise;
  lab::Whiteness whiteness;
  std::size_t excluded_at_rest = 0;
};
JointScore score_joint(const log::Log& log, const Prediction& p, int joint0);
// Whiteness band used by compare and diagnose: two-sided 99.9 % (z = 3.29), so that pure
// noise on 6-7 joints is rarely called coloured (per joint P(>= 2 of 25 lags outside) < 1e-3).
inline constexpr double kWhitenessZ = 3.29;

Json compare_json(const model::Model& m, const log::Log& log, const Prediction& p,
                  const std::vector<int>& joints0);
Json whiteness_json(const lab::Whiteness& w);

}  // namespace ff::ffmodel::lablib
