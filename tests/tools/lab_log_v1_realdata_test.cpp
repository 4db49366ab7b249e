// The real Panda identification log (shared/data/real/panda_gaz2019, README there) read with
// the v1 reader: size, joint count, effort kind, irregular and held samples.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "tools/ffmodel/lab/lab.hpp"  // the umbrella header, compiled here

namespace {

const std::filesystem::path kDir = std::filesystem::path(FF_SHARED_DIR) / "data/real/panda_gaz2019";
const std::filesystem::path kCsv = kDir / "panda_exciting_traj_1.csv";

TEST(LogV1RealData, reads_the_panda_exciting_trajectory) {
  if (!std::filesystem::exists(kCsv)) {
    GTEST_SKIP() << "real data folder absent: " << kCsv.string()
                 << " (shared/data/real/panda_gaz2019 is not beside this checkout)";
  }
  ff::log::ReadOptions opt;
  opt.expected_joints = 7;
  const ff::log::Log log = ff::log::read_log_v1(kCsv.string(), opt);
  EXPECT_EQ(log.rows, 20544u);
  EXPECT_EQ(log.joints, 7);
  EXPECT_EQ(log.effort_kind, ff::log::EffortKind::torque_Nm);
  EXPECT_EQ(ff::log::effort_unit(log.effort_kind), "Nm");
  EXPECT_FALSE(log.has_ddq());
  EXPECT_EQ(log.skipped_rows, 0u);
  // First row (README: at rest, q = gen_q0).
  EXPECT_DOUBLE_EQ(log.t_s[0], 0.0);
  EXPECT_DOUBLE_EQ(log.q_rad[0][0], -0.9584);
  EXPECT_DOUBLE_EQ(log.effort[1][0], -14.3208);
  // README: 20.999 s, dt 0.7..8.8 ms, joint 2 torque reaches +-38 Nm.
  EXPECT_NEAR(log.t_s.back(), 20.999, 2e-3);
  double dt_max = 0.0;
  for (std::size_t i = 1; i < log.rows; ++i) dt_max = std::max(dt_max, log.t_s[i] - log.t_s[i - 1]);
  EXPECT_GT(dt_max, 5e-3);
  const auto [mn, mx] = std::minmax_element(log.effort[1].begin(), log.effort[1].end());
  EXPECT_NEAR(std::max(-*mn, *mx), 38.3, 0.5);
  // Sample-and-hold rows exist and are detected.
  const auto hold = ff::lab::hold_mask(log);
  const auto held = std::count(hold.begin(), hold.end(), std::uint8_t{1});
  EXPECT_GT(held, 40);
  // ddq by the +-15 sample central difference is finite everywhere.
  ff::log::Log copy = log;
  EXPECT_TRUE(ff::lab::ensure_ddq(copy));
  for (const auto& col : copy.ddq_rad_s2) {
    for (double v : col) ASSERT_TRUE(std::isfinite(v));
  }
  // README: logged dq agrees with the derivative of q over +-20 samples to about 0.01 rad/s
  // (measured here: 0.013-0.016 rad/s rms per joint).
  for (int j = 0; j < 7; ++j) {
    const auto ju = static_cast<std::size_t>(j);
    const auto d = ff::lab::central_difference(log.t_s, log.q_rad[ju], 20);
    const auto s = ff::lab::fit_stats(log.dq_rad_s[ju], d);
    EXPECT_LT(s.rmse, 0.03) << "joint " << j + 1;
  }
  // The torque sensor noise floor (measured: 0.03-0.065 Nm) is below the best published model's
  // residual (README: 0.08-1.06 Nm rms), so that model is not at the noise floor.
  for (int j = 0; j < 7; ++j) {
    const auto noise = ff::lab::estimate_noise(log.effort[static_cast<std::size_t>(j)], hold);
    EXPECT_GT(noise.sigma, 0.005) << "joint " << j + 1;
    EXPECT_LT(noise.sigma, 0.08) << "joint " << j + 1;
    EXPECT_EQ(noise.repeats_removed, static_cast<std::size_t>(held));
  }
}

}  // namespace
