#include "tools/ffmodel/lab/stats.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <stdexcept>

#include "log/log_v1.hpp"

namespace ff::lab {

namespace {

void check_size(std::size_t a, std::size_t b, const char* what) {
  if (a != b) throw std::invalid_argument(std::string(what) + ": series differ in size");
}
void check_mask(Mask m, std::size_t n, const char* what) {
  if (!m.empty() && m.size() != n) throw std::invalid_argument(std::string(what) + ": mask size");
}
bool use(Mask m, std::size_t i) noexcept { return m.empty() || m[i] != 0; }

// Samples that are not held (per `hold`, or y-equality if `hold` is empty) and not masked.
std::vector<double> unheld(std::span<const double> y, Mask hold, Mask mask,
                           std::size_t* removed) {
  std::vector<double> out;
  out.reserve(y.size());
  std::size_t rem = 0;
  for (std::size_t i = 0; i < y.size(); ++i) {
    const bool held = hold.empty() ? (i > 0 && y[i] == y[i - 1]) : hold[i] != 0;
    if (held) {
      ++rem;
      continue;
    }
    if (!use(mask, i)) continue;
    out.push_back(y[i]);
  }
  if (removed) *removed = rem;
  return out;
}

double median_inplace(std::vector<double>& v) {
  if (v.empty()) return 0.0;
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  double m = v[mid];
  if (v.size() % 2 == 0) {
    const double lower = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
    m = 0.5 * (m + lower);
  }
  return m;
}

// Number formatting for descriptions: 3 significant digits, optionally signed.
std::string g3(double a) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3g", a);
  return buf;
}
std::string g3_signed(double a) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%+.3g", a);
  return buf;
}
std::string f0(double a) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.0f", a);
  return buf;
}

}  // namespace

FitStats fit_stats(std::span<const double> measured, std::span<const double> predicted,
                   Mask mask) {
  check_size(measured.size(), predicted.size(), "fit_stats");
  check_mask(mask, measured.size(), "fit_stats");
  FitStats s;
  double sum_y = 0.0;
  for (std::size_t i = 0; i < measured.size(); ++i) {
    if (!use(mask, i)) continue;
    ++s.n;
    sum_y += measured[i];
  }
  if (s.n == 0) return s;
  const double n = static_cast<double>(s.n);
  const double mean_y = sum_y / n;
  double ss_res = 0.0;
  double ss_tot = 0.0;
  double sum_r = 0.0;
  for (std::size_t i = 0; i < measured.size(); ++i) {
    if (!use(mask, i)) continue;
    const double r = measured[i] - predicted[i];
    ss_res += r * r;
    sum_r += r;
    ss_tot += (measured[i] - mean_y) * (measured[i] - mean_y);
    s.max_abs = std::max(s.max_abs, std::abs(r));
  }
  s.rmse = std::sqrt(ss_res / n);
  s.std_measured = std::sqrt(ss_tot / n);
  s.nrmse = s.std_measured > 0.0 ? s.rmse / s.std_measured : (s.rmse > 0.0 ? std::numeric_limits<double>::infinity() : 0.0);
  s.r2 = ss_tot > 0.0 ? 1.0 - ss_res / ss_tot : (ss_res > 0.0 ? -std::numeric_limits<double>::infinity() : 1.0);
  s.mean_residual = sum_r / n;
  return s;
}

std::vector<std::uint8_t> hold_mask(const Log& log) {
  std::vector<std::uint8_t> m(log.rows, 0);
  for (std::size_t i = 1; i < log.rows; ++i) {
    bool same = true;
    for (const auto* g : {&log.q_rad, &log.dq_rad_s, &log.effort}) {
      for (const auto& col : *g) {
        if (col[i] != col[i - 1]) {
          same = false;
          break;
        }
      }
      if (!same) break;
    }
    m[i] = same ? 1 : 0;
  }
  return m;
}

std::vector<std::uint8_t> hold_mask(std::span<const double> y) {
  std::vector<std::uint8_t> m(y.size(), 0);
  for (std::size_t i = 1; i < y.size(); ++i) m[i] = y[i] == y[i - 1] ? 1 : 0;
  return m;
}

NoiseEstimate estimate_noise(std::span<const double> y, Mask hold, Mask mask) {
  check_mask(hold, y.size(), "estimate_noise");
  check_mask(mask, y.size(), "estimate_noise");
  NoiseEstimate e;
  const std::vector<double> v = unheld(y, hold, mask, &e.repeats_removed);
  e.n_used = v.size();
  if (v.size() < 3) return e;
  std::vector<double> d(v.size() - 2);
  for (std::size_t k = 1; k + 1 < v.size(); ++k) d[k - 1] = v[k + 1] - 2.0 * v[k] + v[k - 1];
  std::vector<double> work = d;
  const double med = median_inplace(work);
  for (auto& x : work) x = std::abs(x - med);
  const double mad = median_inplace(work);
  if (mad > 0.0) {
    e.sigma = 1.4826 * mad / std::sqrt(6.0);
  } else {
    double ss = 0.0;
    for (double x : d) ss += x * x;
    e.sigma = std::sqrt(ss / static_cast<double>(d.size()) / 6.0);
  }
  return e;
}

