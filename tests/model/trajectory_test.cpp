// model/trajectory.hpp: limits respected, derivatives consistent, endpoints exact.
#include "model/trajectory.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace ff::model {
namespace {

// Numerical derivative checks on a sampled profile.
template <typename F>
void expect_consistent(F sample, double T, double tol) {
  const double h = 1e-5;
  for (double t = h; t < T - h; t += T / 997) {
    const MotionSample a = sample(t - h), b = sample(t + h), m = sample(t);
    EXPECT_NEAR((b.q - a.q) / (2 * h), m.dq, tol) << t;
    EXPECT_NEAR((b.dq - a.dq) / (2 * h), m.ddq, 50 * tol) << t;
  }
}

TEST(Trajectory, quintic_duration_respects_every_limit) {
  const MotionLimits lim{0.5, 1.0, 5.0};
  for (double D : {0.01, 0.3, 2.0}) {
    const double T = quintic_duration(D, lim);
    double vmax = 0, amax = 0, jmax = 0;
    MotionSample prev = quintic(0, D, T, 0);
    const double dt = T / 20000;
    for (double t = dt; t <= T; t += dt) {
      const MotionSample s = quintic(0, D, T, t);
      vmax = std::max(vmax, std::abs(s.dq));
      amax = std::max(amax, std::abs(s.ddq));
      jmax = std::max(jmax, std::abs(s.ddq - prev.ddq) / dt);
      prev = s;
    }
    EXPECT_LE(vmax, lim.speed_rad_s * (1 + 1e-6));
    EXPECT_LE(amax, lim.accel_rad_s2 * (1 + 1e-6));
    EXPECT_LE(jmax, lim.jerk_rad_s3 * (1 + 1e-3));
    // and one of them binds
    EXPECT_GT(std::max({vmax / lim.speed_rad_s, amax / lim.accel_rad_s2, jmax / lim.jerk_rad_s3}), 0.99);
    EXPECT_DOUBLE_EQ(quintic(0, D, T, T).q, D);
  }
  expect_consistent([](double t) { return quintic(0.2, 1.0, 2.0, t); }, 2.0, 1e-6);
}

TEST(Trajectory, waypoint_path_visits_every_point_and_scales_speed) {
  std::vector<VecJ> pts;
  VecJ a(2), b(2), c(2);
  a << 0, 0;
  b << 1, -0.5;
  c << 0.2, 0.3;
  pts = {a, b, c};
  const std::vector<MotionLimits> lim(2, MotionLimits{1.0, 2.0, 20.0});
  const WaypointPath full(pts, lim, 1.0), slow(pts, lim, 0.5);
  EXPECT_GT(slow.duration_s(), 1.9 * full.duration_s());
  VecJ q, dq, ddq;
  full.sample(0.0, q, dq, ddq);
  EXPECT_EQ(q, a);
  full.sample(full.duration_s() + 1.0, q, dq, ddq);
  EXPECT_EQ(q, c);
  EXPECT_EQ(dq.norm(), 0.0);
  double vmax = 0;
  for (double t = 0; t < slow.duration_s(); t += 0.001) {
    slow.sample(t, q, dq, ddq);
    vmax = std::max(vmax, dq.cwiseAbs().maxCoeff());
  }
  EXPECT_LE(vmax, 0.5 + 1e-9);
}

TEST(Trajectory, constant_velocity_steps_reach_each_speed_inside_the_range) {
  const ConstantVelocitySteps steps(-0.5, 0.5, {0.05, 0.2, 0.6}, 2.0);
  double qmin = 1e9, qmax = -1e9;
  int at_speed[3] = {0, 0, 0};
  for (double t = 0; t <= steps.duration_s(); t += 0.001) {
    const MotionSample s = steps.sample(t);
    qmin = std::min(qmin, s.q);
    qmax = std::max(qmax, s.q);
    for (int i = 0; i < 3; ++i)
      if (std::abs(std::abs(s.dq) - (i == 0 ? 0.05 : i == 1 ? 0.2 : 0.6)) < 1e-12) ++at_speed[i];
  }
  EXPECT_GE(qmin, -0.5 - 1e-12);
  EXPECT_LE(qmax, 0.5 + 1e-12);
  for (int n : at_speed) EXPECT_GT(n, 100);
  EXPECT_NEAR(steps.sample(steps.duration_s()).q, -0.5, 1e-12);
  expect_consistent([&](double t) { return steps.sample(t); }, steps.duration_s(), 1e-4);
}

TEST(Trajectory, growing_sine_and_chirp_match_the_thesis_equations) {
  const GrowingSine g{0.1, 0.05, 0.02, 2.0, 0.3};
  EXPECT_NEAR(g.sample(1.0).q, 0.1 + 0.07 * std::sin(2.0), 1e-12);
  EXPECT_NEAR(g.sample(100.0).q - 0.1, 0.3 * std::sin(200.0), 1e-12);  // clamped amplitude
  expect_consistent([&](double t) { return g.sample(t); }, 10.0, 1e-5);
  const Chirp c{0.0, 0.2, 1.0, 0.5};
  EXPECT_NEAR(c.sample(2.0).q, 0.2 * std::sin((1.0 + 0.5 * 2.0) * 2.0), 1e-12);
  expect_consistent([&](double t) { return c.sample(t); }, 5.0, 1e-5);
}

TEST(Trajectory, hold_dither_starts_at_rest_and_ramps_to_its_speed_amplitude) {
  const double v = 0.05, f = 8.0, a = v / (2 * 3.14159265358979323846 * f);
  const int joint = 1;  // phase 0.9 rad
  const MotionSample s0 = hold_dither(v, f, joint, 0.0);
  EXPECT_EQ(s0.q, 0.0);
  EXPECT_EQ(s0.dq, 0.0);
  EXPECT_EQ(s0.ddq, 0.0);
  expect_consistent([&](double t) { return hold_dither(v, f, joint, t); }, 2.0, 1e-5);
  double vmax_ramp = 0, vmax = 0, qmax = 0, qmin = 0;
  for (double t = 0; t < 3.0; t += 1e-4) {
    const MotionSample s = hold_dither(v, f, joint, t);
    double& peak = t < 1.0 / f ? vmax_ramp : vmax;
    peak = std::max(peak, std::abs(s.dq));
    qmax = std::max(qmax, s.q);
    qmin = std::min(qmin, s.q);
  }
  EXPECT_NEAR(vmax, v, 1e-6);  // the speed amplitude once ramped in
  EXPECT_LE(vmax_ramp, 1.5 * v);
  EXPECT_NEAR(qmax - qmin, 2 * a, 1e-6);  // a sine of amplitude a about -a sin(ph)
  EXPECT_LE(std::max(qmax, -qmin), 2 * a);
}

TEST(Trajectory, hold_dither_off_is_zero) {
  for (const auto& [v, f] : {std::pair{0.0, 8.0}, std::pair{0.05, 0.0}, std::pair{-1.0, 8.0}}) {
    const MotionSample s = hold_dither(v, f, 3, 0.7);
    EXPECT_EQ(s.q, 0.0);
    EXPECT_EQ(s.dq, 0.0);
    EXPECT_EQ(s.ddq, 0.0);
  }
}

}  // namespace
}  // namespace ff::model
