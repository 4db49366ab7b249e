#include "model/external_torque.hpp"

#include "model/effects.hpp"
#include "model/rnea.hpp"

#include <algorithm>
#include <cmath>

namespace ff::model {

double motor_torque_from_current_Nm(const Model& m, int joint, double current_A) noexcept {
  const JointFriction& f = m.friction(joint);
  return (current_A - f.current_offset_A()) * f.kt_effective_Nm_per_A();
}

void model_friction_with_band(const Model& m, int joint, double q_rad, double dq_rad_s,
                              double temp_C, double* tau_f_Nm, double* band_Nm, double dq_ref_rad_s,
                              double load_Nm) noexcept {
  // The terms one way and the other at the joint's speed (at least creeping speed): the
  // effects' odd part g (Stribeck, load friction, ...: sign(v) g(|v|)) takes the smoothed sign
  // as the Coulomb term does, the even part e (position ripple, ...) is kept (header).
  const JointFriction& jf = m.friction(joint);
  const double s_meas = std::tanh(dq_rad_s / kEstimatorSignSpeed_rad_s);
  const bool has_ref = !std::isnan(dq_ref_rad_s);
  EffectInput in;
  in.q_rad = q_rad;
  in.temp_C = temp_C;
  in.load_Nm = load_Nm;
  in.dq_rad_s = std::max(std::abs(dq_rad_s), 1e-9);
  const JointFriction::Terms tp = jf.terms(in, {});
  in.dq_rad_s = -in.dq_rad_s;
  const JointFriction::Terms tn = jf.terms(in, {});
  const double other_even = 0.5 * (tp.other_Nm + tn.other_Nm);
  const double viscous = dq_rad_s >= 0.0 ? tp.viscous_Nm : tn.viscous_Nm;
  const double odd_creep = 0.5 * (tp.other_Nm - tn.other_Nm);  // g at the measured speed
  // The odd part's magnitude at the speed the sign comes from: the measured one while sliding,
  // the commanded one at rest (header, "sign").
  double other_odd = odd_creep;
  if (has_ref && std::abs(s_meas) < 1.0) {
    in.dq_rad_s = std::max(std::abs(dq_rad_s), (1.0 - std::abs(s_meas)) * std::abs(dq_ref_rad_s));
    if (in.dq_rad_s > std::abs(dq_rad_s)) {
      const double gp = jf.terms(in, {}).other_Nm;
      in.dq_rad_s = -in.dq_rad_s;
      other_odd = 0.5 * (gp - jf.terms(in, {}).other_Nm);
    }
  }
  const JointCompensation& jc = m.compensation(joint);
  // Where the measured speed gives no sign, the commanded one (header, "sign").
  const double s = has_ref ? s_meas + (1.0 - std::abs(s_meas)) * std::tanh(dq_ref_rad_s / kEstimatorSignSpeed_rad_s)
                           : s_meas;
  const double f = (tp.coulomb_Nm + other_odd) * s + viscous + other_even;
  const double delta = jc.friction_uncertainty;
  *tau_f_Nm = f;
  // The stiction term stays on the measured speed: a joint at rest may hold any torque within
  // its breakaway (Coulomb plus the odd effects at creeping speed), whatever the command.
  *band_Nm = delta * std::abs(f) + (1.0 - std::abs(s_meas)) * (1.0 + delta) * std::abs(tp.coulomb_Nm + odd_creep);
}

bool friction_uses_load(const Model& m) noexcept {
  for (int j = 0; j < m.joints(); ++j)
    if (m.friction(j).has_effect(EffectKind::load_friction)) return true;
  return false;
}

namespace {
double ref_speed(const ExternalTorqueInput& in, int j) noexcept {
  return in.dq_ref_rad_s.size() > j ? in.dq_ref_rad_s[j] : std::numeric_limits<double>::quiet_NaN();
}
}  // namespace

void coriolis_transpose_torque(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq,
                               VecJ& out) noexcept {
  const int n = m.joints();
  out.setZero(n);
  const double dq_max = dq.cwiseAbs().maxCoeff();
  if (dq_max == 0.0) return;  // C(q, 0) = 0
  // dM/dt dq by a central difference of M along dq (header: e = 1e-4 s / max(1, |dq|)).
  const double e = 1e-4 / std::max(1.0, dq_max);
  VecJ qs = q + e * dq;
  mass_matrix(m, ws, qs);
  out.noalias() = ws.M * dq;
  qs = q - e * dq;
  mass_matrix(m, ws, qs);
  out.noalias() -= ws.M * dq;
  out *= 1.0 / (2.0 * e);
  // Minus C dq from the RNEA.
  coriolis_torque(m, ws, q, dq);
  out -= ws.tau;
}

// ---------------------------------------------------------------------------------------
// (a) Quasi-static, thesis eq. 7.4-7.5.

QuasiStaticEstimator::QuasiStaticEstimator(const Model& m)
    : ws_(m), ref_Nm_(VecJ::Zero(m.joints())), load_Nm_(VecJ::Zero(m.joints())) {}

void QuasiStaticEstimator::clear_reference() noexcept {
  ref_Nm_.setZero();
  referenced_ = false;
  capture_ = false;
}

void QuasiStaticEstimator::update(const Model& m, const ExternalTorqueInput& in,
                                  ExternalTorqueEstimate& out) noexcept {
  const int n = m.joints();
  const bool load = friction_uses_load(m);
  if (load) {  // C dq + G, the lab's load torque
    coriolis_torque(m, ws_, in.q_rad, in.dq_rad_s);
    load_Nm_ = ws_.tau;
  }
  gravity_torque(m, ws_, in.q_rad);
  out.tau_ext_Nm.resize(n);
  out.band_Nm.resize(n);
  for (int j = 0; j < n; ++j) {
    double f = 0.0, band = 0.0;
    model_friction_with_band(m, j, in.q_rad[j], in.dq_rad_s[j], in.temp_C[j], &f, &band, ref_speed(in, j),
                             load ? load_Nm_[j] + ws_.tau[j] : 0.0);
    const double unexplained = in.tau_motor_Nm[j] - ws_.tau[j] - f;  // eq. 7.4, tau'_denso - tau_fric
    if (capture_) ref_Nm_[j] = unexplained;
    out.tau_ext_Nm[j] = -(unexplained - ref_Nm_[j]);
    out.band_Nm[j] = band;
  }
  if (capture_) {
    capture_ = false;
    referenced_ = true;
  }
}

// ---------------------------------------------------------------------------------------
// (b) Momentum observer, docs/physics.md eq. X1-X4.

MomentumObserver::MomentumObserver(const Model& m)
    : ws_(m), beta_prev_(VecJ::Zero(m.joints())), load_Nm_(VecJ::Zero(m.joints())) {
  for (Residual* r : {&est_, &det_}) r->gain_per_s = r->S = r->r = r->band = VecJ::Zero(m.joints());
  rebind(m);
}

void MomentumObserver::rebind(const Model& m) noexcept {
  for (int j = 0; j < m.joints(); ++j) {
    est_.gain_per_s[j] = m.compensation(j).observer_gain_per_s;
    det_.gain_per_s[j] = m.compensation(j).contact_observer_gain_per_s;
  }
  primed_ = false;
}

void MomentumObserver::Residual::start(const VecJ& p, const VecJ& band0) noexcept {
  S = p;  // S_0 = p(0), r_0 = 0
  r.setZero();
  band = band0;
}

void MomentumObserver::Residual::step(const VecJ& p, const VecJ& tau_motor, const VecJ& beta,
                                      const VecJ& beta_prev, const VecJ& band_now, double h) noexcept {
  for (int j = 0; j < p.size(); ++j) {
    // The motor torque as measured now, the model terms by the trapezoid (header, eq. X3).
    S[j] += h * (tau_motor[j] + 0.5 * (beta[j] + beta_prev[j]) + r[j]);
    const double Kd = (1.0 - std::exp(-gain_per_s[j] * h)) / h;  // exact 1/K lag at any h
    r[j] = Kd * (p[j] - S[j]);
    // The friction error reaches r through the same first-order lag (header: band).
    band[j] += Kd * h * (band_now[j] - band[j]);
  }
}

void MomentumObserver::update(const Model& m, const ExternalTorqueInput& in, std::chrono::nanoseconds period,
                              ExternalTorqueEstimate& out, ExternalTorqueEstimate* detection) noexcept {
  const int n = m.joints();
  out.tau_ext_Nm.resize(n);
  out.band_Nm.resize(n);
  // p = M(q) dq.
  mass_matrix(m, ws_, in.q_rad);
  VecJ p(n);
  p.noalias() = ws_.M * in.dq_rad_s;
  // beta = -f + C^T dq - G (the model terms; tau_m is added on its own below).
  VecJ beta(n);
  const bool load = friction_uses_load(m);
  if (load) {  // C dq (+ G below), the lab's load torque
    coriolis_torque(m, ws_, in.q_rad, in.dq_rad_s);
    load_Nm_ = ws_.tau;
  }
  coriolis_transpose_torque(m, ws_, in.q_rad, in.dq_rad_s, beta);
  gravity_torque(m, ws_, in.q_rad);
  beta -= ws_.tau;
  VecJ band_now(n);  // instantaneous; each residual lags it with its gain
  for (int j = 0; j < n; ++j) {
    double f = 0.0, band = 0.0;
    model_friction_with_band(m, j, in.q_rad[j], in.dq_rad_s[j], in.temp_C[j], &f, &band, ref_speed(in, j),
                             load ? load_Nm_[j] + ws_.tau[j] : 0.0);
    beta[j] -= f;
    band_now[j] = band;
  }
  const double h = std::chrono::duration<double>(period).count();
  if (!primed_) {
    est_.start(p, band_now);
    det_.start(p, band_now);
    primed_ = true;
  } else if (h > 0.0) {
    est_.step(p, in.tau_motor_Nm, beta, beta_prev_, band_now, h);
    det_.step(p, in.tau_motor_Nm, beta, beta_prev_, band_now, h);
  }
  beta_prev_ = beta;
  out.tau_ext_Nm = est_.r;
  out.band_Nm = est_.band;
  if (detection) {
    detection->tau_ext_Nm = det_.r;
    detection->band_Nm = det_.band;
  }
}

}  // namespace ff::model
