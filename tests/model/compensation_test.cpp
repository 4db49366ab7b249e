// model/compensation.hpp: hand-computed values at the edges of every rule.
#include "model/compensation.hpp"

#include "model/rnea.hpp"
#include "random_robot.hpp"

#include <gtest/gtest.h>

#include <random>

namespace ff::model {
namespace {

using namespace std::chrono_literals;

// One vertical-axis joint (gravity-free) with Coulomb 1 A, viscous 0.01 A/(deg/s), Kt 10.
struct OneJoint {
  RobotDescription d;
  OneJoint(StaticFrictionMethod method) {
    d = testing::random_robot(3, 1);
    auto& j = d.joints[0];
    j.alpha_rad = 0.0;  // axis along gravity: G = 0
    j.pos_min_rad = -1.0;
    j.pos_max_rad = 1.0;
    j.kt_joint_Nm_per_A = 10.0;
    j.peak_current_A = 100.0;
    j.friction.sets = {{40.0, 1.0, 0.01, 0.0, 0.0}};
    j.compensation.static_friction = method;
    j.compensation.sigmoid_b_s_per_rad = 20.0;
    j.compensation.dither_amplitude_ratio = 1.2;
    j.compensation.dither_period_s = 0.02;
    j.compensation.dither_speed_threshold_rad_s = 0.05;
    j.compensation.limit_zone_rad = 0.2;
    j.compensation.teach_speed_limit_rad_s = 1.0;
    j.compensation.damping_Nm_s_per_rad = 30.0;
    // The paper's law (no uncertainty, no margin, no release damping, no wall) unless a
    // test sets them: the robust law's special case delta = eps = 0.
    j.compensation.friction_uncertainty = 0.0;
    j.compensation.wall_zone_rad = 0.0;
    d.compensation.passivity_margin = 0.0;
    d.compensation.release_stop_time_s = 0.0;
    d.compensation.overspeed_time_constant_s = 1e9;  // the configured damping alone
    d.compensation.k = 0.9;
    d.compensation.velocity_fade_start_ratio = 0.8;
    d.compensation.tcp_speed_limit_m_s = 100.0;  // out of the way unless a test sets it
    d.compensation.lowpass_cutoff_Hz = 1e9;      // no shaping unless a test sets it
    d.compensation.torque_rate_limit_Nm_s = 1e12;
  }
  TeachOutput run(double q, double v, std::chrono::nanoseconds t = 0ns) const {
    const Model m = testing::build_or_die(d);
    Workspace ws(m);
    TeachInput in;
    in.q_rad = VecJ::Constant(1, q);
    in.dq_rad_s = VecJ::Constant(1, v);
    in.temp_C = VecJ::Constant(1, 40.0);
    in.t = t;
    ShaperState sh;
    TeachOutput out;
    teach_torque(m, ws, TeachSettings::from_model(m), in, 1ms, sh, out);
    return out;
  }
};

constexpr double kDeg = 3.14159265358979323846 / 180.0;
// Table model in Nm at v [rad/s] (v > 0): Kt (fc + fv v_deg).
double viscous_Nm(double v) { return 10.0 * 0.01 * v / kDeg; }

TEST(TeachLaw, sigmoid_is_zero_at_rest_and_k_scaled_tanh_when_moving) {
  OneJoint j(StaticFrictionMethod::sigmoid);
  EXPECT_EQ(j.run(0.0, 0.0).tau_Nm[0], 0.0);
  const double v = 0.05;
  EXPECT_NEAR(j.run(0.0, v).tau_Nm[0], 0.9 * (10.0 * std::tanh(20.0 * v / 2) + viscous_Nm(v)), 1e-9);
  EXPECT_NEAR(j.run(0.0, -v).tau_Nm[0], -0.9 * (10.0 * std::tanh(20.0 * v / 2) + viscous_Nm(v)), 1e-9);
}

TEST(TeachLaw, k_scales_friction_linearly) {
  OneJoint j(StaticFrictionMethod::sigmoid);
  const double full = j.run(0.0, 0.3).friction_Nm[0];
  j.d.compensation.k = 0.45;
  EXPECT_NEAR(j.run(0.0, 0.3).friction_Nm[0], full / 2, 1e-12);
}

TEST(TeachLaw, dither_alternates_at_rest_with_its_own_amplitude_and_fades_with_speed) {
  OneJoint j(StaticFrictionMethod::dither);
  // The guarantee (G1) caps the amplitude at c fc (c = 1 here: delta = eps = 0).
  EXPECT_NEAR(j.run(0.0, 0.0, 5ms).dither_Nm[0], 10.0, 1e-9);
  j.d.joints[0].compensation.dither_amplitude_ratio = 0.8;
  // Quarter period: sin = 1 -> 0.8 fc = 8 Nm (not scaled by k).
  EXPECT_NEAR(j.run(0.0, 0.0, 5ms).dither_Nm[0], 8.0, 1e-9);
  EXPECT_NEAR(j.run(0.0, 0.0, 15ms).dither_Nm[0], -8.0, 1e-9);
  // Half the threshold speed: half dither, half Coulomb.
  const TeachOutput half = j.run(0.0, 0.025, 5ms);
  EXPECT_NEAR(half.dither_Nm[0], 4.0, 1e-9);
  EXPECT_NEAR(half.friction_Nm[0], 0.9 * (0.5 * 10.0 + viscous_Nm(0.025)), 1e-9);
  // At the threshold: no dither, full sign(v) fc.
  const TeachOutput full = j.run(0.0, 0.05, 5ms);
  EXPECT_NEAR(full.dither_Nm[0], 0.0, 1e-12);
  EXPECT_NEAR(full.friction_Nm[0], 0.9 * (10.0 + viscous_Nm(0.05)), 1e-9);
}

TEST(TeachLaw, friction_withdrawn_towards_a_limit_but_not_away_from_it) {
  OneJoint j(StaticFrictionMethod::sign);
  const double v = 0.1, f = 0.9 * (10.0 + viscous_Nm(v));
  EXPECT_NEAR(j.run(0.8, v).friction_Nm[0], f, 1e-9);  // zone edge: full
  EXPECT_NEAR(j.run(0.9, v).friction_Nm[0], 0.5 * f, 1e-9);  // mid-zone towards the limit
  EXPECT_TRUE(j.run(0.9, v).flags[0] & kInLimitZone);
  EXPECT_NEAR(j.run(0.9, -v).friction_Nm[0], -f, 1e-9);  // moving away: full
  EXPECT_NEAR(j.run(-0.9, -v).friction_Nm[0], -0.5 * f, 1e-9);  // same at the lower limit
  EXPECT_EQ(j.run(0.95, 0.0).limit_Nm[0], 0.0);
}

TEST(TeachLaw, reverse_coulomb_torque_at_and_beyond_the_limit) {
  OneJoint j(StaticFrictionMethod::sign);
  const TeachOutput at = j.run(1.0, 0.1);
  EXPECT_EQ(at.friction_Nm[0], 0.0);
  EXPECT_NEAR(at.limit_Nm[0], -10.0, 1e-12);
  EXPECT_TRUE(at.flags[0] & kAtLimit);
  EXPECT_NEAR(j.run(-1.05, 0.0).limit_Nm[0], 10.0, 1e-12);
  // Dragging back out of the limit keeps full compensation plus the reverse torque.
  EXPECT_NEAR(j.run(1.02, -0.1).tau_Nm[0], -0.9 * (10.0 + viscous_Nm(0.1)) - 10.0, 1e-9);
}

TEST(TeachLaw, friction_compensation_fades_out_near_the_speed_limit_then_damping_acts) {
  OneJoint j(StaticFrictionMethod::sign);
  EXPECT_NEAR(j.run(0.0, 0.8).friction_Nm[0], 0.9 * (10.0 + viscous_Nm(0.8)), 1e-9);
  // Viscous and Coulomb parts fade together from r v_lim = 0.8 to v_lim = 1: above the
  // limit the hand meets the whole friction.
  EXPECT_NEAR(j.run(0.0, 0.9).friction_Nm[0], 0.9 * 0.5 * (10.0 + viscous_Nm(0.9)), 1e-9);
  EXPECT_NEAR(j.run(0.0, 1.0).friction_Nm[0], 0.0, 1e-12);
  EXPECT_NEAR(j.run(0.0, 1.2).friction_Nm[0], 0.0, 1e-12);
  // The damping brakes from the fade's start r v_lim = 0.8 (the gain is capped, so it
  // must start before v_lim); kOverSpeed only beyond v_lim.
  // 30 Nm s/rad configured, at most kDampingGainMax M_jj / dt (discrete-time cap).
  const double D = std::min(30.0, kDampingGainMax * j.run(0.0, 0.0).inertia_kg_m2[0] / 1e-3);
  EXPECT_NEAR(j.run(0.0, 0.9).damping_Nm[0], -D * 0.1, 1e-9);
  EXPECT_FALSE(j.run(0.0, 0.9).flags[0] & kOverSpeed);
  const TeachOutput over = j.run(0.0, 1.2);
  EXPECT_NEAR(over.damping_Nm[0], -D * 0.4, 1e-9);
  EXPECT_TRUE(over.flags[0] & kOverSpeed);
  EXPECT_NEAR(j.run(0.0, -1.2).damping_Nm[0], D * 0.4, 1e-9);
}

TEST(TeachLaw, tcp_speed_limit_withdraws_friction_then_damps_along_the_tcp_velocity) {
  OneJoint j(StaticFrictionMethod::sign);
  const double v = 0.5;
  const TeachOutput free_run = j.run(0.0, v);
  // Set the limit just below the actual TCP speed: compensation gone, damping opposes.
  j.d.compensation.tcp_speed_limit_m_s = free_run.tcp_speed_m_s * 0.9;
  j.d.compensation.tcp_damping_N_s_per_m = 100.0;
  const TeachOutput limited = j.run(0.0, v);
  EXPECT_EQ(limited.friction_Nm[0], 0.0);
  EXPECT_TRUE(limited.flags[0] & kTcpLimited);
  EXPECT_LT(limited.damping_Nm[0], 0.0);
  // Power of the damping force: -c (s - L) s = tau_damp * v.
  const double s = free_run.tcp_speed_m_s;
  EXPECT_NEAR(limited.damping_Nm[0] * v, -100.0 * (s - 0.9 * s) * s, 1e-9);
}

TEST(TeachLaw, saturates_at_kt_times_peak_current) {
  OneJoint j(StaticFrictionMethod::sign);
  j.d.joints[0].peak_current_A = 0.5;  // 5 Nm
  const TeachOutput out = j.run(0.0, 0.3);
  EXPECT_NEAR(out.tau_Nm[0], 5.0, 1e-12);
  EXPECT_TRUE(out.flags[0] & kSaturated);
}

TEST(TeachLaw, shaping_starts_without_a_jump_then_filters_and_rate_limits) {
  OneJoint j(StaticFrictionMethod::sign);
  j.d.compensation.lowpass_cutoff_Hz = 100.0;
  j.d.compensation.torque_rate_limit_Nm_s = 1000.0;  // 1 Nm per 1 ms cycle
  const Model m = testing::build_or_die(j.d);
  Workspace ws(m);
  TeachInput in;
  in.q_rad = VecJ::Zero(1);
  in.dq_rad_s = VecJ::Constant(1, 0.1);
  in.temp_C = VecJ::Constant(1, 40.0);
  ShaperState sh;
  TeachOutput out;
  const TeachSettings s = TeachSettings::from_model(m);
  teach_torque(m, ws, s, in, 1ms, sh, out);
  const double first = out.tau_Nm[0];
  EXPECT_NEAR(first, 0.9 * (10.0 + viscous_Nm(0.1)), 1e-9);  // primed: no filtering on entry
  in.dq_rad_s[0] = -0.1;  // a step of about -2 x 9.5 Nm
  teach_torque(m, ws, s, in, 1ms, sh, out);
  const double alpha = 1.0 - std::exp(-2 * M_PI * 100.0 * 1e-3);
  const double target = -first;
  EXPECT_NEAR(out.tau_Nm[0], first + std::max(alpha * (target - first), -1.0), 1e-9);
  EXPECT_NEAR(out.tau_Nm[0], first - 1.0, 1e-9);  // the rate limit binds here
}

TEST(TeachLaw, a_dither_joints_coulomb_term_is_not_rate_limited) {
  OneJoint j(StaticFrictionMethod::dither);
  j.d.compensation.lowpass_cutoff_Hz = 100.0;
  j.d.compensation.torque_rate_limit_Nm_s = 1000.0;  // 1 Nm per cycle
  const Model m = testing::build_or_die(j.d);
  Workspace ws(m);
  TeachInput in;
  in.q_rad = VecJ::Zero(1);
  in.dq_rad_s = VecJ::Zero(1);
  in.temp_C = VecJ::Constant(1, 40.0);
  ShaperState sh;
  TeachOutput out;
  const TeachSettings s = TeachSettings::from_model(m);
  teach_torque(m, ws, s, in, 1ms, sh, out);  // at rest: dither only
  in.dq_rad_s[0] = 0.2;                      // sliding: full Coulomb at once
  teach_torque(m, ws, s, in, 1ms, sh, out);
  EXPECT_EQ(out.dither_Nm[0], 0.0);
  EXPECT_GT(out.tau_Nm[0], 0.9 * 10.0);  // 9 Nm in one cycle despite the 1 Nm/cycle limit
  EXPECT_LT(out.tau_Nm[0], 0.9 * 10.0 + 1.0 + 1e-9);  // the viscous part is still shaped
}

TEST(TeachLaw, gravity_is_compensated_fully_whatever_k) {
  RobotDescription d = testing::random_robot(5, 6);
  const Model m = testing::build_or_die(d);
  Workspace ws(m);
  TeachInput in;
  in.q_rad = VecJ::Constant(6, 0.3);
  in.dq_rad_s = VecJ::Zero(6);
  in.temp_C = VecJ::Constant(6, 40.0);
  ShaperState sh;
  TeachOutput out;
  TeachSettings s = TeachSettings::from_model(m);
  s.k = 0.1;
  teach_torque(m, ws, s, in, std::chrono::milliseconds(1), sh, out);
  gravity_torque(m, ws, in.q_rad);
  EXPECT_LT((out.tau_Nm - ws.tau).cwiseAbs().maxCoeff(), 1e-9);  // no friction at rest (sigmoid)
}

// The guarantee of model/compensation.hpp, (G1) and (G2), for random arms, friction
// tables (fv, fb, ft >= 0: assumption A2), uncertainty delta, margin eps, k, static
// methods, dither settings, speed scales, positions (limit zones included), velocities
// (zero, creeping, sliding, over speed) and times.
TEST(TeachLawGuarantee, compensation_never_exceeds_c_of_the_model_friction) {
  std::mt19937_64 rng(10);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int checked_rest = 0, checked_moving = 0;
  for (int trial = 0; trial < 300; ++trial) {
    RobotDescription d = testing::random_robot(100 + trial, 6);
    d.compensation.k = 0.05 + 0.95 * U(rng);
    d.compensation.passivity_margin = 0.2 * U(rng);
    d.compensation.release_stop_time_s = 0.1 + U(rng);
    d.compensation.lowpass_cutoff_Hz = 1e9;  // u is compared before shaping anyway
    for (auto& j : d.joints) {
      j.friction.sets = {{40.0, 0.05 + U(rng), 0.02 * U(rng), 1e-4 * U(rng), 1e-7 * U(rng)}};
      auto& c = j.compensation;
      c.static_friction = static_cast<StaticFrictionMethod>(trial % 3);
      c.friction_uncertainty = 0.5 * U(rng);
      c.dither_amplitude_ratio = 3.0 * U(rng);
      c.dither_speed_threshold_rad_s = 0.001 + 0.05 * U(rng);
      c.sigmoid_b_s_per_rad = 1.0 + 100.0 * U(rng);
      c.teach_speed_limit_rad_s = 0.1 + U(rng);
      c.limit_zone_rad = 0.5 * U(rng);
    }
    const Model m = testing::build_or_die(d);
    Workspace ws(m);
    TeachSettings s = TeachSettings::from_model(m);
    s.speed_limit_scale = 0.1 + 0.9 * U(rng);
    ShaperState sh;
    TeachOutput out;
    TeachInput in;
    in.q_rad = VecJ(6);
    in.dq_rad_s = VecJ(6);
    in.temp_C = VecJ::Constant(6, 40.0);
    for (int state = 0; state < 20; ++state) {
      for (int j = 0; j < 6; ++j) {
        in.q_rad[j] = -3.2 + 6.4 * U(rng);
        const double kind = U(rng);
        const double mag = kind < 0.25 ? 0.0 : kind < 0.5 ? 0.01 * U(rng) : 2.0 * U(rng);
        in.dq_rad_s[j] = U(rng) < 0.5 ? -mag : mag;
      }
      in.t = std::chrono::nanoseconds(static_cast<std::int64_t>(1e9 * U(rng)));
      teach_torque(m, ws, s, in, 1ms, sh, out);
      double power = 0.0;
      bool moving = false;
      for (int j = 0; j < 6; ++j) {
        const JointCompensation& jc = m.compensation(j);
        const double cg = guaranteed_fraction(m.compensation().passivity_margin, jc.friction_uncertainty);
        const double v = in.dq_rad_s[j];
        EffectInput ei;
        ei.q_rad = in.q_rad[j];
        ei.dq_rad_s = v;
        ei.temp_C = 40.0;
        const JointFriction::Terms ft = m.friction(j).terms(ei, {});
        const double u = out.friction_Nm[j] + out.dither_Nm[j];
        if (v == 0.0) {
          EXPECT_LE(std::abs(u), cg * ft.coulomb_Nm + 1e-12) << "(G1) trial " << trial << " j" << j;
          ++checked_rest;
        } else {
          const double sv = sign_of(v);
          const double f = ft.coulomb_Nm * sv + ft.viscous_Nm + ft.other_Nm;
          EXPECT_LE(sv * u, cg * sv * f + 1e-12) << "(G2) trial " << trial << " j" << j << " v " << v;
          ++checked_moving;
          // Passivity with the true friction anywhere in the sector of (A1) and the damping
          // (summed over the joints: the TCP damping couples them).
          const double f_true = f * (1.0 - jc.friction_uncertainty + 2.0 * jc.friction_uncertainty * U(rng));
          power += v * (u + out.damping_Nm[j] - f_true);
          moving = true;
        }
      }
      if (moving) {
        EXPECT_LT(power, 0.0) << "trial " << trial << " state " << state;
      }
    }
  }
  EXPECT_GT(checked_rest, 1000);
  EXPECT_GT(checked_moving, 10000);
}

TEST(TeachLawGuarantee, k_above_c_is_capped_and_k_below_c_is_kept) {
  OneJoint j(StaticFrictionMethod::sign);
  j.d.joints[0].compensation.friction_uncertainty = 0.15;
  j.d.compensation.passivity_margin = 0.025;
  const double c = guaranteed_fraction(0.025, 0.15);
  const double v = 0.1, f = 10.0 + viscous_Nm(v);
  j.d.compensation.k = 1.0;
  EXPECT_NEAR(j.run(0.0, v).friction_Nm[0], c * f, 1e-9);
  j.d.compensation.k = 0.5;
  EXPECT_NEAR(j.run(0.0, v).friction_Nm[0], 0.5 * f, 1e-9);
}

TEST(TeachLawGuarantee, release_damping_is_the_least_that_stops_in_time) {
  const double M = 20.0, v0 = 0.5, R = 1.5, T = 0.3;
  const double D = release_damping_Nm_s_per_rad(M, v0, R, T, 1e6);
  auto stop_time = [&](double d) { return M / d * std::log1p(d * v0 / R); };
  EXPECT_NEAR(stop_time(D), T, 1e-6);
  EXPECT_GT(stop_time(0.95 * D), T);
  // The residual alone suffices: no damping. Capped: the cap.
  EXPECT_EQ(release_damping_Nm_s_per_rad(0.5, v0, R, T, 1e6), 0.0);  // stops in 0.17 s
  EXPECT_EQ(release_damping_Nm_s_per_rad(M, v0, R, T, 10.0), 10.0);
  // Simulated: M dv/dt = -R - D v from v0 stops within T (explicit Euler, 0.1 ms).
  double vel = v0, t = 0.0;
  while (vel > 0.0 && t < 1.0) {
    vel += 1e-4 * (-R - D * vel) / M;
    t += 1e-4;
  }
  EXPECT_LE(t, T + 1e-3);
}

TEST(TeachLawGuarantee, release_damping_engages_only_when_the_joint_slows_by_itself) {
  OneJoint j(StaticFrictionMethod::sign);
  j.d.joints[0].compensation.friction_uncertainty = 0.15;
  j.d.compensation.passivity_margin = 0.025;
  j.d.compensation.release_stop_time_s = 0.4;
  const Model m = testing::build_or_die(j.d);
  Workspace ws(m);
  TeachSettings s = TeachSettings::from_model(m);
  TeachInput in;
  in.q_rad = VecJ::Zero(1);
  in.dq_rad_s = VecJ::Constant(1, 0.3);
  in.temp_C = VecJ::Constant(1, 40.0);
  ShaperState sh;
  TeachOutput out;
  for (int c = 0; c < 500; ++c) {  // dragged at a steady 0.3 rad/s: no damping
    in.t = std::chrono::milliseconds(c + 1);
    teach_torque(m, ws, s, in, 1ms, sh, out);
  }
  EXPECT_EQ(out.damping_Nm[0], 0.0);
  for (int c = 500; c < 700; ++c) {  // slowing down: damping opposes the motion
    in.t = std::chrono::milliseconds(c + 1);
    in.dq_rad_s[0] -= 0.0005;
    teach_torque(m, ws, s, in, 1ms, sh, out);
  }
  EXPECT_LT(out.damping_Nm[0], 0.0);
  // A new session (t back to 0) forgets the old peak.
  in.t = std::chrono::nanoseconds(0);
  teach_torque(m, ws, s, in, 1ms, sh, out);
  EXPECT_EQ(out.damping_Nm[0], 0.0);
}

TEST(TeachLawGuarantee, every_damping_gain_is_capped_for_a_light_joint) {
  OneJoint j(StaticFrictionMethod::sign);
  j.d.joints[0].compensation.damping_Nm_s_per_rad = 1e6;  // configured far too stiff
  const TeachOutput o = j.run(0.0, 2.0);                   // over speed (limit 1 rad/s)
  const double M = o.inertia_kg_m2[0];
  EXPECT_GT(M, 0.0);
  // Damping coefficient |tau| / (|v| - r v_lim) <= kDampingGainMax M / dt.
  EXPECT_LE(std::abs(o.damping_Nm[0]) / (2.0 - 0.8), kDampingGainMax * M / 1e-3 + 1e-9);
}

TEST(TeachLawGuarantee, the_wall_pushes_back_with_the_configured_torque_at_the_soft_limit) {
  OneJoint j(StaticFrictionMethod::sign);
  j.d.joints[0].compensation.friction_uncertainty = 0.1;
  j.d.joints[0].compensation.wall_zone_rad = 0.05;
  j.d.joints[0].compensation.limit_zone_rad = 0.0;
  j.d.compensation.wall_force_ratio = 3.0;
  j.d.joints[0].peak_current_A = 10.0;  // peak 100 Nm: the wall's floor (8 Nm) stays below 33 Nm
  const TeachOutput at = j.run(1.0, 0.0);  // at the soft limit, at rest
  const double M = at.inertia_kg_m2[0];
  const double K = std::min(3.0 * 1.1 * 10.0 / 0.05, kStiffnessGainMax * M / 1e-6);
  const double zone = 3.0 * 1.1 * 10.0 / K;
  EXPECT_NEAR(at.limit_Nm[0], -K * zone, 1e-9);  // = -3 (1 + delta) fc
  EXPECT_NEAR(at.limit_Nm[0], -33.0, 1e-9);
  EXPECT_EQ(j.run(1.0 - zone - 1e-3, 0.0).limit_Nm[0], 0.0);  // before the wall: nothing
  EXPECT_GT(j.run(-1.0, 0.0).limit_Nm[0], 0.0);                // the lower wall pushes up
  EXPECT_LT(j.run(0.99, 0.2).limit_Nm[0], j.run(0.99, 0.0).limit_Nm[0]);  // damped inwards
}

// A robot file without a friction table (fc = 0) still has a wall: its torque at the soft
// limit is kWallPeakFraction of the joint's peak torque (before: zero, and the bench's
// "compensation off" push went 2.9 deg past the limit).
TEST(TeachLawGuarantee, without_a_friction_model_the_wall_keeps_a_floor_of_the_peak_torque) {
  OneJoint j(StaticFrictionMethod::sign);
  j.d.joints[0].friction.sets = {{40.0, 0.0, 0.0, 0.0, 0.0}};
  j.d.joints[0].compensation.friction_uncertainty = 0.15;
  j.d.joints[0].compensation.wall_zone_rad = 0.05;
  j.d.joints[0].compensation.limit_zone_rad = 0.0;
  j.d.compensation.wall_force_ratio = 3.0;
  const double peak = 10.0 * 100.0;  // Kt x peak current
  const TeachOutput at = j.run(1.0, 0.0);
  EXPECT_NEAR(at.limit_Nm[0], -kWallPeakFraction * peak, 1e-9);
  EXPECT_GT(j.run(-1.0, 0.0).limit_Nm[0], 0.0);
  // Beyond the limit it keeps rising (a spring), within the stability cap.
  const double M = at.inertia_kg_m2[0];
  const double K = std::min(kWallPeakFraction * peak / 0.05, kStiffnessGainMax * M / 1e-6);
  EXPECT_NEAR(j.run(1.01, 0.0).limit_Nm[0], -kWallPeakFraction * peak - K * 0.01, 1e-6);
  // With a friction model whose wall is stronger the floor changes nothing.
  OneJoint f(StaticFrictionMethod::sign);
  f.d.joints[0].friction.sets = {{40.0, 4.0, 0.0, 0.0, 0.0}};  // 40 Nm Coulomb: wall 3 x 1.15 x 40 = 138 Nm > 80
  f.d.joints[0].compensation.friction_uncertainty = 0.15;
  f.d.joints[0].compensation.wall_zone_rad = 0.05;
  f.d.joints[0].compensation.limit_zone_rad = 0.0;
  f.d.compensation.wall_force_ratio = 3.0;
  EXPECT_NEAR(f.run(1.0, 0.0).limit_Nm[0], -3.0 * 1.15 * 40.0, 1e-9);
}

}  // namespace
}  // namespace ff::model
