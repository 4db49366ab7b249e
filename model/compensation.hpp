// The force-free teaching law (paper 000 section III): tau = G(q) + k tau_f(dq, T)
// (eq. 10-11) with the paper's static-friction treatment, position and velocity software
// limits, and what an industrial controller needs beyond the paper: a guarantee that holds
// when the true friction differs from the model, breakaway assist on every joint, a
// virtual wall at the limits, TCP speed limit, torque saturation, command shaping.
// Derivation and measurement: docs/teaching.md.
//
// Notation per joint: f(v) = fc sign(v) + fvisc(v) + fother(v), the model's friction at
// the joint temperature (eq. 9 plus effects); delta = friction_uncertainty, eps =
// passivity_margin, c = (1 - eps)(1 - delta) (the guaranteed fraction); k_eff = min(k, c);
// M_jj the diagonal of M(q) (computed here, eq. 1-2); dt the cycle period.
//
// Per joint, in this order (all torques about q, Nm):
//  1. Coulomb term: sign(v) fc is replaced by
//       sigmoid: fc tanh(b|v|/2) sign(v)  (eq. 8 rewritten; zero at rest), or
//       dither:  w fc sign(v) + (1 - w) A sq(t / T), w = min(|v| / v_d, 1), sq a square
//                wave of period T, A = min(a, c) fc (Fig. 9b; breakaway assist at
//                rest: a push P breaks the joint free once P + A exceeds the true static
//                friction, so it helps in the push direction and never moves it alone).
//  2. Speed limit v_lim (III.E): the viscous and Coulomb parts are faded to zero between
//     r v_lim and v_lim (above v_lim the hand meets the whole friction); beyond r v_lim the damping
//     -D_over (|v| - r v_lim) sign(v), D_over = max(damping_Nm_s_per_rad, M_jj / tau_over)
//     (from r v_lim, not v_lim: the gain is capped, so braking must start early).
//  3. Release damping -b D_rel v: the least D_rel for which a joint released at v_lim
//     stops within release_stop_time with the true friction at its lower bound (the
//     residual friction it then feels is R = eps (1 - delta) fc; docs/teaching.md eq. T1),
//     engaged by b in [0, 1] only while the joint slows down by itself:
//     b = clamp((v_peak - |v|) / dv, 0, 1) clamp(v_peak / dv - 1, 0, 1) (none below a
//     peak of dv: the stick-slip of a breakaway; v_peak = |v| while the TCP or joint speed
//     limit acts: their slow-down is no release), v_peak the recent peak speed decaying to |v|
//     with kReleasePeakTau_s, dv = kReleaseSlowdown x v_lim. Dragged at a steady speed or
//     speeding up the joint feels no damping; released it slows (by R at least), b rises,
//     and the damping makes it slow faster. D_rel is sized for release_stop_time minus
//     the time R needs to take dv off (T1b).
//  4. Position zone (III.D, Fig. 10): moving towards a limit inside limit_zone, the
//     friction compensation (and dither) scales with distance / zone. Virtual wall: from
//     z_w before the soft limit, a spring-damper -K x - D_w v (x the penetration),
//     K = max(wall_force_ratio (1 + delta) fc, kWallPeakFraction Kt I_peak) / z_w,
//     D_w = wall_damping_ratio 2 sqrt(K M_jj): at the soft limit it pushes back with
//     wall_force_ratio x the largest true Coulomb torque, and never with less than
//     kWallPeakFraction of the peak torque (a file without friction table keeps its wall).
//     With wall_zone 0 the paper's reverse torque fc at and beyond the limit.
//  5. TCP speed (ISO 10218-1 hand-guiding reduced speed, 250 mm/s default): between
//     r L and L the friction compensation of every joint is withdrawn linearly; beyond L a
//     damping force along the TCP velocity, mapped through J^T.
// Discrete-time stability (one cycle of delay between measurement and torque): every
// velocity gain is capped, D_rel + D_over + D_w <= kDampingGainMax M_jj / dt, and the
// wall stiffness K <= kStiffnessGainMax M_jj / dt^2 (the wall then starts earlier,
// z_w = wall torque / K). An uncapped 50 Nm s/rad on a 0.0006 kg m^2 wrist joint is
// unstable at 1 kHz.
// k scales the friction model (Coulomb or its replacement, viscous part, other effects);
// it does not scale gravity, the dither (its own amplitude A), the limit torques or the
// damping.
// The smooth part (gravity + viscous + other + TCP damping) is low-passed (first order,
// cutoff f) and rate-limited (|d tau/dt| <= R), as libfranka does; the dither, a dither
// joint's Coulomb term (it takes over from the dither as the joint starts to slide), the
// joint damping and the wall are added after shaping (shaping would erase the dither and
// delay the brakes); the sum is saturated at Kt * I_peak.
//
// GUARANTEE (derivation: docs/teaching.md section 2; checked for random states, settings
// and uncertainty by tests/model/compensation_test.cpp, on the plant by
// tests/daemon/teach_quality_test.cpp).
// Assumptions, per joint:
//   (A1) the true friction is a sector of the model's: (1 - delta) s f(v) <= s f_true(v)
//        for v != 0 (s = sign(v)), and the true static friction is >= (1 - delta) fc;
//   (A2) the model's speed-dependent part dissipates: s f(v) >= fc (eq. 9 with fv >= 0 at
//        teach speeds; a position ripple must be smaller than its share of fv |v|);
//   (A3) gravity is exact (G(q) of the model is the arm's).
// Let u be the friction compensation (TeachOutput friction_Nm + dither_Nm; the wall, the
// damping and gravity are separate). For every state (q, v, T, t), every k in (0, 1] and
// every static method:
//   (G1) |u| <= c fc               when v = 0;
//   (G2) s u <= c s f(v)           when v != 0;          c = (1 - eps)(1 - delta) < 1.
// Consequences (outside the wall zone, no hand):
//   - a joint at rest stays at rest: |u| <= c fc < (1 - delta) fc <= its static friction;
//   - strictly passive: the power of friction, compensation and damping,
//     v (u - f_true(v)) - D v^2 <= -eps (1 - delta) |v| fc - D v^2 < 0, so the arm's kinetic
//     energy only falls (eq. 11 with tau_e = 0), whatever k the operator sets;
//   - released at v_lim a joint stops within release_stop_time (T1, diagonal inertia);
//   - the drag the operator feels in sliding, f_true - u, is at most (1 + delta - c) fc at
//     the upper bound of the friction: a fraction (1 + delta - c)/(1 + delta) of the true
//     Coulomb torque (0.279 with delta 0.15, eps 0.025) and 1 - c (0.171) at nominal.
//
// RT-safe: noexcept, no allocation. State (shaper) is passed in and out explicitly.
#pragma once

