// Tests of tools/ffmodel/lab/stats: error figures by hand, noise floor on synthetic data,
// whiteness on white and AR(1) residuals, binning and worst segments.
#include "tools/ffmodel/lab/stats.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "log/log_v1.hpp"

namespace {

using namespace ff::lab;
using namespace ff::log;

TEST(FitStats, matches_hand_computed_values) {
  const std::vector<double> m = {1, 2, 3, 4};
  const std::vector<double> p = {1, 2, 3, 5};
  const FitStats s = fit_stats(m, p);
  EXPECT_EQ(s.n, 4u);
  EXPECT_DOUBLE_EQ(s.rmse, 0.5);
  EXPECT_DOUBLE_EQ(s.std_measured, std::sqrt(1.25));
  EXPECT_DOUBLE_EQ(s.nrmse, 0.5 / std::sqrt(1.25));
  EXPECT_DOUBLE_EQ(s.r2, 0.8);
  EXPECT_DOUBLE_EQ(s.max_abs, 1.0);
  EXPECT_DOUBLE_EQ(s.mean_residual, -0.25);
  const std::vector<std::uint8_t> mask = {1, 1, 1, 0};
  const FitStats sm = fit_stats(m, p, mask);
  EXPECT_EQ(sm.n, 3u);
  EXPECT_DOUBLE_EQ(sm.rmse, 0.0);
  EXPECT_DOUBLE_EQ(sm.r2, 1.0);
  EXPECT_THROW(fit_stats(m, std::vector<double>{1.0}), std::invalid_argument);
}

// A smooth 1 kHz signal (a few Hz, amplitude 10) plus white Gaussian noise of std sigma.
std::vector<double> smooth_plus_noise(std::size_t n, double sigma, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd(0.0, sigma);
  std::vector<double> y(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double t = 1e-3 * static_cast<double>(i);
    y[i] = 10.0 * std::sin(2 * std::numbers::pi * 0.7 * t) + 3.0 * std::cos(2 * std::numbers::pi * 2.3 * t) +
           nd(rng);
  }
  return y;
}

TEST(NoiseFloor, is_within_15_percent_on_white_noise_over_a_smooth_signal) {
  for (double sigma : {0.01, 0.05, 0.3}) {
    for (std::uint64_t seed : {1u, 2u, 3u}) {
      const auto y = smooth_plus_noise(20000, sigma, seed);
      const NoiseEstimate e = estimate_noise(y);
      EXPECT_NEAR(e.sigma, sigma, 0.15 * sigma) << "sigma " << sigma << " seed " << seed;
      EXPECT_EQ(e.repeats_removed, 0u);
    }
  }
}

TEST(NoiseFloor, is_not_inflated_by_sample_and_hold_repeats) {
  const double sigma = 0.05;
  const auto base = smooth_plus_noise(20000, sigma, 9);
  // Hold every sample for a random 1..3 rows, as a logger polling faster than the sensor.
  std::mt19937_64 rng(4);
  std::uniform_int_distribution<int> reps(1, 3);
  std::vector<double> y;
  for (double v : base) {
    const int r = reps(rng);
    for (int k = 0; k < r; ++k) y.push_back(v);
  }
  const NoiseEstimate e = estimate_noise(y);
  EXPECT_NEAR(e.sigma, sigma, 0.15 * sigma);
  EXPECT_EQ(e.n_used, base.size());
  EXPECT_EQ(e.repeats_removed, y.size() - base.size());
  // With an explicit row hold mask the result is the same.
  const auto hold = hold_mask(y);
  EXPECT_DOUBLE_EQ(estimate_noise(y, hold).sigma, e.sigma);
}

TEST(NoiseFloor, is_robust_to_steps_such_as_friction_reversals) {
  const double sigma = 0.05;
  auto y = smooth_plus_noise(20000, sigma, 5);
  for (std::size_t i = 0; i < y.size(); ++i) y[i] += ((i / 500) % 2 == 0) ? 2.0 : -2.0;
  EXPECT_NEAR(estimate_noise(y).sigma, sigma, 0.15 * sigma);
}

TEST(NoiseFloor, handles_short_and_quantised_series) {
  EXPECT_EQ(estimate_noise(std::vector<double>{1.0, 2.0}).sigma, 0.0);
  std::vector<double> q(1000, 0.0);
  for (std::size_t i = 0; i < q.size(); i += 10) q[i] = 1.0;  // mostly flat, MAD = 0
  EXPECT_GT(estimate_noise(q).sigma, 0.0);
}

TEST(Whiteness, white_noise_is_white_and_ar1_is_not) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> nd(0.0, 1.0);
  const std::size_t n = 20000;
  std::vector<double> white(n), ar(n);
  double a = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    white[i] = nd(rng);
    a = 0.5 * a + nd(rng);
    ar[i] = a;
  }
  const Whiteness w = whiteness_test(white);
  EXPECT_TRUE(w.white) << "outside " << w.fraction_outside << " max " << w.max_abs_acf;
  EXPECT_EQ(w.lags, 25);
  EXPECT_EQ(w.n, n);
  EXPECT_NEAR(w.band, 2.576 / std::sqrt(static_cast<double>(n)), 1e-12);
  EXPECT_LT(w.max_abs_acf, 0.05);

  const Whiteness wa = whiteness_test(ar);
  EXPECT_FALSE(wa.white);
  EXPECT_NEAR(wa.acf[0], 0.5, 0.03);
  EXPECT_GT(wa.fraction_outside, 0.1);

  // Decimating by 10 leaves rho = 0.5^10: white again.
  WhitenessOptions opt;
  opt.decimation = 10;
  const Whiteness wd = whiteness_test(ar, opt);
  EXPECT_TRUE(wd.white);
  EXPECT_EQ(wd.n, n / 10);
  EXPECT_EQ(wd.decimation, 10);
}

