// Oracle tests of model/rnea.hpp and model/kinematics.hpp: each property is checked
// against an independent computation (potential energy, Jacobian-based mass matrix,
// energy conservation, finite differences, Orocos KDL).
#include "model/rnea.hpp"

#include "model/kinematics.hpp"
#include "kdl_chain.hpp"
#include "random_robot.hpp"

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>
#include <kdl/chainidsolver_recursive_newton_euler.hpp>

namespace ff::model {
namespace {

using testing::build_or_die;
using testing::random_robot;
using testing::random_vec;

class RneaOracle : public ::testing::TestWithParam<int> {};  // param: joint count

TEST_P(RneaOracle, gravity_equals_gradient_of_potential_energy) {
  const int n = GetParam();
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const Model m = build_or_die(random_robot(seed, n));
    Workspace ws(m);
    std::mt19937 rng(seed);
    const VecJ q = random_vec(rng, n, 3.0);
    gravity_torque(m, ws, q);
    const VecJ G = ws.tau;
    for (int j = 0; j < n; ++j) {
      const double h = 1e-6;
      VecJ qp = q, qm = q;
      qp[j] += h;
      qm[j] -= h;
      const double dV = (potential_energy(m, ws, qp) - potential_energy(m, ws, qm)) / (2 * h);
      EXPECT_NEAR(G[j], dV, 1e-6 * (1.0 + std::abs(dV))) << "seed " << seed << " joint " << j;
    }
  }
}

TEST_P(RneaOracle, mass_matrix_is_spd_and_equals_rnea_columns) {
  const int n = GetParam();
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const Model m = build_or_die(random_robot(seed, n));
    Workspace ws(m);
    std::mt19937 rng(seed + 100);
    const VecJ q = random_vec(rng, n, 3.0);
    mass_matrix(m, ws, q);
    const MatJ M = ws.M;
    EXPECT_LT((M - M.transpose()).cwiseAbs().maxCoeff(), 1e-12);
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig{Eigen::MatrixXd(M)};
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
    const VecJ zero = VecJ::Zero(n);
    for (int j = 0; j < n; ++j) {
      VecJ e = VecJ::Zero(n);
      e[j] = 1.0;
      inverse_dynamics(m, ws, q, zero, e, /*with_gravity=*/false);
      EXPECT_LT((ws.tau - M.col(j)).cwiseAbs().maxCoeff(), 1e-10) << "column " << j;
    }
  }
}

// The armature I_a = J_rotor N^2 (docs/physics.md): I_a ddq on its own joint, I_a on M_jj,
// nothing in G or C dq; the Jacobian-built M and the RNEA's columns still agree.
TEST_P(RneaOracle, armature_adds_reflected_rotor_inertia_to_its_own_joint_only) {
  const int n = GetParam();
  for (unsigned seed = 1; seed <= 10; ++seed) {
    RobotDescription d = random_robot(seed, n);
    const Model bare = build_or_die(d);
    std::mt19937 rng(seed + 300);
    std::uniform_real_distribution<double> rotor(0.0, 5e-5);
    VecJ Ia(n);
    for (int j = 0; j < n; ++j) {
      d.joints[j].gear_ratio = 30.0 + 10.0 * j;
      d.joints[j].rotor_inertia_kg_m2 = rotor(rng);
      Ia[j] = d.joints[j].rotor_inertia_kg_m2 * d.joints[j].gear_ratio * d.joints[j].gear_ratio;
    }
    const Model m = build_or_die(d);
    Workspace ws(m), wb(bare);
    const VecJ q = random_vec(rng, n, 3.0), dq = random_vec(rng, n, 2.0), ddq = random_vec(rng, n, 5.0);
    for (int j = 0; j < n; ++j) EXPECT_DOUBLE_EQ(m.joint(j).armature_kg_m2, Ia[j]);
    inverse_dynamics(m, ws, q, dq, ddq);
    inverse_dynamics(bare, wb, q, dq, ddq);
    EXPECT_LT((ws.tau - wb.tau - Ia.cwiseProduct(ddq)).cwiseAbs().maxCoeff(), 1e-9);
    gravity_torque(m, ws, q);
    gravity_torque(bare, wb, q);
    EXPECT_LT((ws.tau - wb.tau).cwiseAbs().maxCoeff(), 1e-12);
    coriolis_torque(m, ws, q, dq);
    coriolis_torque(bare, wb, q, dq);
    EXPECT_LT((ws.tau - wb.tau).cwiseAbs().maxCoeff(), 1e-12);
    mass_matrix(m, ws, q);
    mass_matrix(bare, wb, q);
    const MatJ M = ws.M;
    EXPECT_LT((M - wb.M - MatJ(Ia.asDiagonal())).cwiseAbs().maxCoeff(), 1e-12);
    const VecJ zero = VecJ::Zero(n);
    for (int j = 0; j < n; ++j) {
      VecJ e = VecJ::Zero(n);
      e[j] = 1.0;
      inverse_dynamics(m, ws, q, zero, e, /*with_gravity=*/false);
      EXPECT_LT((ws.tau - M.col(j)).cwiseAbs().maxCoeff(), 1e-10) << "column " << j;
    }
    const VecJ tau = VecJ::Constant(n, 1.0);
    VecJ a(n);
    forward_dynamics(m, ws, q, dq, tau, a);
    inverse_dynamics(m, ws, q, dq, a);
    EXPECT_LT((ws.tau - tau).cwiseAbs().maxCoeff(), 1e-8);
  }
}

