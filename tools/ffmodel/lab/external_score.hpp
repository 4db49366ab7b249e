// Scoring of a sensorless external-torque estimate against the simulation's truth (issue 11;
// ffmodel compare). Not RT.
//
// Columns (log v1 text, docs/design.md "Log format v1"; joints numbered from 1):
//   estimate  tau_ext_est{j}_Nm      the daemon's recorder (model/external_torque.hpp)
//   band      tau_ext_band{j}_Nm     optional: the estimate's +- band
//   truth     tau_ext{j}_Nm          ffsim's truth log (or the same log, e.g. a simulation)
// They are read here by name (log v1's reader, log/log_v1.hpp, knows them too), with the same
// rules ('#' lines skipped, one header, comma-separated finite numbers, std::from_chars).
//
// Matching the truth log: the two logs have their own clocks (the recorder's t_s from its start,
// ffsim's from the simulation's), so the truth's time is t_est + offset. The offset is given, or
// found by positions: the one minimising the mean square of q_est(t) - q_truth(t + offset) over
// up to kAlignSamples rows of the estimate log, the truth linearly interpolated: a grid of 10 ms
// over every overlap of at least half the estimate log (on a tenth of those rows), then 1 ms
// and 0.1 ms around the best. A repeated motion (a playback loop) matches equally at several
// offsets: another grid offset more than kAlignAmbiguity_s away whose cost is within 4 x the
// best plus kAlignAmbiguity_rad^2 makes the alignment ambiguous, an error that asks for the
// offset. The q residual at the chosen offset is reported; a log whose q hardly moves
// (< kAlignMinMotion_rad on every joint) cannot be aligned and needs the offset.
// Scores per joint: rmse and max |est - truth| [Nm] over the matched rows, and, with band
// columns, the share of rows with |est - truth| <= band (the band's coverage; target 99 %).
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

namespace ff::ffmodel::lablib {

inline constexpr std::size_t kAlignSamples = 2000;
inline constexpr double kAlignMinMotion_rad = 1e-3;
inline constexpr double kAlignAmbiguity_s = 0.05;
inline constexpr double kAlignAmbiguity_rad = 1e-4;

// Named numeric columns of a log v1 file. Missing names are left out of `columns` (the caller
// decides what is required). Throws std::runtime_error "FILE:LINE: message" on bad text; with
// skip_bad_rows a bad row (field count, a requested field not a finite number) is skipped and
// counted instead (as log v1's reader does).
struct NamedColumns {
  std::vector<std::string> names;               // the requested ones found, in request order
  std::vector<std::vector<double>> columns;     // same order
  std::size_t rows = 0, skipped_rows = 0;
  const std::vector<double>* find(const std::string& name) const;
};
NamedColumns read_named_columns(const std::string& path, const std::vector<std::string>& wanted,
                                bool skip_bad_rows = false);
// The header's column names (the first line that is not blank or '#').
std::vector<std::string> header_names(const std::string& path);
// Whether the header has tau_ext_est{j}_Nm / tau_ext{j}_Nm columns (any joint).
bool has_external_torque_estimate(const std::string& path);
bool has_external_torque_truth(const std::string& path);

struct ExternalTorqueScore {
  bool has_band = false;
  std::string truth_source;          // "same log" or the truth log's path
  double offset_s = 0.0;             // truth time = t_est + offset_s
  bool offset_found = false;         // found by positions (else given or same log)
  double q_rms_rad = 0.0;            // q_est vs q_truth at the offset (alignment quality)
  std::size_t rows = 0;              // matched rows
  std::vector<double> rmse_Nm, max_abs_Nm, within_band;  // per joint (within_band empty without band)
};

// nullopt when `log`'s header has no tau_ext_est columns (nothing to score, no row read).
// truth_log empty: the truth columns of `log` itself (error if absent). offset_s: nullopt =
// find it (truth log only). skip_bad_rows: as read_named_columns. Throws std::runtime_error on
// inconsistent input (joint counts, no overlap, no motion to align, bad rows).
std::optional<ExternalTorqueScore> score_external_torque(const std::string& log, int joints,
                                                         const std::string& truth_log,
                                                         std::optional<double> offset_s,
                                                         bool skip_bad_rows = false);

}  // namespace ff::ffmodel::lablib
