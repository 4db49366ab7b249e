// model/plant.hpp: stiction and breakaway, brakes, the motion a torque command predicts,
// sensor effects, temperature, the hand spring.
#include "model/plant.hpp"

#include "model/kinematics.hpp"
#include "model/rnea.hpp"
#include "random_robot.hpp"

#include <gtest/gtest.h>

namespace ff::model {
namespace {

using namespace std::chrono_literals;

// One joint about the vertical (no gravity torque), inertia about its axis known.
RobotDescription turntable(double fc_Nm) {
  RobotDescription d = testing::random_robot(2, 1);
  auto& j = d.joints[0];
  j.alpha_rad = 0.0;
  j.mass_kg = 10.0;
  j.com_m.setZero();
  j.inertia_com_kg_m2 = Eigen::Vector3d(1.0, 1.0, 2.0).asDiagonal();  // Izz = 2 kg m^2
  j.kt_joint_Nm_per_A = 10.0;
  j.peak_current_A = 50.0;
  j.friction.effort_unit = EffortUnit::torque_Nm;
  j.friction.velocity_unit = VelocityUnit::rad_s;
  if (fc_Nm > 0) j.friction.sets = {{25.0, fc_Nm, 0.0, 0.0, 0.0}};
  return d;
}

PlantOptions ideal() {
  PlantOptions o;
  o.substeps = 4;
  for (auto& j : o.joint) j.current_bandwidth_Hz = 1e6;
  return o;
}

TEST(Plant, torque_command_gives_the_motion_the_dynamics_predicts) {
  PlantSim p(testing::build_or_die(turntable(0.0)), ideal());
  p.set_torque_command(0, 4.0);  // 4 Nm on 2 kg m^2: 2 rad/s^2
  for (int k = 0; k < 1000; ++k) p.step(1ms);
  EXPECT_NEAR(p.state().dq_rad_s[0], 2.0, 1e-3);
  EXPECT_NEAR(p.state().q_rad[0], 0.5 * 2.0 * 1.0, 2e-3);
}

TEST(Plant, joint_sticks_below_breakaway_and_slides_above_it) {
  PlantSim below(testing::build_or_die(turntable(10.0)), ideal());
  VecJ tau(1);
  tau << 9.0;
  below.set_external_torque(tau);
  for (int k = 0; k < 500; ++k) below.step(1ms);
  EXPECT_EQ(below.state().q_rad[0], 0.0);
  EXPECT_TRUE(below.state().stuck[0]);

  PlantSim above(testing::build_or_die(turntable(10.0)), ideal());
  tau << 12.0;  // (12 - 10) / 2 = 1 rad/s^2
  above.set_external_torque(tau);
  for (int k = 0; k < 1000; ++k) above.step(1ms);
  EXPECT_NEAR(above.state().dq_rad_s[0], 1.0, 5e-3);
}

TEST(Plant, sliding_joint_comes_to_rest_and_sticks) {
  PlantSim p(testing::build_or_die(turntable(10.0)), ideal());
  VecJ tau(1);
  tau << 30.0;
  p.set_external_torque(tau);
  for (int k = 0; k < 200; ++k) p.step(1ms);
  ASSERT_GT(p.state().dq_rad_s[0], 1.0);
  p.set_external_torque(VecJ::Zero(1));  // decelerates at 5 rad/s^2
  for (int k = 0; k < 1000; ++k) p.step(1ms);
  EXPECT_EQ(p.state().dq_rad_s[0], 0.0);
  EXPECT_TRUE(p.state().stuck[0]);
}

TEST(Plant, brake_holds_whatever_the_torque) {
  PlantSim p(testing::build_or_die(turntable(0.0)), ideal());
  p.set_brake(0, true);
  VecJ tau(1);
  tau << 500.0;
  p.set_external_torque(tau);
  for (int k = 0; k < 100; ++k) p.step(1ms);
  EXPECT_EQ(p.state().q_rad[0], 0.0);
  p.set_brake(0, false);
  for (int k = 0; k < 10; ++k) p.step(1ms);
  EXPECT_GT(p.state().q_rad[0], 0.0);
}

TEST(Plant, gravity_makes_an_unbraked_unpowered_arm_fall_and_a_braked_one_hold) {
  RobotDescription d = testing::random_robot(8, 6);
  PlantSim falls(testing::build_or_die(d), ideal());
  PlantSim held(testing::build_or_die(d), ideal());
  for (int j = 0; j < 6; ++j) held.set_brake(j, true);
  for (int k = 0; k < 200; ++k) {
    falls.step(1ms);
    held.step(1ms);
  }
  EXPECT_GT(falls.state().dq_rad_s.cwiseAbs().maxCoeff(), 0.1);
  EXPECT_EQ(held.state().q_rad.cwiseAbs().maxCoeff(), 0.0);
}

TEST(Plant, measured_current_has_the_true_kt_offset_and_noise) {
  RobotDescription d = turntable(0.0);
  d.joints[0].effects = {{"torque_constant", {{"kt_ratio", 1.2}}}, {"current_offset", {{"i0_A", 0.1}}}};
  PlantOptions o = ideal();
  o.joint[0].current_noise_A = 0.02;
  PlantSim p(testing::build_or_die(d), o);
  p.set_brake(0, true);
  p.set_current_command(0, 1.0);
  p.step(1ms);
  EXPECT_NEAR(p.state().tau_motor_Nm[0], 12.0, 1e-6);  // Kt_true = 1.2 x 10 Nm/A
  double sum = 0, sum2 = 0;
  const int N = 20000;
  for (int k = 0; k < N; ++k) {
    const double i = p.measure().current_A[0];
    sum += i;
    sum2 += i * i;
  }
  const double mean = sum / N, sd = std::sqrt(sum2 / N - mean * mean);
  EXPECT_NEAR(mean, 1.1, 1e-3);
  EXPECT_NEAR(sd, 0.02, 0.001);
}

TEST(Plant, winding_heats_and_cools_to_ambient) {
  PlantOptions o = ideal();
  o.joint[0].thermal_capacity_J_per_K = 100.0;
  o.joint[0].thermal_resistance_K_per_W = 0.5;
  o.joint[0].winding_resistance_ohm = 2.0;
  PlantSim p(testing::build_or_die(turntable(0.0)), o);
  p.set_brake(0, true);
  p.set_current_command(0, 5.0);  // 50 W -> +25 K at steady state, tau = 50 s
  for (int k = 0; k < 50000; ++k) p.step(1ms);
  EXPECT_NEAR(p.state().temperature_C[0], 25.0 + 25.0 * (1 - std::exp(-1.0)), 0.2);
  p.set_current_command(0, 0.0);
  for (int k = 0; k < 300000; ++k) p.step(1ms);
  EXPECT_NEAR(p.state().temperature_C[0], 25.0, 0.1);
}

TEST(Plant, hand_spring_pulls_the_tcp_towards_its_target) {
  RobotDescription d = testing::random_robot(9, 6);
  d.gravity_m_s2.setZero();
  const Model m = testing::build_or_die(d);
  PlantSim p(m, ideal());
  Workspace ws(m);
  VecJ q0 = VecJ::Constant(6, 0.2);
  p.reset(q0);
  forward_kinematics(m, ws, q0);
  const Eigen::Vector3d start = ws.base_T_tcp.translation();
  HandSpring hand;
  hand.active = true;
  hand.target_m = start + Eigen::Vector3d(0.1, 0.0, 0.0);
  hand.stiffness_N_per_m = 500.0;
  hand.damping_N_s_per_m = 100.0;
  p.set_hand(hand);
  for (int k = 0; k < 1500; ++k) p.step(1ms);
  forward_kinematics(m, ws, p.state().q_rad);
  EXPECT_LT((ws.base_T_tcp.translation() - hand.target_m).norm(), 0.05);
}

// A 20 ms period (ffsim in a slow VM) once integrated in 5 ms substeps and diverged to NaN:
// substeps are capped at kMaxSubstep, so one 20 ms step is exactly twenty 1 ms steps.
TEST(Plant, a_long_period_moves_the_arm_as_the_same_time_in_short_periods_does) {
  const Model m = testing::build_or_die(testing::random_robot(8, 6));
  PlantSim coarse(m, ideal()), fine(m, ideal());
  Workspace ws(m);
  for (int k = 0; k < 50; ++k) {  // 1 s, the arm falling with J1 pushed hard
    gravity_torque(m, ws, coarse.state().q_rad);
    for (int j = 0; j < 6; ++j) {
      const double tau = 0.5 * ws.tau[j] + (j == 0 ? 200.0 : 0.0);
      coarse.set_torque_command(j, tau);
      fine.set_torque_command(j, tau);
    }
    coarse.step(20ms);
    for (int i = 0; i < 20; ++i) fine.step(1ms);
  }
  ASSERT_TRUE(coarse.state().q_rad.allFinite() && coarse.state().dq_rad_s.allFinite());
  EXPECT_GT(fine.state().dq_rad_s.cwiseAbs().maxCoeff(), 1.0);  // it did move fast
  EXPECT_LT((coarse.state().q_rad - fine.state().q_rad).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((coarse.state().dq_rad_s - fine.state().dq_rad_s).cwiseAbs().maxCoeff(), 1e-9);
}

}  // namespace
}  // namespace ff::model
