// The model lab engine: joins a robot model with a log v1 (prediction per row), scores it
// (compare), ranks missing effects (diagnose), fits one effect together with the joint's
// friction (add), identifies eq. (9) friction per temperature bin (identify). Not RT.
//
// Prediction (every command): for each row, the effort the model predicts is
//     tau = RNEA(q, dq, ddq)  (gravity, payload merged into the last link)
//         + JointFriction::torque_Nm (table at the row's temperature + effects; stateful
//           effects advanced along the log's time stamps),
// converted to the log's effort: current logs (i{j}_A) through
// JointFriction::current_from_torque_A (Kt, kt_ratio, i0), torque logs (tau{j}_Nm) in Nm.
// ddq is the log's column, else a central difference of dq over +-diff_window samples.
// Temperature: the log's temp{j}_C column where present, else the joint's configured fixed
// temperature (the lab looks at the physics, whatever the controller's temperature source).
//
// Rest exclusion (DESIGN.md: friction is indeterminate at rest, anywhere within +-breakaway):
// samples with |dq| < rest_threshold = max(0.01 rad/s, 1 % of the joint's speed limit) are
// not scored (rmse, bins by velocity, whiteness, diagnose, fits) and their count is reported
// ("excluded_at_rest"). "rmse_all" is over every sample.
#pragma once

#include "log/log_v1.hpp"
#include "model/effect_catalog.hpp"
#include "model/robot_model.hpp"
#include "tools/ffmodel/lab/least_squares.hpp"
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/lab/stats.hpp"

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace ff::ffmodel {

inline constexpr double kRestMinRadS = 0.01;
inline constexpr double kRestSpeedFraction = 0.01;
// A joint with fewer moving samples than this (or than 2 % of the rows) is treated as at rest
// everywhere (a held joint that slips in short bursts carries no usable friction data).
inline constexpr std::size_t kMinMovingSamples = 200;

double rest_threshold_rad_s(const model::Model& m, int joint);

// Effort units per Nm of joint torque for joint j of a log: 1 / (Kt kt_ratio) for current
// logs, 1 for torque logs.
double effort_per_Nm(const model::Model& m, int joint, log::EffortKind kind);

struct LogLoadOptions {
  int diff_window = 15;
  bool skip_bad_rows = false;
  bool include_teach = false;
  // --diff-window N (1..100000, default 15), --skip-bad-rows and --include-teach of every
  // log-reading command.
  static LogLoadOptions from_args(const Args& a);
};

// Rows where a hand or a contact acts are not the model's to explain: in `teach` the operator's
// hand torque IS the residual (tau_m = tau_f + tau_e + tau_d, paper 000 eq. 1). load_log drops
// the rows whose `mode` column (forcefreed's recorder) is `teach` (after ddq is computed on the
// whole log), unless --include-teach; every command reports what it dropped. A log without a
// mode column is scored whole, and says so.
inline constexpr const char* kHandModes[] = {"teach"};
struct ModeExclusion {
  bool has_mode = false;                        // the log has a mode column
  std::size_t rows_read = 0, rows_kept = 0;
  std::map<std::string, std::size_t> excluded;  // mode -> rows dropped
  bool include_teach = false;
};
Json mode_exclusion_json(const ModeExclusion& e);
// One line for the text output, e.g. "mode: 5000 of 12000 rows excluded (teach 5000: a hand acts;
// --include-teach scores them), 7000 scored (hold 4000, identify 3000)".
std::string mode_exclusion_text(const ModeExclusion& e);

// Reads a log and checks its joint count against the model; fills ddq; drops hand rows (above).
// LogError -> CliError(2); every row excluded -> CliError(2).
log::Log load_log(const std::string& path, const model::Model& m, const LogLoadOptions& options,
                  ModeExclusion* excluded = nullptr);

struct Prediction {
  int joints = 0;
  std::size_t rows = 0;
  log::EffortKind kind = log::EffortKind::current_A;
  // [joint][row]
  std::vector<std::vector<double>> tau_rb_Nm;    // RNEA
  std::vector<std::vector<double>> load_Nm;      // C dq + G (load_friction's load, as PlantSim);
                                                 // only when a joint has load_friction, else empty
  std::vector<std::vector<double>> friction_Nm;  // JointFriction::torque_Nm
  std::vector<std::vector<double>> predicted;    // effort units
  std::vector<std::vector<double>> residual;     // measured - predicted
  std::vector<std::vector<double>> temp_C;       // temperature used
  std::vector<std::vector<std::uint8_t>> moving;  // 1 = |dq| >= rest threshold
  std::vector<double> rest_threshold_rad_s;
  std::vector<std::size_t> excluded_at_rest;
  std::vector<std::uint8_t> hold;  // lab::hold_mask(log)
};
Prediction predict(const model::Model& m, const log::Log& log);

// ---- compare ----------------------------------------------------------------------------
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

// ---- diagnose ---------------------------------------------------------------------------
// Claim rule: a candidate is claimed when its held-out explained fraction >= kClaimExplained
// and the joint is not at the noise floor. At the noise floor: rmse (rest excluded) <=
// kNoiseFloorFactor x the noise estimated from the log AND the residual is white.
inline constexpr double kClaimExplained = 0.03;
inline constexpr double kNoiseFloorFactor = 1.3;
inline constexpr int kFolds = 5;
// Long logs: diagnose's candidate search uses every k-th row so that at most this many remain.
inline constexpr std::size_t kDiagnoseMaxRows = 60000;

struct CandidateFit {
  std::string effect;
  int joint0 = -1;                        // joint the fit is for
  double explained = 0.0;                 // held-out, on top of the re-fitted friction
  double rmse_after = 0.0;                // held-out rmse with the candidate (effort units)
  std::map<std::string, double> params;   // catalogue names and units
  std::string why;
  bool claimed = false;
  std::string shape;                      // grid choice, e.g. "vs_rad_s=0.1"
};
struct Ambiguity {
  std::vector<std::string> effects;
  std::string reason;
};
struct JointDiagnosis {
  int joint0 = 0;
  JointScore score;
  bool at_noise_floor = false;
  std::vector<CandidateFit> candidates;  // best first
  std::vector<Ambiguity> ambiguous;
  std::vector<std::string> skipped;      // candidates not tried and why
};
std::vector<JointDiagnosis> diagnose(const model::Model& m, const log::Log& log, const Prediction& p,
                                     const std::vector<int>& joints0);
Json diagnose_json(const log::Log& log, const std::vector<JointDiagnosis>& d);

// ---- add --------------------------------------------------------------------------------
struct AddResult {
  std::string effect;
  std::vector<int> joints0;
  std::map<std::string, double> params;  // of the effect (arm-level: payload)
  std::vector<double> rmse_before, rmse_after;  // per joint in joints0 (rest excluded)
  model::Model fitted;                   // the model with the effect and re-fitted friction
  // Per joint: new friction table sets (same count as before) and the effect spec to add.
  std::vector<std::vector<model::FrictionSet>> new_sets;
  std::vector<std::vector<model::EffectSpec>> new_effect_params;  // updated existing effects
  std::vector<std::optional<model::EffectSpec>> added_spec;
  std::optional<model::PayloadDescription> payload;
};
// Throws CliError(2) for an unknown effect, an arm-level effect on one joint, etc.
AddResult add_effect(const model::Model& m, const log::Log& log, const std::string& effect,
                     const std::vector<int>& joints0);

// Lists of joints from "1,4,6" / "all" (1-based in, 0-based out); throws CliError(2).
std::vector<int> parse_joints(const std::string& text, int joints);

}  // namespace ff::ffmodel
