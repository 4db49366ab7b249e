#include "daemon/gravity_check.hpp"

#include "model/external_torque.hpp"

#include <cmath>
#include <limits>

namespace ff::daemon {

namespace {
// What friction and noise can hide (GC1).
double hidden_Nm(double fc_Nm, double delta, double floor_Nm) noexcept { return fc_Nm * (1.0 + delta) + floor_Nm; }
// The |G| from which a joint can tell (GC1): (1/2 - r) |G| > hidden.
double tell_level_Nm(double hidden, double relative_margin) noexcept {
  return relative_margin < 0.5 ? hidden / (0.5 - relative_margin) : std::numeric_limits<double>::infinity();
}
}  // namespace

// (GC1), gravity_check.hpp / docs/teaching.md section 5.
GravityVerdict judge_gravity_joint(double tau_meas_Nm, double tau_model_Nm, double fc_Nm, double delta,
                                   double floor_Nm, double relative_margin, double* band_Nm) noexcept {
  const double hidden = hidden_Nm(fc_Nm, delta, floor_Nm);
  const double g = std::abs(tau_model_Nm);
  const double band = hidden + relative_margin * g;
  if (band_Nm) *band_Nm = band;
  if (!(std::abs(tau_meas_Nm - tau_model_Nm) <= band)) return GravityVerdict::inconsistent;
  if (!(g > tell_level_Nm(hidden, relative_margin))) return GravityVerdict::cannot_tell;
  return GravityVerdict::consistent;
}

// (GC3), gravity_check.hpp: G = R cos(D - phi); |cos x| < rho = limit / R holds for x within
// asin(rho) of pi/2 + k pi, the k whose interval holds the probe pose (D = 0).
bool gravity_window(double q0_rad, double g0_Nm, double g90_Nm, double limit_Nm, double* lo_rad, double* hi_rad) noexcept {
  constexpr double kPi = 3.14159265358979323846;
  const double R = std::hypot(g0_Nm, g90_Nm);
  if (!(limit_Nm > std::abs(g0_Nm)) || !(R > limit_Nm)) return false;
  const double w = std::asin(limit_Nm / R);
  const double x0 = -std::atan2(g90_Nm, g0_Nm);
  const double u0 = x0 - (0.5 * kPi + kPi * std::round((x0 - 0.5 * kPi) / kPi));  // |u0| < w
  *lo_rad = q0_rad - w - u0;
  *hi_rad = q0_rad + w - u0;
  return true;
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

// fc (times fc_scale), delta and floor of (GC1) for joint j.
struct HiddenTerms {
  double fc_Nm, delta, floor_Nm;
};
HiddenTerms hidden_terms(const model::Model& m, int j, double temp_C, const GravityCheckSettings& s, double fc_scale) noexcept {
  const model::JointModel& jm = m.joint(j);
  // q only moves position-dependent friction effects; the check runs at rest, q is not needed.
  return {fc_scale * static_friction_Nm(m, j, 0.0, temp_C), m.compensation(j).friction_uncertainty,
          s.noise_floor_ratio * jm.kt_joint_Nm_per_A * jm.peak_current_A};
}
}  // namespace

GravityReport judge_gravity(const model::Model& m, const double* tau_meas_Nm, const double* tau_model_Nm,
                            const double* temp_C, const GravityCheckSettings& s, double fc_scale,
                            const bool* judged) noexcept {
  GravityReport worst;  // the inconsistent joint furthest outside its band
  GravityReport largest;  // otherwise the joint with the largest |G|
  double worst_excess = 0.0;
  bool every_cannot_tell = true;
  for (int j = 0; j < m.joints(); ++j) {
    const HiddenTerms h = hidden_terms(m, j, temp_C[j], s, fc_scale);
    double band = 0.0;
    GravityVerdict v =
        judge_gravity_joint(tau_meas_Nm[j], tau_model_Nm[j], h.fc_Nm, h.delta, h.floor_Nm, s.relative_margin, &band);
    if (judged && !judged[j]) v = GravityVerdict::cannot_tell;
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
    : model_(&m), s_(s), period_s_(static_cast<double>(period.count()) * 1e-9) {
  const auto cycles = [&](std::chrono::nanoseconds d) {
    const auto n = period.count() > 0 ? d.count() / period.count() : 0;
    return static_cast<int>(n < 1 ? 1 : n);
  };
  settle_cycles_ = cycles(s.settle);
  window_cycles_ = cycles(s.window);
  q_ = model::VecJ::Zero(m.joints());
  report_.verdict = GravityVerdict::pending;
  clear_windows();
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
  if (probe_ == ProbeState::running) {
    update_probe(holding, act, temp_C, ws);
    return;
  }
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

// ---- The probe (GC2) ----

bool GravityCheck::probe_needed() const noexcept {
  const GravityVerdict v = report_.verdict;
  return s_.probe_amplitude_rad > 0.0 && s_.probe_speed_rad_s > 0.0 && probe_ == ProbeState::idle &&
         (v == GravityVerdict::consistent || v == GravityVerdict::cannot_tell);
}

void GravityCheck::start_probe() noexcept {
  if (!probe_needed()) return;
  probe_ = ProbeState::running;
  probe_cycle_ = 0;
  up_sum_.fill(0.0);
  down_sum_.fill(0.0);
  probe_grav_.fill(0.0);
  probe_temp_.fill(0.0);
  up_n_.fill(0);
  down_n_.fill(0);
  probe_report_ = GravityReport{};
  probe_report_.verdict = GravityVerdict::probing;
  clear_windows();
}

void GravityCheck::forget_probe() noexcept {
  probe_ = ProbeState::idle;
  probe_report_ = GravityReport{};
  clear_windows();
}

void GravityCheck::clear_windows() noexcept {
  window_lo_.fill(-std::numeric_limits<double>::infinity());
  window_hi_.fill(std::numeric_limits<double>::infinity());
}

int GravityCheck::outside_window(const std::array<JointActual, kJ>& act) const noexcept {
  if (probe_ != ProbeState::done) return -1;
  for (int j = 0; j < model_->joints(); ++j) {
    const auto k = static_cast<std::size_t>(j);
    const double q = act[k].q_rad;
    if (std::isfinite(q) && (q < window_lo_[k] || q > window_hi_[k])) return j;
  }
  return -1;
}

// (GC3) for every joint the probe moved and found cannot tell, around the pose it ended in.
void GravityCheck::set_windows(const std::array<JointActual, kJ>& act, const double* meas, const double* grav,
                               const double* temp, const bool* judged, model::Workspace& ws) noexcept {
  constexpr double kQuarterTurn = 1.57079632679489661923;
  clear_windows();
  const int n = model_->joints();
  q_.resize(n);
  for (int j = 0; j < n; ++j) q_[j] = act[static_cast<std::size_t>(j)].q_rad;
  if (!q_.allFinite()) return;
  std::array<double, kJ> g0{};
  model::gravity_torque(*model_, ws, q_);
  for (int j = 0; j < n; ++j) g0[static_cast<std::size_t>(j)] = ws.tau[j];
  for (int j = 0; j < n; ++j) {
    const auto k = static_cast<std::size_t>(j);
    if (!judged[k]) continue;
    const HiddenTerms h = hidden_terms(*model_, j, temp[k], s_, s_.probe_asymmetry);
    if (judge_gravity_joint(meas[k], grav[k], h.fc_Nm, h.delta, h.floor_Nm, s_.relative_margin, nullptr) !=
        GravityVerdict::cannot_tell)
      continue;
    const double limit = s_.probe_window_margin * tell_level_Nm(hidden_Nm(h.fc_Nm, h.delta, h.floor_Nm), s_.relative_margin);
    if (!std::isfinite(limit)) continue;
    q_[j] += kQuarterTurn;
    model::gravity_torque(*model_, ws, q_);
    q_[j] -= kQuarterTurn;
    double lo = 0.0, hi = 0.0;
    if (gravity_window(q_[j], g0[k], ws.tau[j], limit, &lo, &hi)) {
      window_lo_[k] = lo;
      window_hi_[k] = hi;
    }
  }
}

void GravityCheck::new_enabling_session() noexcept {
  if (probe_ == ProbeState::done && probe_report_.verdict == GravityVerdict::inconsistent) forget_probe();
}

// Once probed, the probe's verdict stands (GC1 starting over after the motion, or in teach,
// does not hide it), unless GC1 finds the hold inconsistent again.
const GravityReport& GravityCheck::report() const noexcept {
  return probe_ != ProbeState::idle && report_.verdict != GravityVerdict::inconsistent ? probe_report_ : report_;
}

double GravityCheck::probe_time_s() const noexcept { return probe_cycle_ * period_s_; }

// The triangle: 0 -> A in A/v, A -> -A in 2A/v, -A -> 0 in A/v.
double GravityCheck::probe_offset_rad() const noexcept {
  if (probe_ != ProbeState::running) return 0.0;
  const double A = s_.probe_amplitude_rad, v = s_.probe_speed_rad_s, t = probe_time_s();
  const double t1 = A / v, t2 = 3.0 * A / v, t3 = 4.0 * A / v;
  if (t < t1) return v * t;
  if (t < t2) return A - v * (t - t1);
  if (t < t3) return -A + v * (t - t2);
  return 0.0;
}

double GravityCheck::probe_velocity_rad_s() const noexcept {
  if (probe_ != ProbeState::running) return 0.0;
  const double A = s_.probe_amplitude_rad, v = s_.probe_speed_rad_s, t = probe_time_s();
  if (t < A / v) return v;
  if (t < 3.0 * A / v) return -v;
  if (t < 4.0 * A / v) return v;
  return 0.0;
}

void GravityCheck::update_probe(bool holding, const std::array<JointActual, kJ>& act, const model::VecJ& temp_C,
                                model::Workspace& ws) noexcept {
  const int n = model_->joints();
  bool ok = holding, usable = true;
  for (int j = 0; j < n && ok; ++j) {
    const JointActual& a = act[static_cast<std::size_t>(j)];
    ok = a.enabled && !a.fault;
    usable = usable && a.fresh && std::isfinite(a.q_rad) && std::isfinite(a.dq_rad_s) && std::isfinite(a.current_A);
  }
  if (!ok) {  // left hold, a drive dropped out: the probe did not happen; GC1 starts over
    forget_probe();
    restart();
    return;
  }
  // A cycle without fresh, finite data (a late frame) is not a sample; the probe goes on.
  const double A = s_.probe_amplitude_rad, v = s_.probe_speed_rad_s, t = probe_time_s();
  const double t1 = A / v, t2 = 3.0 * A / v, t3 = 4.0 * A / v;
  const double settle = static_cast<double>(s_.probe_settle.count()) * 1e-9;
  const bool up_window = (t >= settle && t < t1) || (t >= t2 + settle && t < t3);
  const bool down_window = t >= t1 + settle && t < t2;
  if (usable && (up_window || down_window)) {
    q_.resize(n);
    for (int j = 0; j < n; ++j) q_[j] = act[static_cast<std::size_t>(j)].q_rad;
    model::gravity_torque(*model_, ws, q_);
    for (int j = 0; j < n; ++j) {
      const auto k = static_cast<std::size_t>(j);
      const double dq = act[k].dq_rad_s;
      const double e = model::motor_torque_from_current_Nm(*model_, j, act[k].current_A) - ws.tau[j];
      if (up_window && dq > 0.5 * v) {
        up_sum_[k] += e;
        ++up_n_[k];
      } else if (down_window && dq < -0.5 * v) {
        down_sum_[k] += e;
        ++down_n_[k];
      } else {
        continue;
      }
      probe_grav_[k] += ws.tau[j];
      probe_temp_[k] += temp_C[j];
    }
  }
  if (++probe_cycle_ * period_s_ < t3 + settle) return;  // and at rest at the start pose again
  // Enough sliding in each direction: a fifth of each window's length.
  const int min_n = static_cast<int>(0.2 * (t1 - settle) / period_s_) + 1;
  std::array<double, kJ> meas{}, grav{}, temp{};
  std::array<bool, kJ> judged{};
  for (int j = 0; j < n; ++j) {
    const auto k = static_cast<std::size_t>(j);
    judged[k] = up_n_[k] >= min_n && down_n_[k] >= min_n;
    const int both = up_n_[k] + down_n_[k];
    grav[k] = both > 0 ? probe_grav_[k] / both : 0.0;
    temp[k] = both > 0 ? probe_temp_[k] / both : temp_C[j];
    const double e = judged[k] ? 0.5 * (up_sum_[k] / up_n_[k] + down_sum_[k] / down_n_[k]) : 0.0;
    meas[k] = grav[k] + e;
  }
  probe_report_ = judge_gravity(*model_, meas.data(), grav.data(), temp.data(), s_, s_.probe_asymmetry, judged.data());
  probe_ = ProbeState::done;
  set_windows(act, meas.data(), grav.data(), temp.data(), judged.data(), ws);
}

}  // namespace ff::daemon
