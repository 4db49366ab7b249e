// The wrench at the flange (or the TCP) that explains an external joint torque (thesis 001
// eq. 7.1: J^T F = tau_ext; docs/physics.md "External torque estimation" eq. X5-X6).
//
//   F = A tau_ext,  A = (J J^T + lambda^2 I6)^-1 J        (damped least squares)
//
// J the 6 x n geometric Jacobian (model/kinematics.hpp: rows 0-2 linear, 3-5 angular, base
// frame) of the chosen point. With lambda = 0 and rank 6 this is the exact solution for
// n = 6 (F = J^-T tau) and the least-squares one for a redundant arm (n = 7, the Panda: the
// part of tau_ext in the null space of J, a torque no flange wrench can cause, is dropped).
// lambda grows as the smallest singular value s_min of J falls below s0 = s_max / c0
// (Nakamura's schedule, relative so that it serves a 0.8 m Panda and a 1.4 m arm alike):
// lambda^2 = (1 - (s_min / s0)^2) lambda_max^2, lambda_max = r s_max, zero above s0; so near
// a singularity (or for n < 6, where J J^T is singular) the wrench stays bounded (a joint
// torque error e moves it by at most |e| / (2 lambda)), and the direction the arm cannot
// resist is simply not estimated. The condition number c = s_max / s_min of J (infinite
// when s_min = 0) is reported; J mixes m and rad, so it is the condition for a
// characteristic length of 1 m.
// Band: the joint bands map through |A| (interval bound): band_F = |A| band_tau.
// Tool and payload: the payload of the config is merged into the last link (model/
// robot_model.hpp), so G(q) and M(q) of the estimators already hold it; tau_ext, and this
// wrench, are what the environment adds on top (tests/model/wrench_test.cpp checks).
// Sign: the wrench the environment applies to the arm, base frame, moments about the
// point; thesis 001's F_contact is its negative.
// RT-safe: noexcept, allocation-free (fixed-size 6 x 6 eigen-solver).
#pragma once

#include "model/robot_model.hpp"

namespace ff::model {

using Vec6 = Eigen::Matrix<double, 6, 1>;

enum class WrenchPoint { flange, tcp };

struct WrenchSettings {
  double condition_threshold = 200.0;  // c0: damping starts when the condition exceeds it
  double damping_max_ratio = 0.01;     // r: lambda_max = r s_max (0: no damping)
};

struct WrenchEstimate {
  Vec6 wrench = Vec6::Zero();  // Fx, Fy, Fz [N], Mx, My, Mz [Nm]
  Vec6 band = Vec6::Zero();    // +- per component
  double condition = 0.0;      // s_max / s_min of J (inf if rank-deficient)
  double damping = 0.0;        // lambda used
};

// Runs forward kinematics for q (overwrites ws's kinematics and ws.J).
void wrench_from_joint_torque(const Model& m, Workspace& ws, const VecJ& q, const VecJ& tau_ext_Nm,
                              const VecJ& band_Nm, WrenchPoint point, const WrenchSettings& s,
                              WrenchEstimate& out) noexcept;

// The same in two steps, for several torques at one pose (the cycle maps the estimate and the
// detection residual): A with its condition and damping, then F = A tau, band_F = |A| band_tau.
struct WrenchMap {
  Mat6J A;
  double condition = 0.0, damping = 0.0;
};
void wrench_map(const Model& m, Workspace& ws, const VecJ& q, WrenchPoint point, const WrenchSettings& s,
                WrenchMap& out) noexcept;
void apply_wrench_map(const WrenchMap& map, const VecJ& tau_ext_Nm, const VecJ& band_Nm,
                      WrenchEstimate& out) noexcept;

}  // namespace ff::model
