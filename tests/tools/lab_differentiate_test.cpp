// Tests of tools/ffmodel/lab/differentiate: exactness of the +-N central difference; the
// zero-phase low-pass (gain, no phase, ends), the motion-bandwidth rule and the acceleration
// ensure_ddq derives with it (docs/lab-effects.md "Acceleration from a log").
#include "tools/ffmodel/lab/differentiate.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include "log/log_v1.hpp"

namespace {

using ff::lab::central_difference;

TEST(CentralDifference, is_exact_for_a_quadratic_on_a_uniform_grid_where_symmetric) {
  const std::size_t n = 1000;
  std::vector<double> t(n), x(n);
  for (std::size_t i = 0; i < n; ++i) {
    t[i] = 1e-3 * static_cast<double>(i);
    x[i] = 3.0 * t[i] * t[i] - 2.0 * t[i] + 0.5;
  }
  const auto d = central_difference(t, x, 15);
  ASSERT_EQ(d.size(), n);
  for (std::size_t i = 1; i + 1 < n; ++i) {
    EXPECT_NEAR(d[i], 6.0 * t[i] - 2.0, 1e-9) << i;  // shrunk symmetric windows included
  }
  // Ends: one-sided over 15 samples: derivative at the window's midpoint.
  EXPECT_NEAR(d[0], 6.0 * (0.5 * t[15]) - 2.0, 1e-9);
  EXPECT_NEAR(d[n - 1], 6.0 * (0.5 * (t[n - 1] + t[n - 16])) - 2.0, 1e-9);
}

TEST(CentralDifference, is_exact_for_a_linear_signal_on_an_irregular_grid) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> dt(0.7e-3, 8.8e-3);
  const std::size_t n = 500;
  std::vector<double> t(n), x(n);
  double tt = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    t[i] = tt;
    x[i] = 1.25 - 0.75 * tt;
    tt += dt(rng);
  }
  for (int w : {1, 5, 15, 40}) {
    const auto d = central_difference(t, x, w);
    for (std::size_t i = 0; i < n; ++i) EXPECT_NEAR(d[i], -0.75, 1e-9) << "w " << w << " i " << i;
  }
}

TEST(CentralDifference, survives_held_time_stamps_and_tiny_inputs) {
  const std::vector<double> t = {0.0, 0.0, 0.0, 0.001, 0.001, 0.002};
  const std::vector<double> x = {0.0, 0.0, 0.0, 1.0, 1.0, 2.0};
  const auto d = central_difference(t, x, 1);
  for (double v : d) EXPECT_TRUE(std::isfinite(v));
  EXPECT_NEAR(d[4], 1000.0, 1e-9);
  const std::vector<double> same = {1.0, 1.0, 1.0};
  const auto z = central_difference(same, same, 2);
  for (double v : z) EXPECT_EQ(v, 0.0);
  EXPECT_TRUE(central_difference(std::vector<double>{}, std::vector<double>{}).empty());
  EXPECT_EQ(central_difference(std::vector<double>{1.0}, std::vector<double>{2.0}), std::vector<double>{0.0});
  EXPECT_THROW(central_difference(std::vector<double>{1.0}, std::vector<double>{}), std::invalid_argument);
  EXPECT_THROW(central_difference(t, x, 0), std::invalid_argument);
}

TEST(CentralDifference, ensure_ddq_fills_only_when_absent) {
  ff::log::Log log;
  log.joints = 1;
  log.rows = 100;
  log.t_s.resize(100);
  log.dq_rad_s.assign(1, std::vector<double>(100));
  for (std::size_t i = 0; i < 100; ++i) {
    log.t_s[i] = 0.01 * static_cast<double>(i);
    log.dq_rad_s[0][i] = 2.0 * log.t_s[i];
  }
  EXPECT_TRUE(ff::lab::ensure_ddq(log, 15));
  ASSERT_TRUE(log.has_ddq());
  for (double v : log.ddq_rad_s2[0]) EXPECT_NEAR(v, 2.0, 1e-9);
  EXPECT_FALSE(ff::lab::ensure_ddq(log, 15));
}

