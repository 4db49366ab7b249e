// Numerical differentiation of logged signals using the logged time stamps. Not RT.
// The rule and why: docs/lab-effects.md "Acceleration from a log".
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
// gain |sin(w N h) / (w N h)|: N = 15 at 1 kHz puts the first zero at 33 Hz.
//
// Zero-phase low-pass (filtfilt): a 2nd-order Butterworth section (bilinear transform with
// pre-warping at the log's mean rate fs = (len-1) / (t_last - t_0)) run forwards and then
// backwards, so |H(f)|^2 = 1 / (1 + (f/fc)^4) and no phase; the ends are padded with the
// odd reflection of 3 fs/fc samples (x0 - (x[k] - x0)) and the filter starts in its steady
// state at the first padded value, so a constant or a ramp passes unchanged.
//
// Bandwidth of a signal: the smallest f in [kBandMinHz, fs/10] (bisection on log f, 1 %)
// at which what the zero-phase low-pass removes, mean((x - lowpass(x, f))^2), is at most
// kBandResidual (1e-3) of the signal's power plus the white noise's: 99.9 % of the motion's
// power lies below f. Signal power = variance about the mean - sigma^2, sigma the robust
// noise estimate of lab/stats.hpp (estimate_noise). 0 when no such f exists or when the
// signal's power is below the noise's (a joint held still or moving less than its noise).
//
// Acceleration (ensure_ddq): per joint, dq low-passed zero-phase at fc = kCutoffPerBand (5)
// x its bandwidth (the filter keeps >= 99.8 % of the amplitude inside the band), then the
// central difference over +-N of the filtered dq. DdqFilter::off: the central difference of
// the logged dq alone; a fixed cut-off: --ddq-filter HZ. The logged q, dq and effort stay as
// logged (docs/lab-effects.md says why).
#pragma once

#include <span>
#include <string>
#include <vector>

namespace ff::log {
struct Log;
}  // namespace ff::log

namespace ff::lab {

using ff::log::Log;

inline constexpr int kDefaultDiffWindow = 15;
inline constexpr double kBandResidual = 1e-3;
inline constexpr double kBandMinHz = 0.01;
inline constexpr double kCutoffPerBand = 5.0;

// Throws std::invalid_argument if sizes differ or half_window < 1. Empty in, empty out;
// a single sample gives 0.
std::vector<double> central_difference(std::span<const double> t_s, std::span<const double> x,
                                       int half_window = kDefaultDiffWindow);

// Throws std::invalid_argument if sizes differ or cutoff_Hz <= 0. Fewer than 3 samples, no
// time span, or cutoff_Hz >= 0.45 fs: x unchanged.
std::vector<double> zero_phase_lowpass(std::span<const double> t_s, std::span<const double> x, double cutoff_Hz);

// See above; 0 when the signal has no band below fs/10.
double signal_bandwidth_Hz(std::span<const double> t_s, std::span<const double> x);

struct DdqFilter {
  enum class Mode { off, automatic, fixed };
  Mode mode = Mode::automatic;
  double cutoff_Hz = 0.0;  // fixed
  int half_window = kDefaultDiffWindow;
};

// The cut-off ensure_ddq uses for one signal (0: no filter).
double ddq_cutoff_Hz(std::span<const double> t_s, std::span<const double> dq, const DdqFilter& f);

// Fills log.ddq_rad_s2 from log.dq_rad_s when the log has no ddq column, as above, and says
// how in log.meta[kDdqMetaKey]. Returns true if it differentiated, false if ddq was already
// present.
inline constexpr const char* kDdqMetaKey = "ffmodel.ddq";
bool ensure_ddq(Log& log, const DdqFilter& f);
inline bool ensure_ddq(Log& log, int half_window = kDefaultDiffWindow) {
  return ensure_ddq(log, DdqFilter{DdqFilter::Mode::off, 0.0, half_window});
}
// How the log's ddq came about: log.meta[kDdqMetaKey], or "the log's ddq column".
std::string ddq_description(const Log& log);
// True when ensure_ddq derived joint j's ddq without the low-pass (off, or no band found);
// false for a ddq column. The cut-offs per joint: log.meta[kDdqCutoffMetaKey], "f1,f2,.." Hz.
inline constexpr const char* kDdqCutoffMetaKey = "ffmodel.ddq_cutoff_Hz";
bool ddq_derived_unfiltered(const Log& log, int joint);

}  // namespace ff::lab
