#include "model/effects.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace ff::model {
namespace {

constexpr double kTwoPi = 6.28318530717958647692;

int param_index(const EffectInfo& info, std::string_view name) noexcept {
  for (size_t i = 0; i < info.params.size(); ++i)
    if (info.params[i].name == name) return static_cast<int>(i);
  return -1;
}

// Stribeck curve g(v) of the LuGre model: fc + (fs - fc) exp(-(v/vs)^2).
double lugre_g(const Effect& e, double v) noexcept {
  const double fc = e.p[2], fs = e.p[3], vs = e.p[4];
  const double r = v / vs;
  return fc + (fs - fc) * std::exp(-r * r);
}

// The three harmonics of position_ripple at angle q: sin x, cos x, sin 2x, cos 2x, sin 3x, cos 3x
// with x = 2 pi q / period. Harmonics 2 and 3 by the double- and triple-angle identities (a few
// ulp from sin(2x) etc.; one sin/cos pair per row instead of three).
void ripple_row(double q_rad, double period_rad, std::span<double, 6> h) noexcept {
  const double x = kTwoPi * q_rad / period_rad;
  const double s1 = std::sin(x), c1 = std::cos(x);
  const double s2 = 2.0 * s1 * c1, c2 = (c1 - s1) * (c1 + s1);
  h[0] = s1;
  h[1] = c1;
  h[2] = s2;
  h[3] = c2;
  h[4] = s2 * c1 + c2 * s1;
  h[5] = c2 * c1 - s2 * s1;
}

}  // namespace

bool Effect::from_spec(const EffectSpec& spec, Effect* out, std::string* error) {
  const EffectInfo* info = find_effect(spec.effect);
  if (info == nullptr) {
    if (error) *error = "unknown effect '" + spec.effect + "'";
    return false;
  }
  Effect e;
  e.kind = info->kind;
  for (const auto& [name, value] : spec.params) {
    const int i = param_index(*info, name);
    if (i < 0) {
      if (error) *error = "effect '" + spec.effect + "' has no parameter '" + name + "'";
      return false;
    }
  }
  for (size_t i = 0; i < info->params.size(); ++i) {
    const auto& pi = info->params[i];
    const auto it = spec.params.find(std::string(pi.name));
    if (it != spec.params.end()) {
      e.p[i] = it->second;
    } else if (pi.default_value) {
      e.p[i] = *pi.default_value;
    } else {
      if (error) *error = "effect '" + spec.effect + "' needs parameter '" + std::string(pi.name) + "'";
      return false;
    }
    if (!std::isfinite(e.p[i]) || e.p[i] < pi.min || e.p[i] > pi.max) {
      if (error) *error = "effect '" + spec.effect + "' parameter '" + std::string(pi.name) + "' out of range";
      return false;
    }
  }
  *out = e;
  return true;
}

EffectSpec Effect::to_spec() const {
  const EffectInfo& info = effect_info(kind);
  EffectSpec s;
  s.effect = std::string(info.name);
  for (size_t i = 0; i < info.params.size(); ++i) s.params[std::string(info.params[i].name)] = p[i];
  return s;
}

double Effect::param(std::string_view name) const noexcept {
  const int i = param_index(effect_info(kind), name);
  return i < 0 ? std::numeric_limits<double>::quiet_NaN() : p[static_cast<size_t>(i)];
}

