// In-process data for the model lab tests: a truth model (the shipped industrial robot + one
// effect), model::PlantSim with known current noise, driven in position mode by a stiff
// computed-torque PD controller built on the CONFIG model (not the truth), logged as a
// log v1 table in memory (measured current from PlantSim::measure()).
#pragma once

#include "config/robot_loader.hpp"
#include "log/log_v1.hpp"
#include "model/plant.hpp"
#include "model/rnea.hpp"
#include "model/trajectory.hpp"

#include <chrono>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace ff::testing {

inline model::RobotDescription industrial_description() {
  const auto r = config::load_robot_file(std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml");
  if (!r.robot) throw std::runtime_error(config::format_errors(r.errors));
  return *r.robot;
}

inline model::Model build(const model::RobotDescription& d) {
  std::string err;
  auto m = model::Model::build(d, &err);
  if (!m) throw std::runtime_error("Model::build: " + err);
  return *m;
}

// Reference motion per joint (q, dq, ddq); joints without a generator hold their start.
using Reference = std::function<void(double t, model::VecJ& q, model::VecJ& dq, model::VecJ& ddq)>;

struct SimOptions {
  double duration_s = 20.0;
  double rate_hz = 1000.0;
  std::uint64_t seed = 1;
  std::vector<double> current_noise_A;  // per joint (known sigma)
  std::vector<double> velocity_noise_rad_s;  // per joint; empty: none
  double initial_temperature_C = 40.0;
  double ambient_C = 40.0;
  double thermal_capacity_J_per_K = 3000.0;
  bool log_temperature = false;
  double warmup_s = 1.0;  // simulated, not logged: the start transient (reference not at rest)
  // Stiff computed torque: omega 316 rad/s (omega dt = 0.32 at 1 kHz), damping ratio 0.8; stiff
  // enough that stiction of the light wrist joints gives short stick-slip, not a stuck joint.
  double kp_per_s2 = 1e5, kd_per_s = 500.0;
};

// Runs the plant of `truth` along `ref`, controlled with `config`'s model; returns the log.
// The model with one more effect on joint j (a plant truth with a hidden effect).
inline model::Model with_effect(model::Model m, int j, const model::EffectSpec& spec) {
  model::Effect e;
  std::string err;
  if (!model::Effect::from_spec(spec, &e, &err)) throw std::runtime_error(err);
  auto f = m.friction(j);
  if (!f.add_effect(e, &err)) throw std::runtime_error(err);
  m.set_friction(j, f);
  return m;
}

inline log::Log simulate(const model::Model& truth, const model::Model& config, const Reference& ref,
                         const SimOptions& o) {
  const int n = truth.joints();
  model::PlantOptions po;
  po.substeps = 4;
  po.seed = o.seed;
  po.initial_temperature_C = o.initial_temperature_C;
  po.ambient_C = o.ambient_C;
  for (int j = 0; j < n; ++j) {
    auto& jo = po.joint[static_cast<std::size_t>(j)];
    jo.current_noise_A = o.current_noise_A.at(static_cast<std::size_t>(j));
    if (!o.velocity_noise_rad_s.empty()) jo.velocity_noise_rad_s = o.velocity_noise_rad_s.at(static_cast<std::size_t>(j));
    jo.current_bandwidth_Hz = 1e5;
    jo.thermal_capacity_J_per_K = o.thermal_capacity_J_per_K;
  }
  model::PlantSim plant(truth, po);
  model::VecJ qd(n), dqd(n), ddqd(n);
  ref(0.0, qd, dqd, ddqd);
  plant.reset(qd);
  model::Workspace ws(config);
  log::Log lg;
  lg.file = "sim.csv";
  lg.joints = n;
  lg.effort_kind = log::EffortKind::current_A;
  const auto rows = static_cast<std::size_t>(o.duration_s * o.rate_hz);
  const auto warm = static_cast<std::size_t>(o.warmup_s * o.rate_hz);
  lg.rows = rows;
  auto alloc = [&](std::vector<std::vector<double>>& v) {
    v.assign(static_cast<std::size_t>(n), {});
    for (auto& x : v) x.reserve(rows);
  };
  alloc(lg.q_rad);
  alloc(lg.dq_rad_s);
  alloc(lg.effort);
  alloc(lg.ddq_rad_s2);
  if (o.log_temperature) alloc(lg.temp_C);
  lg.t_s.reserve(rows);
  lg.meta["rate_hz"] = std::to_string(o.rate_hz);
  const auto period = std::chrono::nanoseconds(static_cast<long long>(1e9 / o.rate_hz));
  const double dt = 1.0 / o.rate_hz;
  model::VecJ a(n), dq_prev = model::VecJ::Zero(n);
  std::array<bool, model::kMaxJoints> stuck_before{};
  for (std::size_t k = 0; k < rows + warm; ++k) {
    const double t = static_cast<double>(k) * dt;
    const model::PlantMeasurement meas = plant.measure();
    // Log this instant.
    bool stick_event = false;  // a joint stuck or broke free during the period that ended now
    for (int j = 0; j < n; ++j) {
      const auto ju = static_cast<std::size_t>(j);
      stick_event |= plant.state().stuck[ju] != stuck_before[ju];
      stuck_before[ju] = plant.state().stuck[ju];
    }
    if (k >= warm) {
    lg.t_s.push_back(t);
    for (int j = 0; j < n; ++j) {
      const auto ju = static_cast<std::size_t>(j);
      lg.q_rad[ju].push_back(meas.q_rad[j]);
      lg.dq_rad_s[ju].push_back(meas.dq_rad_s[j]);
      lg.effort[ju].push_back(meas.current_A[j]);
      // The plant's ddq (last substep), except at stick events (a joint stuck or broke free in
      // this period): there the plant zeroes the stuck joint's ddq although the coupled solve
      // of the other joints used another value, and the period's average dq change is the
      // consistent figure.
      lg.ddq_rad_s2[ju].push_back(k == 0 ? 0.0
                                  : (stick_event ? (meas.dq_rad_s[j] - dq_prev[j]) / dt
                                                 : plant.state().ddq_rad_s2[j]));
      if (o.log_temperature) lg.temp_C[ju].push_back(meas.temperature_C[j]);
    }
    }
    dq_prev = meas.dq_rad_s;
    // Computed torque on the config model + its friction feedforward, then step.
    ref(t + dt, qd, dqd, ddqd);
    for (int j = 0; j < n; ++j)
      a[j] = ddqd[j] + o.kp_per_s2 * (qd[j] - meas.q_rad[j]) + o.kd_per_s * (dqd[j] - meas.dq_rad_s[j]);
    model::inverse_dynamics(config, ws, meas.q_rad, meas.dq_rad_s, a);
    for (int j = 0; j < n; ++j) {
      model::EffectInput in;
      in.q_rad = meas.q_rad[j];
      in.dq_rad_s = dqd[j];
      in.temp_C = meas.temperature_C[j];
      const double tau = ws.tau[j] + config.friction(j).torque_Nm(in, {});
      plant.set_torque_command(j, tau);
    }
    plant.step(period);
  }
  return lg;
}

}  // namespace ff::testing