TEST(Whiteness, removes_holds_and_reports_too_short) {
  std::mt19937_64 rng(12);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::vector<double> y;
  for (int i = 0; i < 10000; ++i) {
    const double v = nd(rng);
    y.push_back(v);
    y.push_back(v);  // every sample held once: without removal rho(1) = 0.5
  }
  EXPECT_TRUE(whiteness_test(y).white);
  const Whiteness s = whiteness_test(std::vector<double>{1.0, 2.0, 3.0});
  EXPECT_EQ(s.lags, 0);
  EXPECT_FALSE(s.white);
}

TEST(Whiteness, decimation_follows_filter_metadata) {
  Log log;
  EXPECT_EQ(decimation_for(log), 1);
  log.meta["filter_Hz"] = "50";
  log.meta["rate_hz"] = "1000";
  EXPECT_EQ(decimation_for(log), 10);
  log.meta.erase("rate_hz");
  log.t_s = {0.0, 0.002, 0.004, 0.006};  // 500 Hz from the median dt
  EXPECT_EQ(decimation_for(log), 5);
  log.meta["filter_Hz"] = "garbage";
  EXPECT_EQ(decimation_for(log), 1);
}

TEST(Binning, averages_the_residual_per_bin) {
  std::vector<double> x, r, m;
  for (int i = 0; i < 1000; ++i) {
    const double v = -1.0 + 2.0 * (i + 0.5) / 1000.0;
    x.push_back(v);
    r.push_back(v > 0.0 ? 1.0 : 0.0);
    m.push_back(2.0);
  }
  const auto bins = bin_residual(x, r, m, 4);
  ASSERT_EQ(bins.size(), 4u);
  EXPECT_EQ(bins[0].count + bins[1].count + bins[2].count + bins[3].count, 1000u);
  EXPECT_EQ(bins[0].count, 250u);
  EXPECT_DOUBLE_EQ(bins[0].mean_residual, 0.0);
  EXPECT_DOUBLE_EQ(bins[3].mean_residual, 1.0);
  EXPECT_DOUBLE_EQ(bins[3].rmse, 1.0);
  EXPECT_DOUBLE_EQ(bins[3].mean_measured, 2.0);
  EXPECT_DOUBLE_EQ(bins[0].lo, x.front());
  EXPECT_DOUBLE_EQ(bins[3].hi, x.back());
  const auto worst = worst_bins(bins, 2);
  ASSERT_EQ(worst.size(), 2u);
  EXPECT_TRUE(worst[0] == 2 || worst[0] == 3);
  EXPECT_NE(describe_bin(bins[3], "dq", "rad/s", "Nm").find("model 50 % low"), std::string::npos)
      << describe_bin(bins[3], "dq", "rad/s", "Nm");
  const auto q = bin_residual(x, r, m, 5, BinSpacing::equal_count);
  for (const auto& b : q) EXPECT_EQ(b.count, 200u);
  EXPECT_THROW(bin_residual(x, r, m, 0), std::invalid_argument);
}

TEST(WorstSegments, finds_the_window_where_the_model_is_low_and_describes_it) {
  const std::size_t n = 5000;
  std::vector<double> t(n), dq(n), meas(n), pred(n);
  for (std::size_t i = 0; i < n; ++i) {
    t[i] = 1e-3 * static_cast<double>(i);
    dq[i] = std::sin(2 * std::numbers::pi * 0.2 * t[i]);  // positive in the first 2.5 s
    meas[i] = 10.0;
    pred[i] = (i >= 1000 && i < 1500) ? 6.0 : 9.9;  // 40 % low in one window
  }
  SegmentOptions opt;
  opt.window = 500;
  opt.count = 2;
  const auto segs = worst_segments(t, dq, meas, pred, opt);
  ASSERT_EQ(segs.size(), 2u);
  EXPECT_EQ(segs[0].begin, 1000u);
  EXPECT_EQ(segs[0].end, 1500u);
  EXPECT_NEAR(segs[0].relative_error, -0.4, 1e-12);
  EXPECT_EQ(segs[0].direction, 1);
  EXPECT_NE(segs[0].description.find("model 40 % low"), std::string::npos) << segs[0].description;
  EXPECT_NE(segs[0].description.find("positive"), std::string::npos) << segs[0].description;
  EXPECT_EQ(describe_relative_error(0.12), "model 12 % high");
}