double effect_torque_Nm(const Effect& e, const EffectInput& in, double state) noexcept {
  const double v = in.dq_rad_s;
  const auto& p = e.p;
  switch (e.kind) {
    case EffectKind::coulomb:
      // Smooth form with offset (Gaz et al. 2019, as phi1/2 [tanh(phi2 (v+phi3)/2) - tanh(phi2 phi3/2)]).
      if (p[1] > 0.0) return p[0] * (std::tanh(0.5 * p[1] * (v + p[2])) - std::tanh(0.5 * p[1] * p[2]));
      return p[0] * sign_of(v);
    case EffectKind::viscous: return p[0] * v;  // thesis 001 eq. (3.6), K_v term
    case EffectKind::velocity_poly: return p[0] * v * std::abs(v) + p[1] * v * v * v;  // eq. (9)
    case EffectKind::stribeck:
      return p[0] * sign_of(v) * std::exp(-std::pow(std::abs(v) / p[1], p[2]));
    case EffectKind::temperature_viscous: return p[0] * (in.temp_C - p[1]) * v;
    case EffectKind::position_ripple: {
      std::array<double, 6> h{};
      ripple_row(in.q_rad, p[0], h);
      double t = 0.0;
      for (size_t k = 0; k < 6; ++k) t += p[k + 1] * h[k];
      return t;
    }
    case EffectKind::inertia: return p[0] * in.ddq_rad_s2;
    case EffectKind::load_friction: return p[0] * std::abs(in.load_Nm) * sign_of(v);
    case EffectKind::hysteresis: return state;  // state is sigma z (thesis 001 eq. 3.8)
    case EffectKind::lugre: {
      const double z = state, s0 = p[0], s1 = p[1];
      const double dz = v - s0 * std::abs(v) * z / lugre_g(e, v);
      return s0 * z + s1 * dz;
    }
    case EffectKind::payload:
    case EffectKind::torque_constant:
    case EffectKind::current_offset:
    case EffectKind::torque_offset: return 0.0;
  }
  return 0.0;
}

double effect_advance_state(const Effect& e, const EffectInput& in, double state,
                            double dt_s) noexcept {
  const double v = in.dq_rad_s;
  if (v == 0.0) return state;
  switch (e.kind) {
    case EffectKind::hysteresis: {
      // Thesis 001 eq. (3.7) in terms of tau = sigma z: dtau/dt = sigma v - (sigma/fc)|v| tau.
      // For constant v: tau -> fc sign(v) with rate (sigma/fc)|v|.
      const double sigma = e.p[0], fc = e.p[1];
      const double target = fc * sign_of(v);
      return target + (state - target) * std::exp(-(sigma / fc) * std::abs(v) * dt_s);
    }
    case EffectKind::lugre: {
      // dz/dt = v - sigma0 |v| z / g(v): z -> g(v) sign(v) / sigma0 with rate sigma0 |v| / g(v).
      const double s0 = e.p[0], g = lugre_g(e, v);
      const double target = g * sign_of(v) / s0;
      return target + (state - target) * std::exp(-s0 * std::abs(v) / g * dt_s);
    }
    default: return state;
  }
}

LinearPart linear_part(EffectKind kind) noexcept {
  LinearPart lp;
  auto set = [&lp](std::initializer_list<int> idx) {
    for (int i : idx) lp.index[static_cast<size_t>(lp.count++)] = i;
  };
  switch (kind) {
    case EffectKind::coulomb: set({0}); break;
    case EffectKind::viscous: set({0}); break;
    case EffectKind::velocity_poly: set({0, 1}); break;
    case EffectKind::stribeck: set({0}); break;
    case EffectKind::temperature_viscous: set({0}); break;
    case EffectKind::position_ripple: set({1, 2, 3, 4, 5, 6}); break;
    case EffectKind::inertia: set({0}); break;
    case EffectKind::current_offset: set({0}); break;  // row in amperes
    case EffectKind::torque_offset: set({0}); break;   // row in the torque log's Nm
    case EffectKind::load_friction: set({0}); break;
    case EffectKind::payload:          // arm level: rnea.hpp payload_regressor()
    case EffectKind::torque_constant:  // multiplies the whole prediction
    case EffectKind::hysteresis:
    case EffectKind::lugre: break;
  }
  return lp;
}