TEST_P(RneaOracle, coriolis_plus_gravity_plus_inertia_is_inverse_dynamics) {
  const int n = GetParam();
  const Model m = build_or_die(random_robot(7, n));
  Workspace ws(m);
  std::mt19937 rng(3);
  for (int k = 0; k < 50; ++k) {
    const VecJ q = random_vec(rng, n, 3.0), dq = random_vec(rng, n, 2.0), ddq = random_vec(rng, n, 5.0);
    inverse_dynamics(m, ws, q, dq, ddq);
    const VecJ tau = ws.tau;
    coriolis_torque(m, ws, q, dq);
    const VecJ C = ws.tau;
    gravity_torque(m, ws, q);
    const VecJ G = ws.tau;
    mass_matrix(m, ws, q);
    EXPECT_LT((tau - (ws.M * ddq + C + G)).cwiseAbs().maxCoeff(), 1e-9);
  }
}

TEST_P(RneaOracle, forward_dynamics_inverts_inverse_dynamics) {
  const int n = GetParam();
  const Model m = build_or_die(random_robot(11, n));
  Workspace ws(m);
  std::mt19937 rng(5);
  for (int k = 0; k < 50; ++k) {
    const VecJ q = random_vec(rng, n, 3.0), dq = random_vec(rng, n, 2.0), tau = random_vec(rng, n, 50.0);
    VecJ ddq(n);
    forward_dynamics(m, ws, q, dq, tau, ddq);
    inverse_dynamics(m, ws, q, dq, ddq);
    EXPECT_LT((ws.tau - tau).cwiseAbs().maxCoeff(), 1e-8);
  }
}

TEST_P(RneaOracle, frictionless_forward_dynamics_conserves_energy) {
  const int n = GetParam();
  const Model m = build_or_die(random_robot(13, n));
  Workspace ws(m);
  std::mt19937 rng(9);
  VecJ q = random_vec(rng, n, 2.0), dq = random_vec(rng, n, 1.0);
  const VecJ zero = VecJ::Zero(n);
  auto energy = [&] { return kinetic_energy(m, ws, q, dq) + potential_energy(m, ws, q); };
  auto accel = [&](const VecJ& qq, const VecJ& dd) {
    VecJ a(n);
    forward_dynamics(m, ws, qq, dd, zero, a);
    return a;
  };
  const double e0 = energy();
  double swing = std::abs(kinetic_energy(m, ws, q, dq)) + 1.0;
  const double dt = 2e-4;
  for (int k = 0; k < 5000; ++k) {  // 1 s, classic RK4
    const VecJ k1q = dq, k1v = accel(q, dq);
    const VecJ k2q = dq + 0.5 * dt * k1v, k2v = accel(q + 0.5 * dt * k1q, k2q);
    const VecJ k3q = dq + 0.5 * dt * k2v, k3v = accel(q + 0.5 * dt * k2q, k3q);
    const VecJ k4q = dq + dt * k3v, k4v = accel(q + dt * k3q, k4q);
    q += dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q);
    dq += dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
    swing = std::max(swing, kinetic_energy(m, ws, q, dq));
  }
  EXPECT_NEAR(energy(), e0, 1e-6 * swing) << "kinetic energy reached " << swing << " J";
}

TEST_P(RneaOracle, jacobian_matches_finite_differences_of_tcp_pose) {
  const int n = GetParam();
  const Model m = build_or_die(random_robot(17, n));
  Workspace ws(m);
  std::mt19937 rng(21);
  const VecJ q = random_vec(rng, n, 3.0);
  forward_kinematics(m, ws, q);
  jacobian_tcp(m, ws);
  const Mat6J J = ws.J;
  const Eigen::Isometry3d T0 = ws.base_T_tcp;
  for (int j = 0; j < n; ++j) {
    const double h = 1e-7;
    VecJ qp = q;
    qp[j] += h;
    forward_kinematics(m, ws, qp);
    const Eigen::Vector3d dp = (ws.base_T_tcp.translation() - T0.translation()) / h;
    const Eigen::AngleAxisd dR(ws.base_T_tcp.linear() * T0.linear().transpose());
    const Eigen::Vector3d dw = dR.axis() * dR.angle() / h;
    EXPECT_LT((dp - J.block<3, 1>(0, j)).norm(), 1e-5);
    EXPECT_LT((dw - J.block<3, 1>(3, j)).norm(), 1e-5);
  }
}

