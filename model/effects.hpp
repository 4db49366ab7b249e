// Friction and the other effects of the docs/design.md vocabulary, written once: the same
// objects serve the controller's model, the emulator's truth and the model lab.
//
// Sign convention: a friction-like effect's value is the torque the motor must supply to
// overcome it, tau_f of paper 000 eq. (1) (tau_m = tau_f + tau_e + tau_d), positive in the
// direction of motion; thesis 001 eq. (3.1) writes the same tau_friction on the load side.
// All values are joint-side Nm in q (pos) coordinates. Sensor effects (torque_constant,
// current_offset, torque_offset) do not produce a torque: they change how torque becomes the
// measured effort (see current_from_torque_A() and measured_torque_Nm()).
//
// Everything here is noexcept and allocation-free (fixed arrays); RT-safe unless noted.
#pragma once

#include "model/effect_catalog.hpp"
#include "model/robot_description.hpp"

#include <array>
#include <cmath>
#include <span>
#include <string>

namespace ff::model {

inline constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
inline constexpr int kMaxEffectParams = 8;
inline constexpr int kMaxEffectsPerJoint = 8;

// What an effect may depend on, for one joint at one instant.
struct EffectInput {
  double q_rad = 0.0;
  double dq_rad_s = 0.0;
  double ddq_rad_s2 = 0.0;
  double temp_C = 25.0;
  double load_Nm = 0.0;  // torque transmitted by the gear (rigid-body torque), for load_friction
};

struct Effect {
  EffectKind kind = EffectKind::viscous;
  std::array<double, kMaxEffectParams> p{};  // in effect_catalog order

  // Not RT: from a spec (names checked against the catalogue; defaults filled).
  // Returns false and sets *error on an unknown effect or parameter.
  static bool from_spec(const EffectSpec& spec, Effect* out, std::string* error);
  EffectSpec to_spec() const;
  double param(std::string_view name) const noexcept;  // NaN if the effect has no such parameter
};

// Torque of a stateless effect (hysteresis/lugre return their current state's torque).
double effect_torque_Nm(const Effect& e, const EffectInput& in, double state) noexcept;

// Stateful effects (hysteresis, lugre): advance the internal state over dt with the
// velocity held constant (exact exponential solution of thesis 001 eq. 3.7, so any dt is
// stable). Other effects leave the state alone.
double effect_advance_state(const Effect& e, const EffectInput& in, double state,
                            double dt_s) noexcept;

// The parameters an effect is linear in (for fixed values of the others) and its regressor
// row: effect torque = sum_k row[k] * p[index[k]] (sensor effects: see current_regressor).
struct LinearPart {
  int count = 0;
  std::array<int, kMaxEffectParams> index{};
};
LinearPart linear_part(EffectKind kind) noexcept;
// Writes linear_part(kind).count entries; `state` as for effect_torque_Nm.
void effect_regressor(const Effect& e, const EffectInput& in, double state,
                      std::span<double> row) noexcept;

// The friction of one joint: the eq. (9) temperature table plus extra effects.
class JointFriction {
 public:
  JointFriction() = default;
  // Not RT. kt converts the table's current unit to joint torque.
  static bool build(const FrictionTable& table, std::span<const EffectSpec> effects,
                    double kt_joint_Nm_per_A, JointFriction* out, std::string* error);

  // The eq. (9) set at temperature T (paper 000 Fig. 6: table look-up), in the table's units.
  FrictionSet table_at(double temp_C) const noexcept;

  // Friction decomposed the way the teaching law treats it (all Nm, q coordinates):
  struct Terms {
    double coulomb_Nm = 0.0;  // magnitude |fc| (table fc + coulomb effects), >= 0
    double viscous_Nm = 0.0;  // speed-dependent odd part: eq. (9) fv, fb, ft + viscous effects
    double other_Nm = 0.0;    // every other torque effect (Stribeck, ripple, hysteresis, ...)
  };
  // `states` holds one entry per effect (stateful effects only use theirs).
  Terms terms(const EffectInput& in, std::span<const double> states) const noexcept;
  // Total friction torque with sign(v) Coulomb (the physical model).
  double torque_Nm(const EffectInput& in, std::span<const double> states) const noexcept;

  // Measured current predicted from the joint torque the motor delivers, with the
  // sensor effects (torque_constant, current_offset) applied: I = tau / (Kt kt_ratio) + i0.
  double current_from_torque_A(double tau_motor_Nm) const noexcept;
  double kt_effective_Nm_per_A() const noexcept { return kt_Nm_per_A_ * kt_ratio_; }
  double current_offset_A() const noexcept { return i0_A_; }
  // Joint torque a torque sensor reads (torque logs) for the torque the motor delivers, with
  // the torque_offset sensor bias: tau_meas = tau + tau0 (docs/lab-effects.md, torque_offset).
  double measured_torque_Nm(double tau_motor_Nm) const noexcept { return tau_motor_Nm + tau0_Nm_; }
  double torque_offset_Nm() const noexcept { return tau0_Nm_; }

  void advance_states(const EffectInput& in, std::span<double> states, double dt_s) const noexcept;

  int effect_count() const noexcept { return effect_count_; }
  const Effect& effect(int i) const noexcept { return effects_[static_cast<size_t>(i)]; }
  bool has_effect(EffectKind k) const noexcept;
  // Not RT: add (or replace the parameters of) an effect.
  bool add_effect(const Effect& e, std::string* error);
  bool remove_effect(EffectKind k);
  const FrictionTable& table() const noexcept { return table_; }
  void set_table(const FrictionTable& t);
  double kt_Nm_per_A() const noexcept { return kt_Nm_per_A_; }

  // Table unit conversions (the only place they happen). A table in amperes is a measured
  // current (docs/lab-effects.md, torque_constant): its torque is that current times the
  // motor's actual torque constant, Kt x kt_ratio, so the current it predicts does not change
  // when kt_ratio does.
  double table_effort_to_Nm() const noexcept {
    return table_.effort_unit == EffortUnit::current_A ? kt_Nm_per_A_ * kt_ratio_ : 1.0;
  }
  // The eq. (9) table's torque alone (sign(v) Coulomb), Nm; part of terms().
  double table_torque_Nm(const EffectInput& in) const noexcept;
  double rad_s_to_table_velocity() const noexcept {
    return table_.velocity_unit == VelocityUnit::deg_s ? kRadToDeg : 1.0;
  }

 private:
  void refresh_sensor_params() noexcept;
  void table_terms(const EffectInput& in, double* coulomb_Nm, double* viscous_Nm) const noexcept;

  FrictionTable table_;  // configure time only; table_at() reads sets_ below
  std::array<FrictionSet, 8> sets_{};
  int set_count_ = 0;
  std::array<Effect, kMaxEffectsPerJoint> effects_{};
  int effect_count_ = 0;
  double kt_Nm_per_A_ = 1.0;
  double kt_ratio_ = 1.0;
  double i0_A_ = 0.0;
  double tau0_Nm_ = 0.0;
};

// Smooth sign used where a sign(v) would chatter: tanh(b v / 2) (paper 000 eq. 8:
// 2/(1+e^(-b|v|)) - 1 = tanh(b|v|/2)).
inline double sigmoid_sign(double v, double b) noexcept { return std::tanh(0.5 * b * v); }
inline double sign_of(double v) noexcept { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0); }

}  // namespace ff::model
