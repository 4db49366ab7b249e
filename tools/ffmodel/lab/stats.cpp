#include "tools/ffmodel/lab/stats.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <utility>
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

// Samples that are not held (per `hold`, or y-equality if `hold` is empty) and not masked,
// into `out` (resized; its storage is kept for the next call).
void unheld(std::span<const double> y, Mask hold, Mask mask, std::size_t* removed, std::vector<double>& out) {
  out.resize(y.size());
  std::size_t n = 0;
  std::size_t rem = 0;
  for (std::size_t i = 0; i < y.size(); ++i) {
    const bool held = hold.empty() ? (i > 0 && y[i] == y[i - 1]) : hold[i] != 0;
    if (held) {
      ++rem;
      continue;
    }
    if (!use(mask, i)) continue;
    out[n++] = y[i];
  }
  out.resize(n);
  if (removed) *removed = rem;
}

// Per-thread work buffers: series of a whole log are several MB, and fresh pages cost a fault
// each (log/populate.hpp); these keep their storage between calls.
std::vector<double>& scratch(int which) {
  thread_local std::vector<double> buf[1];
  return buf[which];
}

// Order key of a finite double: unsigned integers in the order of the values (-0 just
// below +0, which compare equal as doubles and are interchangeable below).
inline std::uint64_t order_key(double x) noexcept {
  std::uint64_t b = 0;
  std::memcpy(&b, &x, sizeof b);
  return (b >> 63) ? ~b : (b | (std::uint64_t{1} << 63));
}

// The k-th smallest of v (0-based, k < size) and, when want_below, the (k-1)-th (k >= 1):
// exact, as std::nth_element gives, by the histogram of the top 16 bits of the order key: the
// bucket holding rank k is gathered and nth_element'ed. Leaves v unchanged.
std::pair<double, double> select_kth_histogram(const std::vector<double>& v, std::size_t k, bool want_below) {
  constexpr int kShift = 48;
  std::vector<std::uint32_t> hist(std::size_t{1} << (64 - kShift), 0);
  for (double x : v) ++hist[order_key(x) >> kShift];
  std::size_t below = 0, bucket = 0;
  while (below + hist[bucket] <= k) below += hist[bucket++];
  std::vector<double> members;
  members.reserve(hist[bucket]);
  double max_below = -std::numeric_limits<double>::infinity();
  bool have_below = false;
  for (double x : v) {
    const std::uint64_t b = order_key(x) >> kShift;
    if (b == bucket) {
      members.push_back(x);
    } else if (want_below && b < bucket && (!have_below || x > max_below)) {
      max_below = x;
      have_below = true;
    }
  }
  const std::size_t kk = k - below;
  std::nth_element(members.begin(), members.begin() + static_cast<std::ptrdiff_t>(kk), members.end());
  const double kth = members[kk];
  double prev = kth;
  if (want_below) prev = kk > 0 ? *std::max_element(members.begin(), members.begin() + static_cast<std::ptrdiff_t>(kk)) : max_below;
  return {kth, prev};
}

// The same, usually in one pass (Floyd and Rivest, "Expected time bounds for selection",
// CACM 18(3), 1975): two order statistics of an even sample bracket rank k; one pass counts the
// values below the bracket and gathers those inside, whose nth_element is the answer when rank
// k landed inside (else the histogram method decides).
std::pair<double, double> select_kth(const std::vector<double>& v, std::size_t k, bool want_below) {
  const std::size_t n = v.size();
  constexpr std::size_t kSample = 4096;
  if (n < 16 * kSample) return select_kth_histogram(v, k, want_below);
  std::vector<double> sample(kSample);
  for (std::size_t i = 0; i < kSample; ++i) sample[i] = v[i * n / kSample];
  const double p = static_cast<double>(k) / static_cast<double>(n);
  const double spread = 4.0 * std::sqrt(static_cast<double>(kSample) * p * (1.0 - p)) + 8.0;
  const auto lo_rank = static_cast<std::size_t>(std::max(0.0, p * kSample - spread));
  const auto hi_rank = static_cast<std::size_t>(std::min(kSample - 1.0, p * kSample + spread));
  std::nth_element(sample.begin(), sample.begin() + static_cast<std::ptrdiff_t>(lo_rank), sample.end());
  const double a = sample[lo_rank];
  std::nth_element(sample.begin() + static_cast<std::ptrdiff_t>(lo_rank), sample.begin() + static_cast<std::ptrdiff_t>(hi_rank),
                   sample.end());
  const double b = sample[hi_rank];
  std::size_t below = 0;
  // Room for twice the expected count; no call inside the loop (the running values stay in
  // registers), no branch on the common outcomes.
  std::vector<double> members(2 * n / kSample * (hi_rank - lo_rank + 1) + 64);
  double* const out = members.data();
  const std::size_t cap = members.size();
  std::size_t m = 0;
  for (double x : v) {
    below += static_cast<std::size_t>(x < a);
    const auto in = static_cast<std::size_t>((x >= a) & (x <= b));
    out[m < cap ? m : cap - 1] = x;  // kept only when inside (m advances); m >= cap: overflow
    m += in;
  }
  if (m >= cap || k < below || k >= below + m || (want_below && k == below && below == 0))
    return select_kth_histogram(v, k, want_below);
  members.resize(m);
  const std::size_t kk = k - below;
  std::nth_element(members.begin(), members.begin() + static_cast<std::ptrdiff_t>(kk), members.end());
  const double kth = members[kk];
  double prev = kth;
  if (want_below && kk > 0) prev = *std::max_element(members.begin(), members.begin() + static_cast<std::ptrdiff_t>(kk));
  if (want_below && kk == 0) {  // rank k - 1 is the largest value below the bracket
    prev = -std::numeric_limits<double>::infinity();
    for (double x : v) prev = x < a && x > prev ? x : prev;
  }
  return {kth, prev};
}

