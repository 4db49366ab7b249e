// Prediction of a log by a robot model (every ffmodel command), and reading a log for it.
//
// For each row, the effort the model predicts is (docs/lab-effects.md, "Prediction")
//     tau = RNEA(q, dq, ddq)  (gravity, payload merged into the last link)
//         + JointFriction::torque_Nm (table at the row's temperature + effects; stateful
//           effects advanced along the log's time stamps),
// converted to the log's effort: current logs (i{j}_A) through
// JointFriction::current_from_torque_A (Kt, kt_ratio, i0), torque logs (tau{j}_Nm) in Nm
// through JointFriction::measured_torque_Nm (the torque_offset sensor bias tau0).
// ddq is the log's column, else derived from dq (lab/differentiate.hpp: zero-phase low-pass at
// 5 x the motion's bandwidth, then a central difference over +-diff_window samples).
// Temperature: the log's temp{j}_C column where present, else the joint's configured fixed
// temperature (the lab looks at the physics, whatever the controller's temperature source).
//
// Rest exclusion (friction is indeterminate at rest, anywhere within +-breakaway): samples
// with |dq| < rest_threshold = max(0.01 rad/s, 1 % of the joint's speed limit) (or the log's
// own, kRestThresholdMetaKey below) are not scored
// (rmse, bins by velocity, whiteness, diagnose, fits) and their count is reported
// ("excluded_at_rest"). "rmse_all" is over every sample. Not RT.
#pragma once

#include <map>

#include "log/log_v1.hpp"
#include "model/robot_model.hpp"
#include "tools/ffmodel/lab/differentiate.hpp"
#include "tools/ffmodel/lab/result.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace ff::ffmodel {
struct Args;
}  // namespace ff::ffmodel

namespace ff::ffmodel::lablib {

inline constexpr double kRestMinRadS = 0.01;
inline constexpr double kRestSpeedFraction = 0.01;
// A joint with fewer moving samples than this (or than 2 % of the rows) is treated as at rest
// everywhere (a held joint that slips in short bursts carries no usable friction data).
inline constexpr std::size_t kMinMovingSamples = 200;

// Physical range of a log's values (a value outside is a broken sample, not data): exit 2 with
// the row and column when reading.
inline constexpr double kMaxAbsQRad = 1000.0;        // ~160 turns
inline constexpr double kMaxAbsDqRadS = 100.0;       // ~950 rpm at the joint
inline constexpr double kMaxAbsDdqRadS2 = 1e5;
inline constexpr double kMinTempC = -60.0, kMaxTempC = 250.0;
inline constexpr double kMaxAbsEffort = 1e5;         // A or Nm

double rest_threshold_rad_s(const model::Model& m, int joint);
// A log may state its own rest threshold (a friction-identification run with creeping speeds
// below the default rule: "# ffmodel.rest_threshold_rad_s: 0.004", below its slowest commanded
// speed and above its velocity noise); it then replaces the rule for every joint of that log.
inline constexpr const char* kRestThresholdMetaKey = "ffmodel.rest_threshold_rad_s";
double rest_threshold_rad_s(const model::Model& m, const log::Log& lg, int joint);

// Effort units per Nm of joint torque for joint j of a log: 1 / (Kt kt_ratio) for current
// logs, 1 for torque logs.
double effort_per_Nm(const model::Model& m, int joint, log::EffortKind kind);

struct LogLoadOptions {
  int diff_window = 15;
  // ddq of a log without a ddq column (lab/differentiate.hpp, docs/lab-effects.md
  // "Acceleration from a log"): --ddq-filter auto (default) | off | a cut-off in Hz.
  lab::DdqFilter::Mode ddq_mode = lab::DdqFilter::Mode::automatic;
  double ddq_cutoff_Hz = 0.0;
  lab::DdqFilter ddq_filter() const { return {ddq_mode, ddq_cutoff_Hz, diff_window}; }
  // false: a log without a ddq column is returned without one (the caller derives it, e.g. per
  // part of a time split).
  bool derive_ddq = true;
  bool skip_bad_rows = false;
  bool include_teach = false;
  // --diff-window N (1..100000, default 15), --skip-bad-rows and --include-teach of every
  // log-reading command (defined with the CLI, tools/ffmodel/engine.cpp).
  static LogLoadOptions from_args(const Args& a);
};

// Rows where a hand or a contact acts are not the model's to explain: in `teach` the operator's
// hand torque IS the residual (tau_m = tau_f + tau_e + tau_d, paper 000 eq. 1). read_log drops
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
// One line for the text output, e.g. "mode: 5000 of 12000 rows excluded (teach 5000: a hand
// acts; --include-teach scores them), 7000 scored".
std::string mode_exclusion_text(const ModeExclusion& e);

// Reads a log, checks its joint count against the model and the range of every value (see
// above); fills ddq; drops hand rows (above). Every row excluded: invalid input.
Result<log::Log> read_log(const std::string& path, const model::Model& m, const LogLoadOptions& options,
                          ModeExclusion* excluded = nullptr);

// Log meta key load_log sets: the file line of data row 0 (for row_place).
inline constexpr const char* kFirstDataLineKey = "ffmodel.first_data_line";
// "FILE:LINE" of data row r of a log read from a file ("FILE: data row R" when rows were skipped).
std::string row_place(const log::Log& lg, std::size_t r);

struct Prediction {
  int joints = 0;
  std::size_t rows = 0;
  log::EffortKind kind = log::EffortKind::current_A;
  // [joint][row]
  std::vector<std::vector<double>> tau_rb_Nm;    // RNEA
  std::vector<std::vector<double>> load_Nm;      // C dq + G (load_friction's load, as PlantSim);
                                                 // only when a joint has load_friction, else empty
  std::vector<std::vector<double>> friction_Nm;  // JointFriction::torque_Nm
  // The part of friction_Nm that is a friction table in amperes (its Nm equivalent): a measured
  // current, not converted through Kt (docs/lab-effects.md, torque_constant). Zero for Nm tables.
  std::vector<std::vector<double>> table_A_Nm;
  std::vector<std::vector<double>> predicted;    // effort units
  std::vector<std::vector<double>> residual;     // measured - predicted
  std::vector<std::vector<double>> temp_C;       // temperature used
  std::vector<std::vector<std::uint8_t>> moving;  // 1 = |dq| >= rest threshold
  std::vector<double> rest_threshold_rad_s;
  std::vector<std::size_t> excluded_at_rest;
  std::vector<std::uint8_t> hold;  // lab::hold_mask(log)
};
// A non-finite prediction (a config or log value that overflows the dynamics) is an
// invalid-input error naming the row.
Result<Prediction> predict(const model::Model& m, const log::Log& log);
// When m differs from the model p was predicted with only in the friction (effects, table,
// Kt ratio, offset) of joints0, the rigid-body torques stay: p becomes predict(m, log) by
// recomputing those joints' friction (a full predict when m needs the load of a new
// load_friction effect). update_prediction_friction does it in place; predict_joint_effort
// returns joint j's predicted effort alone (the moving mask is base's).
Result<bool> update_prediction_friction(const model::Model& m, const log::Log& log, Prediction& p,
                                       const std::vector<int>& joints0);
Result<std::vector<double>> predict_joint_effort(const model::Model& m, const log::Log& log, const Prediction& base,
                                                 int joint0);

}  // namespace ff::ffmodel::lablib