void effect_regressor(const Effect& e, const EffectInput& in, double state,
                      std::span<double> row) noexcept {
  const LinearPart lp = linear_part(e.kind);
  if (row.size() < static_cast<size_t>(lp.count)) return;
  if (e.kind == EffectKind::current_offset || e.kind == EffectKind::torque_offset) {  // a constant of the sensor
    row[0] = 1.0;
    return;
  }
  if (e.kind == EffectKind::position_ripple) {  // the harmonics themselves
    ripple_row(in.q_rad, e.p[0], row.first<6>());
    return;
  }
  // Every linear effect here is a sum of (parameter x shape): evaluate with unit parameters.
  for (int k = 0; k < lp.count; ++k) {
    Effect unit = e;
    for (int j = 0; j < lp.count; ++j) unit.p[static_cast<size_t>(lp.index[static_cast<size_t>(j)])] = 0.0;
    unit.p[static_cast<size_t>(lp.index[static_cast<size_t>(k)])] = 1.0;
    row[static_cast<size_t>(k)] = effect_torque_Nm(unit, in, state);
  }
}

// ---------------------------------------------------------------------------------------
bool JointFriction::build(const FrictionTable& table, std::span<const EffectSpec> effects,
                          double kt_joint_Nm_per_A, JointFriction* out, std::string* error) {
  JointFriction f;
  f.kt_Nm_per_A_ = kt_joint_Nm_per_A;
  if (table.sets.size() > f.sets_.size()) {
    if (error) *error = "at most 8 friction sets per joint";
    return false;
  }
  f.set_table(table);
  for (const auto& spec : effects) {
    Effect e;
    if (!Effect::from_spec(spec, &e, error)) return false;
    if (effect_info(e.kind).scope != EffectScope::joint) {
      if (error) *error = "effect '" + spec.effect + "' is arm-level, not per joint";
      return false;
    }
    if (!f.add_effect(e, error)) return false;
  }
  *out = f;
  return true;
}

void JointFriction::set_table(const FrictionTable& t) {
  table_ = t;
  std::sort(table_.sets.begin(), table_.sets.end(),
            [](const FrictionSet& a, const FrictionSet& b) { return a.temperature_C < b.temperature_C; });
  set_count_ = static_cast<int>(std::min(table_.sets.size(), sets_.size()));
  for (int i = 0; i < set_count_; ++i) sets_[static_cast<size_t>(i)] = table_.sets[static_cast<size_t>(i)];
}

bool JointFriction::add_effect(const Effect& e, std::string* error) {
  for (int i = 0; i < effect_count_; ++i) {
    if (effects_[static_cast<size_t>(i)].kind == e.kind) {
      effects_[static_cast<size_t>(i)] = e;
      refresh_sensor_params();
      return true;
    }
  }
  if (effect_count_ >= kMaxEffectsPerJoint) {
    if (error) *error = "at most 8 effects per joint";
    return false;
  }
  effects_[static_cast<size_t>(effect_count_++)] = e;
  refresh_sensor_params();
  return true;
}

bool JointFriction::remove_effect(EffectKind k) {
  for (int i = 0; i < effect_count_; ++i) {
    if (effects_[static_cast<size_t>(i)].kind == k) {
      for (int j = i + 1; j < effect_count_; ++j) effects_[static_cast<size_t>(j - 1)] = effects_[static_cast<size_t>(j)];
      --effect_count_;
      refresh_sensor_params();
      return true;
    }
  }
  return false;
}

bool JointFriction::has_effect(EffectKind k) const noexcept {
  for (int i = 0; i < effect_count_; ++i)
    if (effects_[static_cast<size_t>(i)].kind == k) return true;
  return false;
}

void JointFriction::refresh_sensor_params() noexcept {
  kt_ratio_ = 1.0;
  i0_A_ = 0.0;
  tau0_Nm_ = 0.0;
  for (int i = 0; i < effect_count_; ++i) {
    const Effect& e = effects_[static_cast<size_t>(i)];
    if (e.kind == EffectKind::torque_constant) kt_ratio_ = e.p[0];
    if (e.kind == EffectKind::current_offset) i0_A_ = e.p[0];
    if (e.kind == EffectKind::torque_offset) tau0_Nm_ = e.p[0];
  }
}

