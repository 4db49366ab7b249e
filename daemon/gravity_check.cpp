#include "daemon/gravity_check.hpp"

#include "model/external_torque.hpp"

#include <cmath>

namespace ff::daemon {

// (GC1), gravity_check.hpp / docs/teaching.md section 5.
GravityVerdict judge_gravity_joint(double tau_meas_Nm, double tau_model_Nm, double fc_Nm, double delta,
                                   double floor_Nm, double relative_margin, double* band_Nm) noexcept {
  const double hidden_Nm = fc_Nm * (1.0 + delta) + floor_Nm;  // what friction and noise can hide
  const double g = std::abs(tau_model_Nm);
  const double band = hidden_Nm + relative_margin * g;
  if (band_Nm) *band_Nm = band;
  if (!(std::abs(tau_meas_Nm - tau_model_Nm) <= band)) return GravityVerdict::inconsistent;
  if ((0.5 - relative_margin) * g <= hidden_Nm) return GravityVerdict::cannot_tell;
  return GravityVerdict::consistent;
}

namespace {
// The model's static friction at rest: Coulomb plus whatever else acts at creeping speed
// (Stribeck, ripple), the torque a stationary joint can hold beyond G.
double static_friction_Nm(const model::Model& m, int j, double q_rad, double temp_C) noexcept {
  model::EffectInput in;
  in.q_rad = q_rad;
  in.dq_rad_s = 1e-4;
  in.temp_C = temp_C;
  const model::JointFriction::Terms t = m.friction(j).terms(in, {});
  return std::abs(t.coulomb_Nm) + std::abs(t.viscous_Nm + t.other_Nm);
}
}  // namespace

GravityReport judge_gravity(const model::Model& m, const double* tau_meas_Nm, const double* tau_model_Nm,
                            const double* temp_C, const GravityCheckSettings& s) noexcept {
  GravityReport worst;  // the inconsistent joint furthest outside its band
  GravityReport largest;  // otherwise the joint with the largest |G|
  double worst_excess = 0.0;
  bool every_cannot_tell = true;
  for (int j = 0; j < m.joints(); ++j) {
    const model::JointModel& jm = m.joint(j);
    const double floor = s.noise_floor_ratio * jm.kt_joint_Nm_per_A * jm.peak_current_A;
    // q only moves position-dependent friction effects; the check runs at rest, q is not needed.
    const double fc = static_friction_Nm(m, j, 0.0, temp_C[j]);
    double band = 0.0;
    const GravityVerdict v = judge_gravity_joint(tau_meas_Nm[j], tau_model_Nm[j], fc, m.compensation(j).friction_uncertainty,
                                                 floor, s.relative_margin, &band);
    const GravityReport r{v, j, tau_meas_Nm[j], tau_model_Nm[j], band};
    if (v == GravityVerdict::inconsistent) {
      const double excess = std::abs(tau_meas_Nm[j] - tau_model_Nm[j]) - band;
      if (worst.joint < 0 || !(excess <= worst_excess)) {
        worst = r;
        worst_excess = excess;
      }
    }
    if (v != GravityVerdict::cannot_tell) every_cannot_tell = false;
    if (largest.joint < 0 || std::abs(tau_model_Nm[j]) > std::abs(largest.tau_model_Nm)) largest = r;
  }
  if (worst.joint >= 0) return worst;
  largest.verdict = every_cannot_tell ? GravityVerdict::cannot_tell : GravityVerdict::consistent;
  return largest;
}

GravityCheck::GravityCheck(const model::Model& m, const GravityCheckSettings& s, std::chrono::nanoseconds period) noexcept
    : model_(&m), s_(s) {
  const auto cycles = [&](std::chrono::nanoseconds d) {
    const auto n = period.count() > 0 ? d.count() / period.count() : 0;
    return static_cast<int>(n < 1 ? 1 : n);
  };
  settle_cycles_ = cycles(s.settle);
  window_cycles_ = cycles(s.window);
  q_ = model::VecJ::Zero(m.joints());
  report_.verdict = GravityVerdict::pending;
}

void GravityCheck::restart() noexcept {
  still_ = count_ = 0;
  sum_meas_.fill(0.0);
  sum_model_.fill(0.0);
  sum_temp_.fill(0.0);
  report_ = GravityReport{};
  report_.verdict = GravityVerdict::pending;
}

void GravityCheck::update(bool holding, const std::array<JointActual, kJ>& act, const model::VecJ& temp_C,
                          model::Workspace& ws) noexcept {
  const int n = model_->joints();
  bool at_rest = holding;
  for (int j = 0; j < n && at_rest; ++j) {
    const JointActual& a = act[static_cast<std::size_t>(j)];
    at_rest = a.enabled && a.fresh && !a.fault && std::isfinite(a.q_rad) && std::isfinite(a.current_A) &&
              std::abs(a.dq_rad_s) <= s_.still_rad_s;  // false for a NaN dq
  }
  if (!at_rest) {
    if (still_ != 0 || report_.verdict != GravityVerdict::pending) restart();
    return;
  }
  if (++still_ <= settle_cycles_) return;
  if (still_ > settle_cycles_ + window_cycles_) still_ = settle_cycles_ + 1;  // no overflow in a long hold
  q_.resize(n);
  for (int j = 0; j < n; ++j) q_[j] = act[static_cast<std::size_t>(j)].q_rad;
  model::gravity_torque(*model_, ws, q_);
  for (int j = 0; j < n; ++j) {
    const auto k = static_cast<std::size_t>(j);
    sum_meas_[k] += model::motor_torque_from_current_Nm(*model_, j, act[k].current_A);
    sum_model_[k] += ws.tau[j];
    sum_temp_[k] += temp_C[j];
  }
  if (++count_ < window_cycles_) return;
  std::array<double, kJ> meas{}, grav{}, temp{};
  for (int j = 0; j < n; ++j) {
    const auto k = static_cast<std::size_t>(j);
    meas[k] = sum_meas_[k] / count_;
    grav[k] = sum_model_[k] / count_;
    temp[k] = sum_temp_[k] / count_;
  }
  report_ = judge_gravity(*model_, meas.data(), grav.data(), temp.data(), s_);
  count_ = 0;
  sum_meas_.fill(0.0);
  sum_model_.fill(0.0);
  sum_temp_.fill(0.0);
}

}  // namespace ff::daemon