Whiteness whiteness_test(std::span<const double> residual, const WhitenessOptions& options,
                         Mask hold, Mask mask) {
  check_mask(hold, residual.size(), "whiteness_test");
  check_mask(mask, residual.size(), "whiteness_test");
  Whiteness w;
  w.decimation = std::max(1, options.decimation);
  const std::vector<double> v = unheld(residual, hold, mask, nullptr);
  std::vector<double> r;
  r.reserve(v.size() / static_cast<std::size_t>(w.decimation) + 1);
  for (std::size_t i = 0; i < v.size(); i += static_cast<std::size_t>(w.decimation)) r.push_back(v[i]);
  w.n = r.size();
  const int lags = static_cast<int>(std::min<std::size_t>(
      static_cast<std::size_t>(std::max(0, options.max_lag)), r.size() / 4));
  if (lags < 1) return w;  // too short to say: white = false, lags = 0
  const double mean = std::accumulate(r.begin(), r.end(), 0.0) / static_cast<double>(r.size());
  for (auto& x : r) x -= mean;
  double c0 = 0.0;
  for (double x : r) c0 += x * x;
  w.lags = lags;
  w.band = options.z / std::sqrt(static_cast<double>(r.size()));
  w.acf.resize(static_cast<std::size_t>(lags), 0.0);
  int outside = 0;
  for (int k = 1; k <= lags; ++k) {
    double c = 0.0;
    const auto ku = static_cast<std::size_t>(k);
    for (std::size_t i = 0; i + ku < r.size(); ++i) c += r[i] * r[i + ku];
    const double rho = c0 > 0.0 ? c / c0 : 0.0;
    w.acf[ku - 1] = rho;
    w.max_abs_acf = std::max(w.max_abs_acf, std::abs(rho));
    if (std::abs(rho) > w.band) ++outside;
  }
  w.fraction_outside = static_cast<double>(outside) / static_cast<double>(lags);
  w.white = outside <= std::max(1, lags / 20);
  return w;
}

int decimation_for(const Log& log) {
  const double filter_hz = log.meta_number("filter_Hz");
  if (filter_hz <= 0.0) return 1;
  double rate_hz = log.meta_number("rate_hz");
  if (rate_hz <= 0.0 && log.t_s.size() >= 2) {
    std::vector<double> dt;
    dt.reserve(log.t_s.size() - 1);
    for (std::size_t i = 1; i < log.t_s.size(); ++i) {
      const double d = log.t_s[i] - log.t_s[i - 1];
      if (d > 0.0) dt.push_back(d);
    }
    const double med = median_inplace(dt);
    if (med > 0.0) rate_hz = 1.0 / med;
  }
  if (rate_hz <= 0.0) return 1;
  const double d = std::ceil(rate_hz / (2.0 * filter_hz));
  return d >= 1.0 && d < 1e6 ? static_cast<int>(d) : 1;
}

std::vector<Bin> bin_residual(std::span<const double> x, std::span<const double> residual,
                              std::span<const double> measured, int k, BinSpacing spacing,
                              Mask mask) {
  check_size(x.size(), residual.size(), "bin_residual");
  check_size(x.size(), measured.size(), "bin_residual");
  check_mask(mask, x.size(), "bin_residual");
  if (k < 1) throw std::invalid_argument("bin_residual: k must be >= 1");
  const auto nb = static_cast<std::size_t>(k);
  std::vector<Bin> bins(nb);
  std::vector<double> xs;
  xs.reserve(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (use(mask, i)) xs.push_back(x[i]);
  }
  if (xs.empty()) return bins;
  // Equal width needs the range only; equal count the order statistics (sort).
  if (spacing == BinSpacing::equal_count) std::sort(xs.begin(), xs.end());
  // Edges e[0..k]; a sample goes into the bin b with e[b] <= x < e[b+1] (the last closed).
  std::vector<double> edges(nb + 1);
  const auto [lo_it, hi_it] = std::minmax_element(xs.begin(), xs.end());
  const double lo = *lo_it;
  const double hi = *hi_it;
  for (std::size_t b = 0; b <= nb; ++b) {
    if (spacing == BinSpacing::equal_width) {
      edges[b] = lo + (hi - lo) * static_cast<double>(b) / static_cast<double>(nb);
    } else {
      const std::size_t idx = std::min(xs.size() - 1, b * xs.size() / nb);
      edges[b] = xs[idx];
    }
  }
  edges[nb] = hi;
  std::vector<double> sum_r(nb, 0.0), sum_m(nb, 0.0), sum_am(nb, 0.0), sum_r2(nb, 0.0);
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!use(mask, i)) continue;
    const auto it = std::upper_bound(edges.begin() + 1, edges.end() - 1, x[i]);
    const auto b = static_cast<std::size_t>(it - (edges.begin() + 1));
    bins[b].count++;
    sum_r[b] += residual[i];
    sum_m[b] += measured[i];
    sum_am[b] += std::abs(measured[i]);
    sum_r2[b] += residual[i] * residual[i];
  }
  for (std::size_t b = 0; b < nb; ++b) {
    bins[b].lo = edges[b];
    bins[b].hi = edges[b + 1];
    if (bins[b].count == 0) continue;
    const double n = static_cast<double>(bins[b].count);
    bins[b].mean_residual = sum_r[b] / n;
    bins[b].mean_measured = sum_m[b] / n;
    bins[b].mean_abs_measured = sum_am[b] / n;
    bins[b].rmse = std::sqrt(sum_r2[b] / n);
  }
  return bins;
}