// Median (mean of the two middle values for an even count); 0 for none. v is unchanged.
double median_of(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  const std::size_t mid = v.size() / 2;
  const auto [m, lower] = select_kth(v, mid, v.size() % 2 == 0);
  return v.size() % 2 == 0 ? 0.5 * (m + lower) : m;
}

// Range of the used samples as std::minmax_element gives it: the first smallest and the last
// largest. Four running minima/maxima side by side (the extremes of distinct values do not
// depend on the order); equal values are equal bits except a zero's sign, which is then taken
// from the first (smallest) or last (largest) zero.
struct Range {
  double lo = 0.0;
  double hi = 0.0;
  std::size_t used = 0;
};
[[gnu::noinline]] Range masked_range(std::span<const double> x, Mask mask) noexcept {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  double lo[4] = {kInf, kInf, kInf, kInf};
  double hi[4] = {-kInf, -kInf, -kInf, -kInf};
  std::size_t used = 0;
  const std::size_t n = x.size();
  std::size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    for (std::size_t t = 0; t < 4; ++t) {
      if (!use(mask, i + t)) continue;
      const double v = x[i + t];
      ++used;
      lo[t] = v < lo[t] ? v : lo[t];
      hi[t] = hi[t] < v ? v : hi[t];
    }
  }
  for (; i < n; ++i) {
    if (!use(mask, i)) continue;
    const double v = x[i];
    ++used;
    lo[0] = v < lo[0] ? v : lo[0];
    hi[0] = hi[0] < v ? v : hi[0];
  }
  if (used == 0) return {};
  Range r{std::min(std::min(lo[0], lo[1]), std::min(lo[2], lo[3])), std::max(std::max(hi[0], hi[1]), std::max(hi[2], hi[3])),
          used};
  if (r.lo == 0.0) {
    for (std::size_t k = 0; k < n; ++k)
      if (use(mask, k) && x[k] == 0.0) {
        r.lo = x[k];
        break;
      }
  }
  if (r.hi == 0.0) {
    for (std::size_t k = n; k-- > 0;)
      if (use(mask, k) && x[k] == 0.0) {
        r.hi = x[k];
        break;
      }
  }
  return r;
}

