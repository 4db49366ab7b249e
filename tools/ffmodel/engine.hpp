// The ffmodel commands' view of the model lab library (tools/ffmodel/lab/: predict, compare,
// candidates, diagnose, add; namespace lablib). The library returns Result<T>; the wrappers
// here are the CLI's: they map a LabError to CliError with the exit code (invalid input 2,
// runtime failure 1). Not RT.
#pragma once

#include "model/effect_catalog.hpp"
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/lab/add.hpp"
#include "tools/ffmodel/lab/compare.hpp"
#include "tools/ffmodel/lab/diagnose.hpp"
#include "tools/ffmodel/lab/least_squares.hpp"
#include "tools/ffmodel/lab/predict.hpp"
#include "tools/ffmodel/lab/stats.hpp"

#include <string>
#include <vector>

namespace ff::ffmodel {

using lablib::AddOptions;
using lablib::AddResult;
using lablib::Ambiguity;
using lablib::CandidateFit;
using lablib::compare_json;
using lablib::DiagnoseOptions;
using lablib::Diagnosis;
using lablib::diagnose_json;
using lablib::effort_per_Nm;
using lablib::JointDiagnosis;
using lablib::JointScore;
using lablib::kClaimExplained;
using lablib::kDiagnoseMaxRows;
using lablib::kFolds;
using lablib::kMinMovingSamples;
using lablib::kNoiseFloorFactor;
using lablib::kRestMinRadS;
using lablib::kRestSpeedFraction;
using lablib::kWhitenessZ;
using lablib::LogLoadOptions;
using lablib::mode_exclusion_text;
using lablib::ModeExclusion;
using lablib::Prediction;
using lablib::rest_threshold_rad_s;
using lablib::score_joint;

// The exit code of a library error.
int exit_code(const LabError& e);
// The value, or CliError(exit_code) with the error's message.
template <class T>
T unwrap(Result<T> r) {
  if (!r.ok()) throw CliError(exit_code(r.error()), r.error().message);
  return std::move(r).value();
}

// The library's functions for the commands (errors -> CliError).
log::Log load_log(const std::string& path, const model::Model& m, const LogLoadOptions& options,
                  ModeExclusion* excluded = nullptr);
// The rows a fit learns from and the rows that judge it (fit, identify --rigid-body): the
// log --validate names (same effort unit), else a time split of --log by --holdout F
// (default 0.3): the first 1 - F of the rows fit, the last F validate. `described` says which.
struct FitValidationLogs {
  log::Log fit, validation;
  std::string described;
};
FitValidationLogs fit_validation_logs(const Args& a, const model::Model& m, const LogLoadOptions& options);
// What read_log dropped, for --json ("mode_exclusion").
Json mode_exclusion_json(const ModeExclusion& e);
Prediction predict(const model::Model& m, const log::Log& log);
Diagnosis diagnose(const model::Model& m, const log::Log& log, const Prediction& p, const std::vector<int>& joints0,
                   const DiagnoseOptions& options = {});
AddResult add_effect(const model::Model& m, const log::Log& log, const std::string& effect,
                     const std::vector<int>& joints0, const AddOptions& options = {});

// Lists of joints from "1,4,6" / "all" (1-based in, 0-based out); throws CliError(2).
std::vector<int> parse_joints(const std::string& text, int joints);

}  // namespace ff::ffmodel