TEST_P(RneaOracle, payload_regressor_reproduces_payload_torques) {
  const int n = GetParam();
  RobotDescription d = random_robot(19, n);
  const Model bare = build_or_die(d);
  d.payload.mass_kg = 4.2;
  d.payload.com_m = Eigen::Vector3d(0.03, -0.02, 0.08);
  d.payload.inertia_com_kg_m2 = Eigen::Vector3d(0.02, 0.03, 0.015).asDiagonal();
  const Model loaded = build_or_die(d);
  // pi about the flange origin: I_O = I_c + m (c^T c 1 - c c^T).
  const Eigen::Vector3d c = d.payload.com_m;
  const double mass = d.payload.mass_kg;
  const Eigen::Matrix3d IO = d.payload.inertia_com_kg_m2 + mass * (c.dot(c) * Eigen::Matrix3d::Identity() - c * c.transpose());
  Eigen::Matrix<double, kPayloadParams, 1> pi;
  pi << mass, mass * c, IO(0, 0), IO(0, 1), IO(0, 2), IO(1, 1), IO(1, 2), IO(2, 2);
  Workspace ws(bare);
  std::mt19937 rng(23);
  for (int k = 0; k < 30; ++k) {
    const VecJ q = random_vec(rng, n, 3.0), dq = random_vec(rng, n, 2.0), ddq = random_vec(rng, n, 5.0);
    inverse_dynamics(loaded, ws, q, dq, ddq);
    const VecJ with = ws.tau;
    inverse_dynamics(bare, ws, q, dq, ddq);
    const VecJ without = ws.tau;
    PayloadRegressor Y;
    payload_regressor(bare, ws, q, dq, ddq, Y);
    EXPECT_LT((with - without - Y * pi).cwiseAbs().maxCoeff(), 1e-9);
  }
}

TEST_P(RneaOracle, agrees_with_orocos_kdl_on_1000_random_states) {
  const int n = GetParam();
  double worst = 0.0;
  int states = 0;
  for (unsigned seed = 1; seed <= 10; ++seed) {
    const Model m = build_or_die(random_robot(seed + 50, n));
    Workspace ws(m);
    const KDL::Chain chain = ff::testing::to_kdl(m);
    const Eigen::Vector3d& g = m.gravity();
    KDL::ChainIdSolver_RNE kdl(chain, KDL::Vector(g.x(), g.y(), g.z()));
    KDL::JntArray th(n), dth(n), ddth(n), tau_kdl(n);
    KDL::Wrenches none(n, KDL::Wrench::Zero());
    std::mt19937 rng(seed);
    for (int k = 0; k < 100; ++k, ++states) {
      const VecJ q = random_vec(rng, n, 3.0), dq = random_vec(rng, n, 2.0), ddq = random_vec(rng, n, 5.0);
      ff::testing::to_kdl_joints(m, q, dq, ddq, th, dth, ddth);
      ASSERT_GE(kdl.CartToJnt(th, dth, ddth, none, tau_kdl), 0);
      inverse_dynamics(m, ws, q, dq, ddq);
      for (int i = 0; i < n; ++i)
        worst = std::max(worst, std::abs(ws.tau[i] - m.joint(i).direction * tau_kdl(i)));
    }
  }
  RecordProperty("max_abs_diff_Nm", std::to_string(worst));
  std::printf("KDL agreement, %d joints, %d states: max |tau - tau_KDL| = %.3g Nm\n", n, states, worst);
  EXPECT_LT(worst, 1e-9);
}

INSTANTIATE_TEST_SUITE_P(JointCounts, RneaOracle, ::testing::Values(1, 2, 6, 7));

// Hand-computed: one horizontal link of mass m with its COM at distance l along x1,
// gravity -z0, alpha = 0: G = m g l cos(theta) about z, and about q with direction -1
// it flips sign (Table III convention).
TEST(RneaHand, single_link_gravity_and_direction) {
  RobotDescription d = random_robot(1, 1);
  auto& j = d.joints[0];
  j.alpha_rad = 0.0;
  j.a_m = 0.0;
  j.d_m = 0.0;
  j.alpha_rad = 1.5707963267948966;  // joint axis horizontal (along -y0): gravity acts
  j.theta_offset_rad = 0.0;
  j.direction = 1.0;
  j.mass_kg = 2.0;
  j.com_m = Eigen::Vector3d(0.5, 0.0, 0.0);
  j.inertia_com_kg_m2.setZero();
  const Model plus = build_or_die(d);
  d.joints[0].direction = -1.0;
  const Model minus = build_or_die(d);
  Workspace ws(plus);
  VecJ q(1);
  q << 0.3;
  gravity_torque(plus, ws, q);
  // Frame 1 = RotX(90 deg) RotZ(theta): x1 = (cos t, 0, sin t); COM height 0.5 sin t.
  // V = m g 0.5 sin(theta) -> dV/dtheta = m g 0.5 cos(theta).
  EXPECT_NEAR(ws.tau[0], 2.0 * 9.81 * 0.5 * std::cos(0.3), 1e-12);
  VecJ qm(1);
  qm << -0.3;  // same theta with direction -1
  gravity_torque(minus, ws, qm);
  EXPECT_NEAR(ws.tau[0], -2.0 * 9.81 * 0.5 * std::cos(0.3), 1e-12);
}

}  // namespace
}  // namespace ff::model
