// The force-free teaching law (paper 000 section III): tau = G(q) + k tau_f(dq, T)
// (eq. 10-11) with the paper's static-friction treatment, position and velocity software
// limits, and what an industrial controller needs beyond the paper (TCP speed limit,
// active damping, torque saturation, command shaping).
//
// Per joint, in this order (all torques about q, Nm):
//  1. Coulomb term: sign(v) fc is replaced by
//       sigmoid: fc tanh(b|v|/2) sign(v)  (eq. 8 rewritten; zero at rest: joints 2, 3, 5), or
//       dither:  w fc sign(v) + (1 - w) a fc sin(2 pi t / T), w = min(|v| / v_d, 1)
//                (Fig. 9b "trigonometric function": joints 1, 4, 6, strong Stribeck effect).
//  2. Viscous part (fv, fb, ft of eq. 9 and viscous effects) faded linearly to zero between
//     r v_lim and v_lim (III.E); beyond v_lim active damping -D (|v| - v_lim) sign(v), since
//     withdrawing viscous compensation brakes small joints far too little.
//  3. Position zone (III.D, Fig. 10): moving towards a limit inside the zone, the friction
//     compensation (and dither) scales with distance / zone; at or beyond the limit a
//     reverse torque of fc pushes back (so the operator can drag the joint back easily).
//  4. TCP speed (ISO 10218-1 hand-guiding reduced speed, 250 mm/s default): between
//     r L and L the friction compensation of every joint is withdrawn linearly; beyond L a
//     damping force along the TCP velocity, mapped through J^T.
// k scales the friction model (Coulomb or its replacement, viscous part, other effects);
// it does not scale gravity, the dither (its own amplitude a fc), the limit torque or the
// damping.
// The smooth part (gravity + friction + limit + damping) is low-passed (first order,
// cutoff f) and rate-limited (|d tau/dt| <= R), as libfranka does; the dither is added
// after shaping (shaping would erase it), and so is a dither joint's Coulomb term (it takes
// over from the dither as the joint starts to slide and must not lag it); the sum is
// saturated at Kt * I_peak.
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
  VecJ limit_Nm;     // reverse torque at position limits
  VecJ damping_Nm;   // joint and TCP over-speed damping
  std::array<std::uint8_t, kMaxJoints> flags{};
  double tcp_speed_m_s = 0.0;
};

struct ShaperState {
  VecJ tau_Nm;
  bool primed = false;  // first call starts from the unshaped value: no jump on entry
};

void teach_torque(const Model& m, Workspace& ws, const TeachSettings& s, const TeachInput& in,
                  std::chrono::nanoseconds period, ShaperState& shaper, TeachOutput& out) noexcept;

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
