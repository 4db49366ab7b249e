// model/compensation.hpp: hand-computed values at the edges of every rule.
#include "model/compensation.hpp"

#include "model/rnea.hpp"
#include "random_robot.hpp"

#include <gtest/gtest.h>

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
  // Quarter period: sin = 1 -> 1.2 fc = 12 Nm (not scaled by k).
  EXPECT_NEAR(j.run(0.0, 0.0, 5ms).dither_Nm[0], 12.0, 1e-9);
  EXPECT_NEAR(j.run(0.0, 0.0, 15ms).dither_Nm[0], -12.0, 1e-9);
  // Half the threshold speed: half dither, half Coulomb.
  const TeachOutput half = j.run(0.0, 0.025, 5ms);
  EXPECT_NEAR(half.dither_Nm[0], 6.0, 1e-9);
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

TEST(TeachLaw, viscous_fades_out_near_the_speed_limit_then_damping_acts) {
  OneJoint j(StaticFrictionMethod::sign);
  EXPECT_NEAR(j.run(0.0, 0.8).friction_Nm[0], 0.9 * (10.0 + viscous_Nm(0.8)), 1e-9);
  EXPECT_NEAR(j.run(0.0, 0.9).friction_Nm[0], 0.9 * (10.0 + 0.5 * viscous_Nm(0.9)), 1e-9);
  EXPECT_NEAR(j.run(0.0, 1.0).friction_Nm[0], 0.9 * 10.0, 1e-9);
  const TeachOutput over = j.run(0.0, 1.2);
  EXPECT_NEAR(over.damping_Nm[0], -30.0 * 0.2, 1e-9);
  EXPECT_TRUE(over.flags[0] & kOverSpeed);
  EXPECT_NEAR(j.run(0.0, -1.2).damping_Nm[0], 30.0 * 0.2, 1e-9);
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

}  // namespace
}  // namespace ff::model
