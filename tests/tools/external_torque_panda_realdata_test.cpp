// The sensorless external-torque estimate on real data (issue 11; label realdata): the Franka
// Panda's exciting trajectory of shared/data/real/panda_gaz2019 (path: $FF_SHARED_DIR, else the
// build's FF_SHARED_DIR), free motion with no contact, so the true external torque is zero and
// whatever the momentum observer (model/external_torque.hpp) shows is the model's error.
//  - Per joint, the estimate stays within the lab's residual: RMS(r) <= the rmse of the model's
//    prediction error there (tau - RNEA - tau_f with ddq by a central difference over +-15
//    samples, ffmodel compare's rmse_all, the README's row), and within that README row.
//  - It is not degenerate: RMS(r) >= 0.5 x RMS(L[-residual]), the lab's residual seen through
//    the observer's own first-order lag L (an estimator that returned zero would fail).
// Printed, not asserted: RMS(r - L[-residual]) and the correlation of r with L[-residual]. On
// J5-J7 the two agree (correlation 0.88-1.00); on J1-J4 the estimate has more slow content than
// the lagged residual, and the lab's residual itself depends on its ddq smoothing (J1: 1.46,
// 0.59, 0.45 Nm at windows 5, 15, 30), which the momentum form (no ddq) does not have.
#include "config/robot_loader.hpp"
#include "model/compensation.hpp"
#include "model/external_torque.hpp"
#include "tools/ffmodel/lab/predict.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>

namespace {

namespace fs = std::filesystem;
using namespace ff;

const double kReadme[7] = {0.60, 1.06, 0.60, 0.63, 0.18, 0.16, 0.08};  // tau - RNEA - tau_f, Nm

std::string csv_path() {
  const char* env = std::getenv("FF_SHARED_DIR");
  const fs::path dir = env ? fs::path(env) : fs::path(FF_SHARED_DIR);
  return (dir / "data/real/panda_gaz2019/panda_exciting_traj_1.csv").string();
}

TEST(PandaRealData, external_torque_estimate_stays_within_the_lab_residual) {
  if (!fs::exists(csv_path())) GTEST_SKIP() << "real data absent: " << csv_path() << " (set FF_SHARED_DIR)";
  const auto lr = config::load_robot_file(std::string(FF_SOURCE_DIR) + "/config/robots/franka-panda.yaml");
  ASSERT_TRUE(lr.robot) << config::format_errors(lr.errors);
  std::string err;
  const auto m = model::Model::build(*lr.robot, &err);
  ASSERT_TRUE(m) << err;
  const int n = m->joints();
  ASSERT_EQ(n, 7);
  ffmodel::lablib::LogLoadOptions lo;
  lo.diff_window = 15;  // as the README's residual row (tests/tools/ffmodel_panda_realdata_test.cpp)
  lo.ddq_mode = lab::DdqFilter::Mode::off;  // the raw difference, as that row
  const auto lg_r = ffmodel::lablib::read_log(csv_path(), *m, lo);
  ASSERT_TRUE(lg_r.ok()) << lg_r.error().message;
  const log::Log& lg = lg_r.value();
  ASSERT_EQ(lg.effort_kind, log::EffortKind::torque_Nm);
  const auto p_r = ffmodel::lablib::predict(*m, lg);
  ASSERT_TRUE(p_r.ok()) << p_r.error().message;
  const auto& p = p_r.value();

  model::MomentumObserver mo(*m);
  model::ExternalTorqueInput in;
  in.q_rad.resize(n);
  in.dq_rad_s.resize(n);
  in.tau_motor_Nm.resize(n);
  in.temp_C.resize(n);
  model::ExternalTorqueEstimate est;
  std::vector<double> lag(static_cast<size_t>(n), 0.0), se_r(lag), se_d(lag), se_res(lag), se_l(lag), s_rl(lag);
  std::size_t scored = 0;
  const double t_start = lg.t_s.front() + 1.0;  // the observer's start (r = 0 at row 0) settled
  for (std::size_t r = 0; r < lg.rows; ++r) {
    for (int j = 0; j < n; ++j) {
      const auto u = static_cast<size_t>(j);
      in.q_rad[j] = lg.q_rad[u][r];
      in.dq_rad_s[j] = lg.dq_rad_s[u][r];
      in.tau_motor_Nm[j] = lg.effort[u][r] - m->friction(j).torque_offset_Nm();  // torque log: tau = tau_m + tau0
      in.temp_C[j] = model::friction_temperature_C(*m, j, lg.has_temp() ? lg.temp_C[u][r] : 0.0, lg.has_temp());
    }
    const double h = r == 0 ? 0.0 : lg.t_s[r] - lg.t_s[r - 1];
    mo.update(*m, in, std::chrono::nanoseconds(static_cast<long long>(std::llround(h * 1e9))), est);
    for (int j = 0; j < n; ++j) {
      const auto u = static_cast<size_t>(j);
      const double a = 1.0 - std::exp(-mo.gain_per_s(j) * h);
      lag[u] += a * (-p.residual[u][r] - lag[u]);  // L[-residual], the observer's own lag
    }
    if (lg.t_s[r] < t_start) continue;
    ++scored;
    for (int j = 0; j < n; ++j) {
      const auto u = static_cast<size_t>(j);
      se_r[u] += est.tau_ext_Nm[j] * est.tau_ext_Nm[j];
      se_d[u] += (est.tau_ext_Nm[j] - lag[u]) * (est.tau_ext_Nm[j] - lag[u]);
      se_res[u] += p.residual[u][r] * p.residual[u][r];
      se_l[u] += lag[u] * lag[u];
      s_rl[u] += est.tau_ext_Nm[j] * lag[u];
    }
  }
  ASSERT_GT(scored, lg.rows / 2);
  for (int j = 0; j < n; ++j) {
    const auto u = static_cast<size_t>(j);
    const double N = static_cast<double>(scored);
    const double rms_r = std::sqrt(se_r[u] / N), rms_d = std::sqrt(se_d[u] / N), res = std::sqrt(se_res[u] / N);
    const double corr = s_rl[u] / std::sqrt(se_r[u] * se_l[u]);
    std::printf("joint %d: RMS(tau_ext_est) %.3f Nm, lab residual rmse %.3f Nm, RMS(est - L[-residual]) %.3f Nm, "
                "RMS(L[-residual]) %.3f Nm, correlation %.3f\n", j + 1, rms_r, res, rms_d, std::sqrt(se_l[u] / N), corr);
    EXPECT_LE(rms_r, res) << "joint " << j + 1;
    EXPECT_LE(rms_r, kReadme[j]) << "joint " << j + 1;
    EXPECT_GE(rms_r, 0.5 * std::sqrt(se_l[u] / N)) << "joint " << j + 1;
  }
}

}  // namespace
