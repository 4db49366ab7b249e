#include "model/effect_catalog.hpp"

namespace ff::model {
namespace {

// Sign convention for every friction-like effect: the value is the torque the motor must
// supply to overcome it (tau_f of paper 000 eq. 1), positive in the direction of motion.
constexpr EffectParamInfo kCoulomb[] = {
    {"fc_Nm", 0.0, 5000.0, std::nullopt, "Coulomb friction torque"},
    {"b_s_per_rad", 0.0, 1e4, 0.0,
     "smoothing: fc [tanh(b (v + v0) / 2) - tanh(b v0 / 2)]; 0 = sign(v)"},
    {"v_offset_rad_s", -10.0, 10.0, 0.0, "velocity offset v0 of the smooth form (Panda, Gaz 2019)"},
};
constexpr EffectParamInfo kViscous[] = {
    {"fv_Nm_s_per_rad", 0.0, 1e4, std::nullopt, "viscous coefficient"},
};
constexpr EffectParamInfo kVelocityPoly[] = {
    {"fb_Nm_s2_per_rad2", -1e3, 1e3, 0.0, "second-order term of eq. (9), odd-symmetric: fb v|v|"},
    {"ft_Nm_s3_per_rad3", -1e3, 1e3, 0.0, "third-order term of eq. (9): ft v^3"},
};
constexpr EffectParamInfo kStribeck[] = {
    {"delta_fs_Nm", 0.0, 5000.0, std::nullopt, "breakaway torque minus Coulomb torque"},
    {"vs_rad_s", 1e-6, 100.0, std::nullopt, "Stribeck velocity"},
    {"exponent", 0.1, 10.0, 2.0, "Stribeck exponent delta: exp(-(|v|/vs)^delta)"},
};
constexpr EffectParamInfo kTemperatureViscous[] = {
    {"dfv_dT_Nm_s_per_rad_K", -100.0, 100.0, std::nullopt,
     "change of the viscous coefficient per kelvin"},
    {"reference_C", -50.0, 200.0, std::nullopt, "temperature at which the change is zero"},
};
constexpr EffectParamInfo kPositionRipple[] = {
    {"period_rad", 1e-6, 100.0, std::nullopt, "fundamental period in joint angle"},
    {"a1_Nm", -5000.0, 5000.0, 0.0, "sin amplitude of harmonic 1"},
    {"b1_Nm", -5000.0, 5000.0, 0.0, "cos amplitude of harmonic 1"},
    {"a2_Nm", -5000.0, 5000.0, 0.0, "sin amplitude of harmonic 2"},
    {"b2_Nm", -5000.0, 5000.0, 0.0, "cos amplitude of harmonic 2"},
    {"a3_Nm", -5000.0, 5000.0, 0.0, "sin amplitude of harmonic 3"},
    {"b3_Nm", -5000.0, 5000.0, 0.0, "cos amplitude of harmonic 3"},
};
constexpr EffectParamInfo kInertia[] = {
    {"j_kg_m2", -1000.0, 1000.0, std::nullopt, "inertia missing from the model (rotor, link error)"},
};
constexpr EffectParamInfo kPayload[] = {
    {"mass_kg", 0.0, 1000.0, std::nullopt, "unmodelled mass at the flange"},
    {"cx_m", -10.0, 10.0, 0.0, "centre of mass in the flange frame, x"},
    {"cy_m", -10.0, 10.0, 0.0, "centre of mass, y"},
    {"cz_m", -10.0, 10.0, 0.0, "centre of mass, z"},
};
constexpr EffectParamInfo kTorqueConstant[] = {
    {"kt_ratio", 1e-3, 1e3, std::nullopt, "true Kt / configured Kt"},
};
constexpr EffectParamInfo kCurrentOffset[] = {
    {"i0_A", -1000.0, 1000.0, std::nullopt, "current sensor bias"},
};
constexpr EffectParamInfo kTorqueOffset[] = {
    {"tau0_Nm", -5000.0, 5000.0, std::nullopt, "joint-torque sensor bias"},
};
constexpr EffectParamInfo kLoadFriction[] = {
    {"mu", 0.0, 10.0, std::nullopt, "extra friction per Nm of transmitted load torque"},
};
constexpr EffectParamInfo kHysteresis[] = {
    {"sigma_Nm_per_rad", 1e-6, 1e9, std::nullopt, "Dahl bristle stiffness (thesis 001 eq. 3.7)"},
    {"fc_Nm", 1e-9, 5000.0, std::nullopt, "Dahl saturation torque"},
};
constexpr EffectParamInfo kLugre[] = {
    {"sigma0_Nm_per_rad", 1e-6, 1e9, std::nullopt, "bristle stiffness"},
    {"sigma1_Nm_s_per_rad", 0.0, 1e6, 0.0, "bristle damping"},
    {"fc_Nm", 1e-9, 5000.0, std::nullopt, "Coulomb level"},
    {"fs_Nm", 1e-9, 5000.0, std::nullopt, "static level (>= fc)"},
    {"vs_rad_s", 1e-6, 100.0, std::nullopt, "Stribeck velocity"},
};

constexpr EffectInfo kCatalog[] = {
    {EffectKind::coulomb, "coulomb", EffectScope::joint, false, false, kCoulomb,
     "a constant torque opposes motion in either direction: Coulomb friction"},
    {EffectKind::viscous, "viscous", EffectScope::joint, true, false, kViscous,
     "friction grows in proportion to speed: viscous friction of the lubricant"},
    {EffectKind::velocity_poly, "velocity_poly", EffectScope::joint, true, false, kVelocityPoly,
     "friction bends away from a straight line at higher speed: the v^2 and v^3 terms of eq. (9)"},
    {EffectKind::stribeck, "stribeck", EffectScope::joint, false, false, kStribeck,
     "friction is higher at low speed than the Coulomb + viscous model allows: Stribeck effect"},
    {EffectKind::temperature_viscous, "temperature_viscous", EffectScope::joint, true, false,
     kTemperatureViscous,
     "the viscous slope changes with joint temperature: lubricant viscosity (paper 000 Fig. 6)"},
    {EffectKind::position_ripple, "position_ripple", EffectScope::joint, true, false,
     kPositionRipple,
     "the error repeats with joint angle: cogging or transmission error of the gear"},
    {EffectKind::inertia, "inertia", EffectScope::joint, true, false, kInertia,
     "the error follows acceleration: inertia missing from the model (rotor or link)"},
    {EffectKind::payload, "payload", EffectScope::arm, true, false, kPayload,
     "the error follows the gravity load of the flange: an unmodelled payload"},
    {EffectKind::torque_constant, "torque_constant", EffectScope::joint, false, false,
     kTorqueConstant,
     "the error is proportional to the whole predicted current: the torque constant Kt is off"},
    {EffectKind::current_offset, "current_offset", EffectScope::joint, true, false, kCurrentOffset,
     "the error is a constant current in every state: a current-sensor bias"},
    {EffectKind::torque_offset, "torque_offset", EffectScope::joint, true, false, kTorqueOffset,
     "the error is a constant torque in every state: a joint-torque sensor bias (torque logs)"},
    {EffectKind::load_friction, "load_friction", EffectScope::joint, true, false, kLoadFriction,
     "friction grows with the torque the gear transmits: load-dependent friction"},
    {EffectKind::hysteresis, "hysteresis", EffectScope::joint, false, false, kHysteresis,
     "friction lags behind after each reversal: pre-sliding hysteresis (Dahl)"},
    {EffectKind::lugre, "lugre", EffectScope::joint, false, true, kLugre,
     "LuGre friction: bristle dynamics with Stribeck steady state (plant truth only)"},
};

}  // namespace

std::span<const EffectInfo> effect_catalog() noexcept { return kCatalog; }

const EffectInfo* find_effect(std::string_view name) noexcept {
  for (const auto& e : kCatalog)
    if (e.name == name) return &e;
  return nullptr;
}

const EffectInfo& effect_info(EffectKind kind) noexcept {
  for (const auto& e : kCatalog)
    if (e.kind == kind) return e;
  return kCatalog[0];  // unreachable: every kind is in the table (tested)
}

}  // namespace ff::model