#include "model/robot_model.hpp"

#include <chrono>
#include <cstdint>

namespace ff::model {

// What an operator may change at run time (ffctl set); defaults from the model's config.
struct TeachSettings {
  double k = 0.9;
  double speed_limit_scale = 1.0;  // scales joint teach speed limits and the TCP limit, (0, 1]
  std::array<StaticFrictionMethod, kMaxJoints> static_friction{};

  static TeachSettings from_model(const Model& m) noexcept;
};

struct TeachInput {
  VecJ q_rad, dq_rad_s, temp_C;
  std::chrono::nanoseconds t{0};  // time since teaching started (dither phase)
};

// Output flags per joint.
enum TeachFlag : std::uint8_t {
  kInLimitZone = 1 << 0,
  kAtLimit = 1 << 1,
  kOverSpeed = 1 << 2,
  kTcpLimited = 1 << 3,
  kSaturated = 1 << 4,
};

struct TeachOutput {
  VecJ tau_Nm;       // the command
  VecJ gravity_Nm;   // G(q)
  VecJ friction_Nm;  // k-scaled friction compensation after limits (before shaping)
  VecJ dither_Nm;
  VecJ limit_Nm;     // virtual wall (or the reverse torque at the limit without a wall)
  VecJ damping_Nm;   // release, joint over-speed and TCP over-speed damping
  VecJ inertia_kg_m2;  // M_jj, the diagonal of M(q) the gains were scaled with
  std::array<std::uint8_t, kMaxJoints> flags{};
  double tcp_speed_m_s = 0.0;
};

struct ShaperState {
  VecJ tau_Nm;
  bool primed = false;  // first call starts from the unshaped value: no jump on entry
  // Release detector (rule 3): |v| peak that decays towards |v|; reset when TeachInput::t
  // goes back (a new teach session).
  VecJ v_peak_rad_s;
  std::chrono::nanoseconds t_last{-1};
};

void teach_torque(const Model& m, Workspace& ws, const TeachSettings& s, const TeachInput& in,
                  std::chrono::nanoseconds period, ShaperState& shaper, TeachOutput& out) noexcept;

// Discrete-time gain caps (one cycle of delay): damping <= kDampingGainMax M_jj / dt,
// wall stiffness <= kStiffnessGainMax M_jj / dt^2.
inline constexpr double kDampingGainMax = 0.25;
// Release detector: a slow-down of this fraction of v_lim from the recent peak engages the
// release damping fully; the peak decays towards |v| with this time constant.
inline constexpr double kReleaseSlowdown = 0.02;
inline constexpr double kReleasePeakTau_s = 0.2;
inline constexpr double kStiffnessGainMax = 0.1;
// Floor of the wall torque at the soft limit, as a fraction of the joint's peak torque
// (Kt x peak current, which every robot file has): without a friction table the wall's
// friction-scaled torque is zero. 0.08 lies below every joint's 3 (1 + delta) fc of the
// shipped industrial file (J4: 0.085), so it acts only where the friction model is small
// or absent; it holds a push one Coulomb torque above the true friction of the demo arm.
inline constexpr double kWallPeakFraction = 0.08;

// Fraction of the model's friction the law may compensate: c = (1 - eps)(1 - delta).
inline double guaranteed_fraction(double passivity_margin, double friction_uncertainty) noexcept {
  return (1.0 - passivity_margin) * (1.0 - friction_uncertainty);
}

// Release damping (docs/teaching.md eq. T1): the least D >= 0 with which a joint of inertia
// M released at v0 against a residual Coulomb torque R stops within T,
//   T(D) = (M / D) ln(1 + D v0 / R)  (M v0 / R at D = 0),
// capped at D_max. With R <= 0 "stopped" means below v0 / 100: D = M ln(100) / T.
double release_damping_Nm_s_per_rad(double M_kg_m2, double v0_rad_s, double R_Nm, double T_s,
                                     double D_max) noexcept;

// Joint temperature the friction table is read at: the measurement where the joint has
// a sensor (drive or external) and it is valid, else the configured fixed temperature.
double friction_temperature_C(const Model& m, int joint, double measured_C, bool measured_valid) noexcept;

// Scale in [0, 1]: 1 at or below `start`, falling linearly to 0 at `end`.
inline double fade_down(double x, double start, double end) noexcept {
  if (x <= start) return 1.0;
  if (x >= end) return 0.0;
  return (end - x) / (end - start);
}

}  // namespace ff::model
