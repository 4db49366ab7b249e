// Statistics of a model's fit to a log: error figures, noise floor, residual whiteness,
// binning by a condition variable, worst segments. Not RT. All inputs are per-joint series
// of equal length; the residual convention throughout is
//
//     residual r = measured - predicted     (r > 0: the model predicts too little)
//
// An optional mask (same length, nonzero = use the sample) lets callers drop samples that
// must not be scored, e.g. near zero velocity where friction is indeterminate (docs/design.md).
// An empty mask uses every sample. Sizes that differ throw std::invalid_argument.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace ff::log {
struct Log;
}  // namespace ff::log

namespace ff::lab {

using ff::log::Log;

using Mask = std::span<const std::uint8_t>;

// ---- error figures ----------------------------------------------------------------------
// rmse    = sqrt(mean(r^2))
// nrmse   = rmse / std(measured)          (std about the mean, population)
// r2      = 1 - sum(r^2) / sum((measured - mean(measured))^2)
// For a constant measured series: nrmse = 0 and r2 = 1 if r = 0, else nrmse = +inf and
// r2 = -inf (a JSON writer must map those). n = 0 leaves every figure 0.
// max_abs = max |r|
struct FitStats {
  std::size_t n = 0;
  double rmse = 0.0;
  double nrmse = 0.0;
  double r2 = 0.0;
  double max_abs = 0.0;
  double mean_residual = 0.0;
  double std_measured = 0.0;
};
FitStats fit_stats(std::span<const double> measured, std::span<const double> predicted,
                   Mask mask = {});

// ---- sample-and-hold --------------------------------------------------------------------
// 1 where row i repeats row i-1 exactly in every q, dq and effort value (the logger wrote
// a held sample again; the Panda log has such rows). Row 0 is never a repeat.
std::vector<std::uint8_t> hold_mask(const Log& log);
// 1 where y[i] == y[i-1] exactly.
std::vector<std::uint8_t> hold_mask(std::span<const double> y);

// ---- noise floor ------------------------------------------------------------------------
// Estimated from the data itself (difference-based, robust):
//   1. drop held samples (hold[i] != 0; an empty `hold` uses hold_mask(y)) and masked ones,
//   2. second difference of what is left: d[k] = y[k+1] - 2 y[k] + y[k-1],
//      for white noise of std sigma: var(d) = (1 + 4 + 1) sigma^2 = 6 sigma^2,
//   3. sigma = 1.4826 * MAD(d) / sqrt(6)   (MAD = median |d - median(d)|; 1.4826 makes it
//      the std of a Gaussian), robust against steps and spikes.
//   If MAD is 0 (heavily quantised signal), sigma = sqrt(mean(d^2) / 6) instead.
// The smooth part contributes about y'' dt^2 to d, negligible at 1 kHz for mechanical
// signals (10 sin(2 pi t): 4e-4). Fewer than 3 usable samples give sigma = 0.
struct NoiseEstimate {
  double sigma = 0.0;
  std::size_t n_used = 0;           // samples after removing holds and masked ones
  std::size_t repeats_removed = 0;  // held samples dropped
};
NoiseEstimate estimate_noise(std::span<const double> y, Mask hold = {}, Mask mask = {});

// ---- residual whiteness -----------------------------------------------------------------
// Sample autocorrelation of the residual (mean removed) at lags 1..L (the ACF is even, so
// this covers +-L), rho(k) = sum_{i} r_i r_{i+k} / sum_i r_i^2, after
//   1. removing held samples (as for the noise) and masked ones,
//   2. keeping every D-th remaining sample (D = decimation: the log's own low-pass filter
//      correlates neighbouring samples even when the model is perfect).
// Band: under "white", rho(k) ~ N(0, 1/n), the 99 % band is +-z/sqrt(n), z = 2.576.
// white = at most max(1, L/20) lags outside the band (chance alone puts 1 % outside:
// P(>= 2 of 25 outside) = 2.6 %).
struct WhitenessOptions {
  int max_lag = 25;      // L
  int decimation = 1;    // D, >= 1; see decimation_for()
  double z = 2.576;      // two-sided 99 %
};
struct Whiteness {
  bool white = false;
  double fraction_outside = 0.0;  // of the lags tested
  double max_abs_acf = 0.0;
  int lags = 0;                   // lags tested (L, or fewer for short series; 0: too short)
  double band = 0.0;              // z / sqrt(n)
  std::size_t n = 0;              // samples after hold removal and decimation
  int decimation = 1;
  std::vector<double> acf;        // rho(1..lags)
};
Whiteness whiteness_test(std::span<const double> residual, const WhitenessOptions& options = {},
                         Mask hold = {}, Mask mask = {});

// Default decimation for a log: with "# filter_Hz: F" in the metadata and the sample rate
// R ("# rate_hz", else 1 / median dt), D = max(1, ceil(R / (2 F))) so the decimated rate is
// at most twice the filter bandwidth; else 1.
int decimation_for(const Log& log);

// ---- binning ----------------------------------------------------------------------------
enum class BinSpacing { equal_width, equal_count };
struct Bin {
  double lo = 0.0;  // variable range [lo, hi]
  double hi = 0.0;
  std::size_t count = 0;
  double mean_residual = 0.0;  // 0 for an empty bin
  double mean_measured = 0.0;
  double mean_abs_measured = 0.0;
  double rmse = 0.0;
};
// K bins of `x` (velocity, position, temperature, acceleration, time...) over its range
// (equal_width) or its quantiles (equal_count). Throws if k < 1.
std::vector<Bin> bin_residual(std::span<const double> x, std::span<const double> residual,
                              std::span<const double> measured, int k,
                              BinSpacing spacing = BinSpacing::equal_width, Mask mask = {});

// ---- worst segments ---------------------------------------------------------------------
// Relative error of the model in a region: (mean predicted - mean measured) / mean|measured|
// = -mean(r) / mean|measured|; -0.4 reads "model 40 % low".
double relative_error(double mean_residual, double mean_abs_measured) noexcept;
std::string describe_relative_error(double rel);  // "model 40 % low" / "model 12 % high"

struct Segment {
  std::size_t begin = 0;  // rows [begin, end)
  std::size_t end = 0;
  std::size_t count = 0;  // samples used (mask)
  double t_begin_s = 0.0;
  double t_end_s = 0.0;
  double mean_abs_residual = 0.0;
  double mean_residual = 0.0;
  double mean_measured = 0.0;
  double rmse = 0.0;
  double dq_min_rad_s = 0.0;
  double dq_max_rad_s = 0.0;
  int direction = 0;  // +1 all dq > 0, -1 all dq < 0, 0 mixed or at rest
  double relative_error = 0.0;
  std::string description;  // "t 3.1-3.6 s, dq 0.20..0.80 rad/s (positive): model 40 % low ..."
};
struct SegmentOptions {
  std::size_t window = 500;  // samples per window (non-overlapping)
  std::size_t count = 3;     // how many to return
  std::string_view effort_unit = "Nm";
};
// Splits the series into consecutive windows and returns the `count` with the largest
// mean |r|, worst first. Windows with fewer than window/2 usable samples are skipped.
std::vector<Segment> worst_segments(std::span<const double> t_s, std::span<const double> dq_rad_s,
                                    std::span<const double> measured,
                                    std::span<const double> predicted,
                                    const SegmentOptions& options = {}, Mask mask = {});

// Indices of the `count` non-empty bins with the largest |mean residual|, worst first.
std::vector<std::size_t> worst_bins(const std::vector<Bin>& bins, std::size_t count);
// "dq in [0.2, 0.8] rad/s: model 40 % low (mean residual +1.2 Nm, 812 samples)"
std::string describe_bin(const Bin& bin, std::string_view variable, std::string_view unit,
                         std::string_view effort_unit);

}  // namespace ff::lab
