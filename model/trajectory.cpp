#include "model/trajectory.hpp"

#include <algorithm>
#include <cmath>

namespace ff::model {

MotionSample quintic(double q0, double q1, double T, double t) noexcept {
  const double D = q1 - q0;
  if (T <= 0.0 || t >= T) return {q1, 0.0, 0.0};
  if (t <= 0.0) return {q0, 0.0, 0.0};
  const double s = t / T, s2 = s * s, s3 = s2 * s;
  // s(t) = 10 s^3 - 15 s^4 + 6 s^5
  return {q0 + D * (10 * s3 - 15 * s3 * s + 6 * s3 * s2),
          D / T * (30 * s2 - 60 * s3 + 30 * s3 * s),
          D / (T * T) * (60 * s - 180 * s2 + 120 * s3)};
}

double quintic_duration(double distance, const MotionLimits& lim) noexcept {
  const double D = std::abs(distance);
  if (D == 0.0) return 0.0;
  return std::max({1.875 * D / lim.speed_rad_s, std::sqrt(5.7735026918962584 * D / lim.accel_rad_s2),
                   std::cbrt(60.0 * D / lim.jerk_rad_s3)});
}

WaypointPath::WaypointPath(std::vector<VecJ> waypoints, const std::vector<MotionLimits>& limits, double speed_scale)
    : points_(std::move(waypoints)) {
  const double k = std::clamp(speed_scale, 1e-3, 1.0);
  for (size_t i = 0; i + 1 < points_.size(); ++i) {
    double T = 0.0;
    for (int j = 0; j < points_[i].size(); ++j) {
      MotionLimits l = limits[static_cast<size_t>(j)];
      l.speed_rad_s *= k;
      l.accel_rad_s2 *= k * k;
      l.jerk_rad_s3 *= k * k * k;
      T = std::max(T, quintic_duration(points_[i + 1][j] - points_[i][j], l));
    }
    start_.push_back(total_);
    seg_T_.push_back(T);
    total_ += T;
  }
}

void WaypointPath::sample(double t, VecJ& q, VecJ& dq, VecJ& ddq) const noexcept {
  const int n = points_.empty() ? 0 : static_cast<int>(points_[0].size());
  q.resize(n);
  dq.resize(n);
  ddq.resize(n);
  if (points_.empty()) return;
  size_t seg = 0;
  while (seg + 1 < seg_T_.size() && t >= start_[seg] + seg_T_[seg]) ++seg;
  if (seg_T_.empty() || t >= total_) {
    q = points_.back();
    dq.setZero();
    ddq.setZero();
    return;
  }
  for (int j = 0; j < n; ++j) {
    const MotionSample s = quintic(points_[seg][j], points_[seg + 1][j], seg_T_[seg], t - start_[seg]);
    q[j] = s.q;
    dq[j] = s.dq;
    ddq[j] = s.ddq;
  }
}

ConstantVelocitySteps::ConstantVelocitySteps(double lo, double hi, std::vector<double> speeds, double accel)
    : accel_(accel) {
  const double D = hi - lo;
  for (double v : speeds) {
    v = std::abs(v);
    // Trapezoid: ta = v/a; a triangle when the range is too short for the speed.
    double ta = v / accel;
    if (accel * ta * ta > D) {
      ta = std::sqrt(D / accel);
      v = accel * ta;
    }
    const double T = D / v + ta;
    for (int dir : {+1, -1}) {
      legs_.push_back({dir > 0 ? lo : hi, dir > 0 ? hi : lo, dir * v, total_, T, ta});
      total_ += T;
    }
  }
}

MotionSample ConstantVelocitySteps::sample(double t) const noexcept {
  if (legs_.empty()) return {};
  if (t >= total_) return {legs_.back().to, 0.0, 0.0};
  size_t i = 0;
  while (i + 1 < legs_.size() && t >= legs_[i].t0 + legs_[i].T) ++i;
  const Leg& L = legs_[i];
  const double tau = std::max(t - L.t0, 0.0);
  const double a = L.v > 0 ? accel_ : -accel_;
  const double cruise_end = L.T - L.ta;
  if (tau < L.ta) return {L.from + 0.5 * a * tau * tau, a * tau, a};
  if (tau < cruise_end) return {L.from + 0.5 * a * L.ta * L.ta + L.v * (tau - L.ta), L.v, 0.0};
  const double r = L.T - tau;  // time left
  return {L.to - 0.5 * a * r * r, a * r, -a};
}

MotionSample GrowingSine::sample(double t) const noexcept {
  double amp = a0 + a * t, damp = a;
  if (amp > a_max) {
    amp = a_max;
    damp = 0.0;
  }
  const double s = std::sin(w * t), c = std::cos(w * t);
  return {q0 + amp * s, damp * s + amp * w * c, 2 * damp * w * c - amp * w * w * s};
}

MotionSample Chirp::sample(double t) const noexcept {
  // phase = w0 t + B t^2; instantaneous frequency w0 + 2 B t.
  const double ph = (w0 + B * t) * t, dph = w0 + 2 * B * t, ddph = 2 * B;
  const double s = std::sin(ph), c = std::cos(ph);
  return {q0 + a0 * s, a0 * c * dph, a0 * (c * ddph - s * dph * dph)};
}

namespace {
constexpr double kTwoPi = 6.283185307179586;
}  // namespace

double hold_dither_amplitude_rad(double speed_rad_s, double frequency_Hz) noexcept {
  return speed_rad_s > 0.0 && frequency_Hz > 0.0 ? speed_rad_s / (kTwoPi * frequency_Hz) : 0.0;
}

MotionSample hold_dither(double speed_rad_s, double frequency_Hz, int joint, double t) noexcept {
  if (!(speed_rad_s > 0.0) || !(frequency_Hz > 0.0) || !(t > 0.0)) return {};
  const double phase_rad = 0.9 * joint;
  const double w = kTwoPi * frequency_Hz, a = hold_dither_amplitude_rad(speed_rad_s, frequency_Hz), T = 1.0 / frequency_Hz;
  const bool ramping = t < T;
  const double x = ramping ? t / T : 1.0;
  const double r = x * x * (3.0 - 2.0 * x);
  const double dr = ramping ? 6.0 * x * (1.0 - x) / T : 0.0;
  const double ddr = ramping ? (6.0 - 12.0 * x) / (T * T) : 0.0;
  const double s = a * (std::sin(w * t + phase_rad) - std::sin(phase_rad));
  const double ds = a * w * std::cos(w * t + phase_rad);
  const double dds = -a * w * w * std::sin(w * t + phase_rad);
  return {r * s, dr * s + r * ds, ddr * s + 2.0 * dr * ds + r * dds};
}

}  // namespace ff::model