// Per-bin sums of bin_residual; `bin_of` maps a value to its bin. The sums of the bin of the
// previous sample are held in locals while the samples stay in it (neighbouring samples
// mostly do); each bin still sums its samples in order. A function of its own so that the
// running sums stay in registers.
struct BinSums {
  double r = 0.0, m = 0.0, am = 0.0, r2 = 0.0;
  std::size_t count = 0;
};
template <class BinOf>
[[gnu::noinline]] void sum_bins(std::span<const double> x, std::span<const double> residual,
                                std::span<const double> measured, Mask mask, const std::vector<double>& edges,
                                std::vector<BinSums>& sums, BinOf bin_of) {
  (void)edges;
  const std::size_t nb = sums.size();
  std::size_t cur = nb;
  BinSums a;
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!use(mask, i)) continue;
    const std::size_t b = bin_of(x[i]);
    if (b != cur) {
      if (cur != nb) sums[cur] = a;
      cur = b;
      a = sums[b];
    }
    ++a.count;
    a.r += residual[i];
    a.m += measured[i];
    a.am += std::abs(measured[i]);
    a.r2 += residual[i] * residual[i];
  }
  if (cur != nb) sums[cur] = a;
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
  std::vector<double>& v = scratch(0);
  unheld(y, hold, mask, &e.repeats_removed, v);
  e.n_used = v.size();
  if (v.size() < 3) return e;
  // d in place of v: d[k-1] needs v[k-1..k+1], and v[k-1] is not needed after it.
  std::vector<double>& d = v;
  double ss = 0.0;  // for the MAD = 0 fallback, summed in the same order as d
  for (std::size_t k = 1; k + 1 < v.size(); ++k) {
    const double x = v[k + 1] - 2.0 * v[k] + v[k - 1];
    d[k - 1] = x;
    ss += x * x;
  }
  d.resize(d.size() - 2);
  const double med = median_of(d);
  for (auto& x : d) x = std::abs(x - med);
  const double mad = median_of(d);
  if (mad > 0.0) {
    e.sigma = 1.4826 * mad / std::sqrt(6.0);
  } else {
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
  std::vector<double>& r = scratch(0);
  unheld(residual, hold, mask, nullptr, r);
  if (w.decimation > 1) {
    std::size_t n = 0;
    for (std::size_t i = 0; i < r.size(); i += static_cast<std::size_t>(w.decimation)) r[n++] = r[i];
    r.resize(n);
  }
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
  // c(k) = sum_i r_i r_{i+k}, each summed over i in increasing order (as one loop per lag
  // would), eight lags per pass over r so that their sums proceed side by side.
  const std::size_t n = r.size();
  std::vector<double> c(static_cast<std::size_t>(lags) + 1, 0.0);
  for (std::size_t k0 = 1; k0 <= static_cast<std::size_t>(lags); k0 += 8) {
    const std::size_t g = std::min<std::size_t>(8, static_cast<std::size_t>(lags) + 1 - k0);
    double acc[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    const std::size_t full = n - (k0 + g - 1);  // i below this: every lag of the group in range
    std::size_t i = 0;
    if (g == 8) {
      for (; i < full; ++i) {
        const double a = r[i];
        const double* b = &r[i + k0];
        for (std::size_t t = 0; t < 8; ++t) acc[t] += a * b[t];
      }
    }
    for (; i < n; ++i) {
      for (std::size_t t = 0; t < g; ++t)
        if (i + k0 + t < n) acc[t] += r[i] * r[i + k0 + t];
    }
    for (std::size_t t = 0; t < g; ++t) c[k0 + t] = acc[t];
  }
  int outside = 0;
  for (int k = 1; k <= lags; ++k) {
    const auto ku = static_cast<std::size_t>(k);
    const double rho = c0 > 0.0 ? c[ku] / c0 : 0.0;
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
    const double med = median_of(dt);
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
  // Equal width needs the range only; equal count the order statistics (sort).
  std::vector<double> xs;
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  if (spacing == BinSpacing::equal_count) {
    xs.reserve(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) {
      if (use(mask, i)) xs.push_back(x[i]);
    }
    if (xs.empty()) return bins;
    std::sort(xs.begin(), xs.end());
    lo = xs.front();
    hi = xs.back();
  } else {
    const Range rg = masked_range(x, mask);
    if (rg.used == 0) return bins;
    lo = rg.lo;
    hi = rg.hi;
  }
  // Edges e[0..k]; a sample goes into the bin b with e[b] <= x < e[b+1] (the last closed).
  std::vector<double> edges(nb + 1);
  for (std::size_t b = 0; b <= nb; ++b) {
    if (spacing == BinSpacing::equal_width) {
      edges[b] = lo + (hi - lo) * static_cast<double>(b) / static_cast<double>(nb);
    } else {
      const std::size_t idx = std::min(xs.size() - 1, b * xs.size() / nb);
      edges[b] = xs[idx];
    }
  }
  edges[nb] = hi;
  // b = number of inner edges e[1..k-1] <= x (what upper_bound over them gives; the edges are
  // non-decreasing), found from a first guess (x - lo) / width and corrected against the edges.
  const bool even = spacing == BinSpacing::equal_width && hi > lo;
  const double per_unit = even ? static_cast<double>(nb) / (hi - lo) : 0.0;
  std::vector<BinSums> sums(nb);
  if (even) {
    sum_bins(x, residual, measured, mask, edges, sums, [&](double xi) {
      const double g = (xi - lo) * per_unit;
      std::size_t b = g <= 0.0 ? 0 : std::min(nb - 1, static_cast<std::size_t>(g));
      while (b > 0 && edges[b] > xi) --b;
      while (b + 1 < nb && edges[b + 1] <= xi) ++b;
      return b;
    });
  } else {
    sum_bins(x, residual, measured, mask, edges, sums, [&](double xi) {
      return static_cast<std::size_t>(std::upper_bound(edges.begin() + 1, edges.end() - 1, xi) - (edges.begin() + 1));
    });
  }
  std::vector<double> sum_r(nb), sum_m(nb), sum_am(nb), sum_r2(nb);
  for (std::size_t b = 0; b < nb; ++b) {
    sum_r[b] = sums[b].r;
    sum_m[b] = sums[b].m;
    sum_am[b] = sums[b].am;
    sum_r2[b] = sums[b].r2;
    bins[b].count = sums[b].count;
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
