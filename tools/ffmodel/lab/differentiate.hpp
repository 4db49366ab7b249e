// Numerical differentiation of logged signals using the logged time stamps. Not RT.
//
// Central difference over +-N samples (docs/design.md "ffmodel JSON", --diff-window):
//
//     d[i] = (x[i+n] - x[i-n]) / (t[i+n] - t[i-n]),   n = min(N, i, len-1-i)
//
// i.e. the window shrinks symmetrically near the ends (phase-free everywhere). At the very
// first and last sample (n = 0) the one-sided window [0, min(N, len-1)] resp.
// [len-1-min(N, len-1), len-1] is used. If the time span of a window is zero (every sample
// in it held, equal time stamps), the window is widened one sample at a time on both sides
// (clipped to the ends) until it spans time; a signal with a single distinct time gives 0.
//
// Properties: exact for x linear in t on any time grid; exact for x quadratic in t on a
// uniform grid wherever the window is symmetric (the interior and the shrunk ends). As a
// filter on a uniform grid (step h) it is a moving average of the derivative over 2N h,
// gain |sin(w N h) / (w N h)|: N = 15 at 1 kHz puts the first zero at 33 Hz. This is how
// the Panda README (shared/data/real/panda_gaz2019) computed ddq from dq.
#pragma once

#include <span>
#include <vector>

namespace ff::log {
struct Log;
}  // namespace ff::log

namespace ff::lab {

using ff::log::Log;

inline constexpr int kDefaultDiffWindow = 15;

// Throws std::invalid_argument if sizes differ or half_window < 1. Empty in, empty out;
// a single sample gives 0.
std::vector<double> central_difference(std::span<const double> t_s, std::span<const double> x,
                                       int half_window = kDefaultDiffWindow);

// Fills log.ddq_rad_s2 from log.dq_rad_s when the log has no ddq column. Returns true if
// it differentiated, false if ddq was already present.
bool ensure_ddq(Log& log, int half_window = kDefaultDiffWindow);

}  // namespace ff::lab