namespace ff::testing {
// Writes a log (for debugging a failing seed with the ffmodel binary).
inline void write_log(const log::Log& lg, const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) return;
  log::LogColumns cols;
  cols.joints = lg.joints;
  cols.effort_kind = lg.effort_kind;
  cols.ddq = lg.has_ddq();
  cols.temp = lg.has_temp();
  log::LogWriter w(f, cols, {{"rate_hz", "1000"}});
  std::vector<double> q(static_cast<std::size_t>(lg.joints)), dq(q), e(q), a(q), t(q);
  for (std::size_t r = 0; r < lg.rows; ++r) {
    for (int j = 0; j < lg.joints; ++j) {
      const auto ju = static_cast<std::size_t>(j);
      q[ju] = lg.q_rad[ju][r];
      dq[ju] = lg.dq_rad_s[ju][r];
      e[ju] = lg.effort[ju][r];
      if (cols.ddq) a[ju] = lg.ddq_rad_s2[ju][r];
      if (cols.temp) t[ju] = lg.temp_C[ju][r];
    }
    log::LogRow row;
    row.t_s = lg.t_s[r];
    row.q_rad = q;
    row.dq_rad_s = dq;
    row.effort = e;
    if (cols.ddq) row.ddq_rad_s2 = a;
    if (cols.temp) row.temp_C = t;
    w.write(row);
  }
  std::fclose(f);
}
}  // namespace ff::testing