FrictionSet JointFriction::table_at(double temp_C) const noexcept {
  if (set_count_ == 0) return FrictionSet{temp_C, 0, 0, 0, 0};
  const auto& s = sets_;
  if (set_count_ == 1 || temp_C <= s[0].temperature_C) return s[0];
  const auto last = static_cast<size_t>(set_count_ - 1);
  if (temp_C >= s[last].temperature_C) return s[last];
  size_t hi = 1;
  while (s[hi].temperature_C < temp_C) ++hi;
  const FrictionSet& a = s[hi - 1];
  const FrictionSet& b = s[hi];
  const double u = (temp_C - a.temperature_C) / (b.temperature_C - a.temperature_C);
  if (table_.interpolation == TableInterpolation::nearest) return u < 0.5 ? a : b;
  auto lerp = [u](double x, double y) { return x + u * (y - x); };
  return FrictionSet{temp_C, lerp(a.fc, b.fc), lerp(a.fv, b.fv), lerp(a.fb, b.fb), lerp(a.ft, b.ft)};
}

void JointFriction::table_terms(const EffectInput& in, double* coulomb_Nm, double* viscous_Nm) const noexcept {
  // Paper 000 eq. (9), odd-symmetric, in table units (Table IV: A over deg/s).
  const FrictionSet fs = table_at(in.temp_C);
  const double scale = table_effort_to_Nm();
  const double vt = in.dq_rad_s * rad_s_to_table_velocity();
  const double a = std::abs(vt);
  *coulomb_Nm = std::abs(fs.fc) * scale;
  *viscous_Nm = sign_of(vt) * (fs.fv * a + fs.fb * a * a + fs.ft * a * a * a) * scale;
}

double JointFriction::table_torque_Nm(const EffectInput& in) const noexcept {
  double c = 0.0, v = 0.0;
  table_terms(in, &c, &v);
  return c * sign_of(in.dq_rad_s) + v;
}

JointFriction::Terms JointFriction::terms(const EffectInput& in,
                                          std::span<const double> states) const noexcept {
  Terms t;
  table_terms(in, &t.coulomb_Nm, &t.viscous_Nm);
  for (int i = 0; i < effect_count_; ++i) {
    const Effect& e = effects_[static_cast<size_t>(i)];
    const double state = static_cast<size_t>(i) < states.size() ? states[static_cast<size_t>(i)] : 0.0;
    switch (e.kind) {
      case EffectKind::coulomb:
        if (e.p[1] > 0.0) t.other_Nm += effect_torque_Nm(e, in, state);  // smooth, exact form
        else t.coulomb_Nm += e.p[0];
        break;
      case EffectKind::viscous:
      case EffectKind::velocity_poly:
      case EffectKind::temperature_viscous: t.viscous_Nm += effect_torque_Nm(e, in, state); break;
      default: t.other_Nm += effect_torque_Nm(e, in, state); break;
    }
  }
  return t;
}

double JointFriction::torque_Nm(const EffectInput& in, std::span<const double> states) const noexcept {
  const Terms t = terms(in, states);
  return t.coulomb_Nm * sign_of(in.dq_rad_s) + t.viscous_Nm + t.other_Nm;
}

double JointFriction::current_from_torque_A(double tau_motor_Nm) const noexcept {
  return tau_motor_Nm / (kt_Nm_per_A_ * kt_ratio_) + i0_A_;
}

void JointFriction::advance_states(const EffectInput& in, std::span<double> states,
                                   double dt_s) const noexcept {
  for (int i = 0; i < effect_count_ && static_cast<size_t>(i) < states.size(); ++i)
    states[static_cast<size_t>(i)] = effect_advance_state(effects_[static_cast<size_t>(i)], in, states[static_cast<size_t>(i)], dt_s);
}

}  // namespace ff::model
