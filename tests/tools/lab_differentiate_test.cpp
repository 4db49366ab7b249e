// Tests of tools/ffmodel/lab/differentiate: exactness of the +-N central difference.
#include "tools/ffmodel/lab/differentiate.hpp"

#include <gtest/gtest.h>

#include <cmath>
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

}  // namespace
