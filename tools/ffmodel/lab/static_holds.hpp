// Static holds in a log (the arm held still in position control): found automatically or
// taken from listed time windows, each averaged into one pose and one mean effort per joint.
// Model-independent (ff_lab). Used by ffmodel identify's Kt calibration (kt_calibration.hpp).
// Not to be confused with stats.hpp's hold_mask (sample-and-hold repeats of a logger).
//
// At rest:  every joint has |dq_j| < speed_threshold_rad_s[j] in a row.
// A static hold is a maximal run of rows at rest whose averaged part -- the run without its
// first settle_s seconds (current loop, filters and the PD error settle after stopping) --
// lasts at least min_duration_s and in which no joint's position spans more than
// max_drift_rad (a creeping joint is not held). Runs that fail are listed with the reason.
// Per hold: mean q, mean effort, the standard error of that mean (sample std / sqrt(n)), and
// per joint the approach direction: the sign of dq in the last row before the run in which the
// joint moved (|dq_j| >= its threshold); 0 when it did not move before the hold. Static
// friction depends on it (docs/design.md: at rest friction is anywhere within +-breakaway).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace ff::log {
struct Log;
}  // namespace ff::log

namespace ff::lab {

// Default at-rest speed of ffmodel identify's hold detection, every joint: well below the
// speeds of a slow approach (a 0.05 rad quintic move over 1.5 s peaks at 0.06 rad/s), well above
// the velocity noise of an encoder-derived dq (1e-4 rad/s in config/plants/).
inline constexpr double kHoldSpeedRadS = 0.005;

struct StaticHoldOptions {
  std::vector<double> speed_threshold_rad_s;  // per joint (size = log joints)
  double min_duration_s = 1.0;
  double settle_s = 0.2;
  double max_drift_rad = 0.0;  // <= 0: not checked
};

struct StaticHold {
  std::size_t begin = 0, end = 0;  // rows [begin, end) averaged
  double t_begin_s = 0.0, t_end_s = 0.0;
  std::vector<double> q_rad;         // mean, per joint
  std::vector<double> effort;        // mean, per joint (the log's effort unit)
  std::vector<double> effort_se;     // standard error of the mean, per joint
  std::vector<double> drift_rad;     // max - min of q over the averaged rows, per joint
  std::vector<int> approach;         // per joint: +1 / -1 / 0 (see above)
  std::string source;                // "auto" or "listed"
};

struct StaticHoldScan {
  std::vector<StaticHold> holds;
  std::vector<std::string> rejected;  // "t 3.20-3.45 s: 0.25 s at rest, need 1.2 s" ...
};

// Throws std::invalid_argument if options.speed_threshold_rad_s has the wrong size.
StaticHoldScan find_static_holds(const log::Log& log, const StaticHoldOptions& options);

// One hold from the rows with t_begin_s <= t <= t_end_s (no settle time dropped). Throws
// std::invalid_argument naming the problem: fewer than 2 rows in the window, or a joint moving
// (|dq| >= threshold) inside it, or drifting beyond max_drift_rad.
StaticHold static_hold_in_window(const log::Log& log, double t_begin_s, double t_end_s,
                                 const StaticHoldOptions& options);

}  // namespace ff::lab
