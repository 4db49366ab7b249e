// Flange wrench from external joint torques (model/wrench.hpp, thesis 001 eq. 7.1): exact
// inverse of J^T at random poses of the 6-axis arm and the 7-axis Panda, the singular case
// bounded by the damping, the payload of the config compensated (in G), the band mapping.
#include "config/robot_loader.hpp"
#include "model/external_torque.hpp"
#include "model/kinematics.hpp"
#include "model/plant.hpp"
#include "model/rnea.hpp"
#include "model/wrench.hpp"
#include "random_robot.hpp"

#include <Eigen/SVD>
#include <gtest/gtest.h>

#include <cmath>

namespace ff::model {
namespace {

using namespace std::chrono_literals;

Model load(const std::string& file) {
  const config::LoadResult lr = config::load_robot_file(std::string(FF_SOURCE_DIR) + "/config/robots/" + file);
  if (!lr.robot) throw std::runtime_error("cannot load " + file);
  return testing::build_or_die(*lr.robot);
}

Vec6 random_wrench(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Vec6 F;
  F << 50 * u(rng), 50 * u(rng), 50 * u(rng), 5 * u(rng), 5 * u(rng), 5 * u(rng);
  return F;
}

TEST(Wrench, inverts_the_jacobian_transpose_at_random_poses_6_and_7_axes) {
  for (const char* file : {"industrial-6kg-1400mm.yaml", "franka-panda.yaml"}) {
    const Model m = load(file);
    const int n = m.joints();
    Workspace ws(m);
    std::mt19937 rng(42);
    int checked = 0;
    for (int k = 0; k < 200; ++k) {
      VecJ q(n);
      for (int j = 0; j < n; ++j) {
        std::uniform_real_distribution<double> u(m.joint(j).pos_min_rad, m.joint(j).pos_max_rad);
        q[j] = u(rng);
      }
      for (WrenchPoint point : {WrenchPoint::flange, WrenchPoint::tcp}) {
        forward_kinematics(m, ws, q);
        Mat6J J;
        jacobian_at(m, ws, point == WrenchPoint::tcp ? ws.base_T_tcp.translation() : ws.base_T_flange.translation(),
                    n - 1, J);
        const Vec6 F = random_wrench(rng);
        const VecJ tau = J.transpose() * F;  // the torques this wrench causes
        WrenchEstimate w;
        wrench_from_joint_torque(m, ws, q, tau, VecJ::Zero(n), point, {}, w);
        if (w.damping > 0.0) continue;  // near a singularity: tested below
        ++checked;
        EXPECT_TRUE(std::isfinite(w.condition));
        EXPECT_LT((w.wrench - F).norm(), 1e-8 * F.norm()) << file << " pose " << k << " cond " << w.condition;
      }
    }
    EXPECT_GT(checked, 200) << file;  // most random poses are regular
  }
}

TEST(Wrench, redundant_arm_drops_the_null_space_torque) {
  const Model m = load("franka-panda.yaml");
  Workspace ws(m);
  std::mt19937 rng(3);
  const VecJ q = testing::random_vec(rng, 7, 1.0);
  forward_kinematics(m, ws, q);
  Mat6J J;
  jacobian_at(m, ws, ws.base_T_flange.translation(), 6, J);
  // A null-space torque: no wrench causes it (J^T F is orthogonal to the null space of J).
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(Eigen::MatrixXd(J), Eigen::ComputeFullV);
  const VecJ tau_null = svd.matrixV().col(6);
  ASSERT_LT((J * tau_null).norm(), 1e-9);
  const Vec6 F = random_wrench(rng);
  WrenchEstimate w;
  wrench_from_joint_torque(m, ws, q, J.transpose() * F + 10.0 * tau_null, VecJ::Zero(7), WrenchPoint::flange, {}, w);
  EXPECT_LT((w.wrench - F).norm(), 1e-8 * F.norm());
}

TEST(Wrench, singular_pose_is_damped_and_reports_the_condition) {
  const Model m = load("industrial-6kg-1400mm.yaml");
  Workspace ws(m);
  // Sweep the wrist joint 5 for the pose where axes 4 and 6 line up (s_min -> 0).
  VecJ q = VecJ::Zero(6);
  q << 0.3, 0.4, 0.2, 0.5, 0.0, 0.2;
  double worst_cond = 0.0, q5_singular = 0.0;
  for (double q5 = -3.0; q5 <= 3.0; q5 += 1e-3) {
    q[4] = q5;
    WrenchEstimate w;
    wrench_from_joint_torque(m, ws, q, VecJ::Zero(6), VecJ::Zero(6), WrenchPoint::flange, {}, w);
    if (w.condition > worst_cond) {
      worst_cond = w.condition;
      q5_singular = q5;
    }
  }
  EXPECT_GT(worst_cond, 1e3);
  q[4] = q5_singular + 3e-3;  // near, not at, the singularity (at it, s_min = 0 exactly)
  forward_kinematics(m, ws, q);
  Mat6J J;
  jacobian_at(m, ws, ws.base_T_flange.translation(), 5, J);
  std::mt19937 rng(9);
  const Vec6 F = random_wrench(rng);
  const VecJ tau = J.transpose() * F;
  WrenchEstimate w;
  wrench_from_joint_torque(m, ws, q, tau, VecJ::Constant(6, 1.0), WrenchPoint::flange, {}, w);
  EXPECT_GT(w.damping, 0.0);
  EXPECT_TRUE(w.wrench.allFinite());
  EXPECT_TRUE(w.band.allFinite());
  // Bounded, and it still explains the torques (the lost direction is what the arm cannot
  // feel): J^T F_est ~ tau.
  EXPECT_LT(w.wrench.norm(), 2.0 * F.norm());
  EXPECT_LT((J.transpose() * w.wrench - tau).norm(), 0.05 * tau.norm());
  // A torque error of 1 Nm moves the undamped solution by ~1/s_min at this pose, the damped
  // one by at most 1 / (2 lambda) (the DLS gain's peak s / (s^2 + lambda^2)).
  WrenchSettings none;
  none.damping_max_ratio = 0.0;
  VecJ noisy = tau;
  noisy[3] += 1.0;
  WrenchEstimate u0, u1, d0, d1;
  wrench_from_joint_torque(m, ws, q, tau, VecJ::Zero(6), WrenchPoint::flange, none, u0);
  wrench_from_joint_torque(m, ws, q, noisy, VecJ::Zero(6), WrenchPoint::flange, none, u1);
  wrench_from_joint_torque(m, ws, q, tau, VecJ::Zero(6), WrenchPoint::flange, {}, d0);
  wrench_from_joint_torque(m, ws, q, noisy, VecJ::Zero(6), WrenchPoint::flange, {}, d1);
  const double gain_damped = (d1.wrench - d0.wrench).norm(), gain_undamped = (u1.wrench - u0.wrench).norm();
  EXPECT_LE(gain_damped, 1.0 / (2.0 * d0.damping) + 1e-9);
  EXPECT_GT(gain_undamped, 10.0 * gain_damped) << "cond " << worst_cond;
}

TEST(Wrench, rank_deficient_arm_is_finite) {
  const Model m = testing::build_or_die(testing::random_robot(2, 4));  // 4 joints: rank <= 4
  Workspace ws(m);
  std::mt19937 rng(2);
  const VecJ q = testing::random_vec(rng, 4, 2.0);
  forward_kinematics(m, ws, q);
  Mat6J J;
  jacobian_at(m, ws, ws.base_T_flange.translation(), 3, J);
  const VecJ tau = J.transpose() * random_wrench(rng);
  WrenchEstimate w;
  wrench_from_joint_torque(m, ws, q, tau, VecJ::Zero(4), WrenchPoint::flange, {}, w);
  EXPECT_TRUE(std::isinf(w.condition));
  EXPECT_GT(w.damping, 0.0);
  EXPECT_TRUE(w.wrench.allFinite());
  EXPECT_LT((J.transpose() * w.wrench - tau).norm(), 0.05 * tau.norm());
}

TEST(Wrench, band_is_the_interval_bound_of_the_joint_bands) {
  const Model m = load("industrial-6kg-1400mm.yaml");
  Workspace ws(m);
  VecJ q(6);
  q << 0.2, 0.5, 0.3, 0.1, 0.8, 0.4;
  VecJ band(6);
  band << 2.0, 3.0, 1.0, 0.5, 0.5, 0.2;
  WrenchEstimate w0;
  wrench_from_joint_torque(m, ws, q, VecJ::Zero(6), band, WrenchPoint::flange, {}, w0);
  // Every joint torque within its band gives a wrench within the wrench band (corners).
  for (int c = 0; c < 64; ++c) {
    VecJ tau(6);
    for (int j = 0; j < 6; ++j) tau[j] = ((c >> j) & 1 ? 1.0 : -1.0) * band[j];
    WrenchEstimate w;
    wrench_from_joint_torque(m, ws, q, tau, band, WrenchPoint::flange, {}, w);
    for (int i = 0; i < 6; ++i) EXPECT_LE(std::abs(w.wrench[i]), w0.band[i] * (1 + 1e-12) + 1e-12);
  }
}

TEST(Wrench, configured_payload_is_compensated_and_an_unconfigured_one_reads_as_its_weight) {
  RobotDescription d = testing::random_robot(21, 6);
  for (auto& j : d.joints) j.peak_current_A = 1000.0;
  d.payload.mass_kg = 3.0;
  d.payload.com_m = Eigen::Vector3d(0.0, 0.0, 0.05);
  const Model with_payload = testing::build_or_die(d);
  RobotDescription d0 = d;
  d0.payload = {};
  const Model without = testing::build_or_die(d0);
  // The true arm carries the payload and is held at rest by exactly its gravity torque.
  std::mt19937 rng(21);
  Workspace ws(with_payload);
  ExternalTorqueInput in;
  WrenchEstimate probe;
  do {  // a regular pose (the singular case is tested above)
    in.q_rad = testing::random_vec(rng, 6, 1.0);
    wrench_from_joint_torque(with_payload, ws, in.q_rad, VecJ::Zero(6), VecJ::Zero(6), WrenchPoint::flange, {}, probe);
  } while (probe.damping > 0.0);
  in.dq_rad_s = VecJ::Zero(6);
  in.temp_C = VecJ::Constant(6, 25.0);
  gravity_torque(with_payload, ws, in.q_rad);
  in.tau_motor_Nm = ws.tau;
  for (const Model* m : {&with_payload, &without}) {
    QuasiStaticEstimator qs(*m);  // unreferenced: the model alone
    ExternalTorqueEstimate est;
    qs.update(*m, in, est);
    WrenchEstimate w;
    wrench_from_joint_torque(*m, ws, in.q_rad, est.tau_ext_Nm, est.band_Nm, WrenchPoint::flange, {}, w);
    if (m == &with_payload) {
      EXPECT_LT(w.wrench.norm(), 1e-6) << w.wrench.transpose();
    } else {
      // The payload's weight, m g, acting at its COM: seen as an external wrench.
      forward_kinematics(*m, ws, in.q_rad);
      const Eigen::Vector3d Fg = 3.0 * m->gravity();
      const Eigen::Vector3d Mg = (ws.base_T_flange.linear() * d.payload.com_m).cross(Fg);
      EXPECT_LT((w.wrench.head<3>() - Fg).norm(), 1e-6) << w.wrench.transpose() << " cond " << w.condition << " damping " << w.damping;
      EXPECT_LT((w.wrench.tail<3>() - Mg).norm(), 1e-6) << w.wrench.transpose();
    }
  }
}

}  // namespace
}  // namespace ff::model