// The statistics as written in one plain pass each (sort-free median by std::nth_element, one
// loop per lag, std::upper_bound per sample): the library must give the same bits.
namespace reference {

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  double m = v[mid];
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid)));
  return m;
}

double noise_sigma(const std::vector<double>& y) {
  std::vector<double> v;
  for (std::size_t i = 0; i < y.size(); ++i)
    if (!(i > 0 && y[i] == y[i - 1])) v.push_back(y[i]);
  if (v.size() < 3) return 0.0;
  std::vector<double> d;
  for (std::size_t k = 1; k + 1 < v.size(); ++k) d.push_back(v[k + 1] - 2.0 * v[k] + v[k - 1]);
  const double med = median(d);
  std::vector<double> a;
  for (double x : d) a.push_back(std::abs(x - med));
  const double mad = median(a);
  if (mad > 0.0) return 1.4826 * mad / std::sqrt(6.0);
  double ss = 0.0;
  for (double x : d) ss += x * x;
  return std::sqrt(ss / static_cast<double>(d.size()) / 6.0);
}

std::vector<double> acf(std::vector<double> r, int lags) {
  double mean = 0.0;
  for (double x : r) mean += x;
  mean /= static_cast<double>(r.size());
  for (auto& x : r) x -= mean;
  double c0 = 0.0;
  for (double x : r) c0 += x * x;
  std::vector<double> out;
  for (int k = 1; k <= lags; ++k) {
    double c = 0.0;
    for (std::size_t i = 0; i + static_cast<std::size_t>(k) < r.size(); ++i) c += r[i] * r[i + static_cast<std::size_t>(k)];
    out.push_back(c / c0);
  }
  return out;
}

}  // namespace reference

TEST(Statistics, equal_a_plain_one_pass_implementation_bit_for_bit) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> nd(0.0, 1.0);
  for (std::size_t n : {std::size_t{3}, std::size_t{4}, std::size_t{101}, std::size_t{1000}, std::size_t{200001}}) {
    for (int kind = 0; kind < 3; ++kind) {
      std::vector<double> y(n);
      for (std::size_t i = 0; i < n; ++i) {
        const double x = 5.0 * std::sin(1e-3 * static_cast<double>(i)) + 0.02 * nd(rng);
        y[i] = kind == 0 ? x : kind == 1 ? std::round(x * 20.0) / 20.0 : (i % 3 == 0 ? 0.0 : -0.0);  // plain, quantised, zeros
      }
      EXPECT_EQ(estimate_noise(y).sigma, reference::noise_sigma(y)) << n << " " << kind;
      WhitenessOptions wo;
      wo.max_lag = 30;
      const Whiteness w = whiteness_test(y, wo);
      if (w.lags > 0 && kind == 0) {
        EXPECT_EQ(w.acf, reference::acf(y, w.lags)) << n;  // no exact repeats to drop in y
      }
      const std::vector<double> x(y.begin(), y.end());
      std::vector<double> res(n), meas(n);
      for (std::size_t i = 0; i < n; ++i) {
        res[i] = nd(rng);
        meas[i] = nd(rng);
      }
      const auto bins = bin_residual(x, res, meas, 7);
      // Per-bin sums in sample order with std::upper_bound over the inner edges.
      std::vector<double> edges;
      for (const auto& b : bins) edges.push_back(b.lo);
      edges.push_back(bins.back().hi);
      std::vector<double> sr(7, 0.0);
      std::vector<std::size_t> cnt(7, 0);
      for (std::size_t i = 0; i < n; ++i) {
        const auto b = static_cast<std::size_t>(std::upper_bound(edges.begin() + 1, edges.end() - 1, x[i]) - (edges.begin() + 1));
        sr[b] += res[i];
        ++cnt[b];
      }
      for (std::size_t b = 0; b < 7; ++b) {
        EXPECT_EQ(bins[b].count, cnt[b]) << n << " " << kind << " bin " << b;
        if (cnt[b]) {
          EXPECT_EQ(bins[b].mean_residual, sr[b] / static_cast<double>(cnt[b]));
        }
      }
    }
  }
}

}  // namespace
