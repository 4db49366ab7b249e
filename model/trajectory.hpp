// Motion generation, pure functions of time (no allocation when sampling):
//  - jerk-limited point-to-point moves for playback (quintic rest-to-rest profile, duration
//    chosen from the joint speed, acceleration and jerk limits, all joints synchronised);
//  - the identification experiments: paper 000 Fig. 4 (constant-velocity steps back and
//    forth over a range, several speeds), thesis 001 eq. 5.1 (growing-amplitude sine
//    q = q0 + (a0 + a t) sin(w t)) and eq. 5.2-5.3 (chirp q = q0 + a0 sin(w_t t),
//    w_t = w0 + B t);
//  - the sensing dither of a held joint.
// Every generator stays inside the limits it is given (tested).
#pragma once

#include "model/robot_model.hpp"

#include <vector>

namespace ff::model {

struct MotionSample {
  double q = 0.0, dq = 0.0, ddq = 0.0;
};

struct MotionLimits {
  double speed_rad_s = 1.0, accel_rad_s2 = 2.0, jerk_rad_s3 = 20.0;
};

// Quintic rest-to-rest from q0 to q1 over T (minimum-jerk shape): peak speed 1.875 D/T,
// peak acceleration 5.7735 D/T^2, peak jerk 60 D/T^3.
MotionSample quintic(double q0, double q1, double T, double t) noexcept;
// Shortest T for a quintic move of distance D inside the limits.
double quintic_duration(double distance, const MotionLimits& lim) noexcept;

// A sensing dither of a held joint (bench/bench_force.cpp "held, every joint dithered";
// docs/physics.md X8): the offset of joint j from its hold pose
//   d(t) = r(t) a (sin(w t + ph) - sin(ph)),  a = v / w,  w = 2 pi f,  ph = 0.9 j rad
// (the joints do not reverse together), r a smoothstep 3x^2 - 2x^3 over the first period
// (x = f t), so that d, its speed and its acceleration start at 0 and stay continuous. Speed
// amplitude v once ramped in (at most 1.5 v while ramping), |d| <= 2a. A joint moved this way
// slides instead of resting in static friction. v <= 0, f <= 0 or t <= 0: all zero.
MotionSample hold_dither(double speed_rad_s, double frequency_Hz, int joint, double t) noexcept;
// Its amplitude a = v / (2 pi f) (0 when off).
double hold_dither_amplitude_rad(double speed_rad_s, double frequency_Hz) noexcept;

// Synchronised multi-joint path through waypoints, rest at each waypoint.
class WaypointPath {
 public:
  // Not RT. limits per joint; `speed_scale` in (0, 1] slows everything down.
  WaypointPath(std::vector<VecJ> waypoints, const std::vector<MotionLimits>& limits, double speed_scale);
  double duration_s() const noexcept { return total_; }
  // RT-safe.
  void sample(double t, VecJ& q, VecJ& dq, VecJ& ddq) const noexcept;

 private:
  std::vector<VecJ> points_;
  std::vector<double> start_, seg_T_;
  double total_ = 0.0;
};

// Paper 000 Fig. 4: for each speed, lo -> hi at +v, then hi -> lo at -v, trapezoidal
// velocity with acceleration `accel`; starts and ends at rest at lo.
class ConstantVelocitySteps {
 public:
  ConstantVelocitySteps(double lo, double hi, std::vector<double> speeds_rad_s, double accel_rad_s2);
  double duration_s() const noexcept { return total_; }
  MotionSample sample(double t) const noexcept;

 private:
  struct Leg { double from, to, v, t0, T, ta; };
  std::vector<Leg> legs_;
  double total_ = 0.0;
  double accel_;
};

// Thesis 001 eq. 5.1: q = q0 + (a0 + a t) sin(w t), the amplitude clamped to a_max.
struct GrowingSine {
  double q0, a0, a, w, a_max;
  MotionSample sample(double t) const noexcept;
};

// Thesis 001 eq. 5.2-5.3: q = q0 + a0 sin(w_t t), w_t = w0 + B t.
struct Chirp {
  double q0, a0, w0, B;
  MotionSample sample(double t) const noexcept;
};

}  // namespace ff::model