double relative_error(double mean_residual, double mean_abs_measured) noexcept {
  if (!(mean_abs_measured > 0.0)) return 0.0;
  return -mean_residual / mean_abs_measured;
}

std::string describe_relative_error(double rel) {
  if (!std::isfinite(rel)) return "model error undefined";
  const double pct = std::abs(rel) * 100.0;
  if (pct < 0.5) return "model within 1 %";
  return "model " + f0(pct) + " % " + (rel < 0.0 ? "low" : "high");
}

std::vector<Segment> worst_segments(std::span<const double> t_s, std::span<const double> dq_rad_s,
                                    std::span<const double> measured,
                                    std::span<const double> predicted,
                                    const SegmentOptions& options, Mask mask) {
  const std::size_t len = t_s.size();
  check_size(len, dq_rad_s.size(), "worst_segments");
  check_size(len, measured.size(), "worst_segments");
  check_size(len, predicted.size(), "worst_segments");
  check_mask(mask, len, "worst_segments");
  const std::size_t w = std::max<std::size_t>(options.window, 1);
  std::vector<Segment> all;
  for (std::size_t b = 0; b < len; b += w) {
    Segment s;
    s.begin = b;
    s.end = std::min(len, b + w);
    s.t_begin_s = t_s[s.begin];
    s.t_end_s = t_s[s.end - 1];
    double sum_abs_r = 0.0, sum_r = 0.0, sum_m = 0.0, sum_am = 0.0, sum_r2 = 0.0;
    s.dq_min_rad_s = std::numeric_limits<double>::infinity();
    s.dq_max_rad_s = -std::numeric_limits<double>::infinity();
    for (std::size_t i = s.begin; i < s.end; ++i) {
      if (!use(mask, i)) continue;
      const double r = measured[i] - predicted[i];
      ++s.count;
      sum_abs_r += std::abs(r);
      sum_r += r;
      sum_r2 += r * r;
      sum_m += measured[i];
      sum_am += std::abs(measured[i]);
      s.dq_min_rad_s = std::min(s.dq_min_rad_s, dq_rad_s[i]);
      s.dq_max_rad_s = std::max(s.dq_max_rad_s, dq_rad_s[i]);
    }
    if (s.count == 0 || 2 * s.count < std::min(w, len)) continue;
    const double n = static_cast<double>(s.count);
    s.mean_abs_residual = sum_abs_r / n;
    s.mean_residual = sum_r / n;
    s.mean_measured = sum_m / n;
    s.rmse = std::sqrt(sum_r2 / n);
    s.direction = s.dq_min_rad_s > 0.0 ? 1 : (s.dq_max_rad_s < 0.0 ? -1 : 0);
    s.relative_error = relative_error(s.mean_residual, sum_am / n);
    std::string d = "t " + g3(s.t_begin_s) + "-" + g3(s.t_end_s) + " s, dq " +
                    g3(s.dq_min_rad_s) + ".." + g3(s.dq_max_rad_s) + " rad/s (" +
                    (s.direction > 0 ? "positive" : s.direction < 0 ? "negative" : "mixed") +
                    "): " + describe_relative_error(s.relative_error) + " (mean residual " +
                    g3_signed(s.mean_residual) + " " + std::string(options.effort_unit) +
                    ", mean |residual| " + g3(s.mean_abs_residual) + ")";
    s.description = std::move(d);
    all.push_back(std::move(s));
  }
  std::stable_sort(all.begin(), all.end(), [](const Segment& a, const Segment& b) {
    return a.mean_abs_residual > b.mean_abs_residual;
  });
  if (all.size() > options.count) all.resize(options.count);
  return all;
}

std::vector<std::size_t> worst_bins(const std::vector<Bin>& bins, std::size_t count) {
  std::vector<std::size_t> idx;
  for (std::size_t b = 0; b < bins.size(); ++b) {
    if (bins[b].count > 0) idx.push_back(b);
  }
  std::stable_sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) {
    return std::abs(bins[a].mean_residual) > std::abs(bins[b].mean_residual);
  });
  if (idx.size() > count) idx.resize(count);
  return idx;
}

std::string describe_bin(const Bin& bin, std::string_view variable, std::string_view unit,
                         std::string_view effort_unit) {
  return std::string(variable) + " in [" + g3(bin.lo) + ", " + g3(bin.hi) + "] " +
         std::string(unit) + ": " +
         describe_relative_error(relative_error(bin.mean_residual, bin.mean_abs_measured)) +
         " (mean residual " + g3_signed(bin.mean_residual) + " " + std::string(effort_unit) +
         ", " + std::to_string(bin.count) + " samples)";
}

}  // namespace ff::lab