// A sine far inside the pass band keeps its amplitude and phase; one far above it is removed;
// a ramp (the odd-reflection padding) passes unchanged up to the ends.
TEST(ZeroPhaseLowpass, passes_the_band_without_phase_and_removes_what_is_above) {
  const std::size_t n = 20000;
  std::vector<double> t(n), slow(n), fast(n), ramp(n);
  for (std::size_t i = 0; i < n; ++i) {
    t[i] = 1e-3 * static_cast<double>(i);
    slow[i] = std::sin(2 * std::numbers::pi * 0.5 * t[i]);
    fast[i] = std::sin(2 * std::numbers::pi * 100.0 * t[i]);
    ramp[i] = 0.3 - 2.0 * t[i];
  }
  const auto ys = ff::lab::zero_phase_lowpass(t, slow, 5.0);
  const auto yf = ff::lab::zero_phase_lowpass(t, fast, 5.0);
  const auto yr = ff::lab::zero_phase_lowpass(t, ramp, 5.0);
  // |H|^2 = 1 / (1 + (f/fc)^4): 0.5 Hz at 5 Hz keeps 1 - 1e-4; 100 Hz is down to 6e-6.
  double es = 0.0, ef = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    es = std::max(es, std::abs(ys[i] - slow[i] / (1.0 + 1e-4)));
    ef = std::max(ef, i > 2000 && i < n - 2000 ? std::abs(yf[i]) : 0.0);
    EXPECT_NEAR(yr[i], ramp[i], 1e-6) << i;
  }
  EXPECT_LT(es, 1e-3) << "no phase, the pass-band amplitude kept";
  EXPECT_LT(ef, 1e-5);
  EXPECT_THROW(ff::lab::zero_phase_lowpass(t, slow, 0.0), std::invalid_argument);
  // Too few samples, or a cut-off at or above 0.45 x the rate: unchanged.
  EXPECT_EQ(ff::lab::zero_phase_lowpass(t, slow, 600.0), slow);
}

// The bandwidth of a 5-harmonic motion (0.1 .. 0.5 Hz) is found at the top harmonic whatever
// white noise the drive adds; pure noise has no band.
TEST(SignalBandwidth, finds_the_motion_band_under_noise_and_none_in_pure_noise) {
  const std::size_t n = 20000;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::vector<double> t(n), x(n), noisy(n), noise(n);
  for (std::size_t i = 0; i < n; ++i) {
    t[i] = 1e-3 * static_cast<double>(i);
    x[i] = 0.0;
    for (int l = 1; l <= 5; ++l) x[i] += 0.3 * std::sin(2 * std::numbers::pi * 0.1 * l * t[i] + l);
    noise[i] = 0.01 * nd(rng);
    noisy[i] = x[i] + noise[i];
  }
  const double b = ff::lab::signal_bandwidth_Hz(t, x);
  const double bn = ff::lab::signal_bandwidth_Hz(t, noisy);
  std::printf("bandwidth %.3f Hz, with noise %.3f Hz\n", b, bn);
  EXPECT_GT(b, 0.5);
  EXPECT_LT(b, 1.5);
  EXPECT_NEAR(bn, b, 0.2 * b);
  EXPECT_EQ(ff::lab::signal_bandwidth_Hz(t, noise), 0.0);
  EXPECT_EQ(ff::lab::signal_bandwidth_Hz(t, std::vector<double>(n, 1.0)), 0.0);
}

// ensure_ddq with the automatic filter: the acceleration of a noisy velocity is the true one
// within a few % of its rms, where the central difference alone leaves the noise in; it says
// what it did in the log's meta.
TEST(EnsureDdq, low_passes_a_noisy_velocity_and_says_so) {
  const std::size_t n = 20000;
  std::mt19937_64 rng(9);
  std::normal_distribution<double> nd(0.0, 1.0);
  ff::log::Log log;
  log.joints = 1;
  log.rows = n;
  log.t_s.resize(n);
  log.dq_rad_s.assign(1, std::vector<double>(n));
  std::vector<double> truth(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double t = 1e-3 * static_cast<double>(i);
    log.t_s[i] = t;
    double dq = 0.0, ddq = 0.0;
    for (int l = 1; l <= 5; ++l) {
      const double w = 2 * std::numbers::pi * 0.1 * l;
      dq += 0.3 * std::sin(w * t + l);
      ddq += 0.3 * w * std::cos(w * t + l);
    }
    log.dq_rad_s[0][i] = dq + 0.01 * nd(rng);
    truth[i] = ddq;
  }
  ff::log::Log raw = log;
  EXPECT_TRUE(ff::lab::ensure_ddq(log, ff::lab::DdqFilter{}));
  EXPECT_TRUE(ff::lab::ensure_ddq(raw, 15));
  double e = 0.0, er = 0.0, s = 0.0;
  for (std::size_t i = 1000; i < n - 1000; ++i) {
    e += std::pow(log.ddq_rad_s2[0][i] - truth[i], 2);
    er += std::pow(raw.ddq_rad_s2[0][i] - truth[i], 2);
    s += truth[i] * truth[i];
  }
  std::printf("ddq error / rms: low-passed %.4f, central difference %.4f\n", std::sqrt(e / s), std::sqrt(er / s));
  EXPECT_LT(std::sqrt(e / s), 0.03);
  EXPECT_GT(std::sqrt(er / s), 0.15);
  EXPECT_NE(ff::lab::ddq_description(log).find("low-passed zero-phase"), std::string::npos) << ff::lab::ddq_description(log);
  EXPECT_EQ(ff::lab::ddq_description(raw).find("low-passed"), std::string::npos);
}

}  // namespace
