// Rigid-body dynamics by the recursive Newton-Euler algorithm on modified DH frames
// (Craig, Introduction to Robotics, 3rd ed., eq. 6.45-6.53; paper 000 eq. 7-8 with its
// extraction typos corrected: w x (w x P_C), and the dw x P term in the linear
// acceleration). tau = M(q) ddq + C(q, dq) dq + G(q)  (paper 000 eq. 2), in q coordinates.
// RT-safe: noexcept, no allocation; results go to the Workspace.
#pragma once

#include "model/robot_model.hpp"

namespace ff::model {

// Payload regressor: torques of a flange payload are Y * pi with
// pi = [m, m cx, m cy, m cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz], c and I (about the flange
// origin) in the flange frame. The first four columns are the gravity-dominant (m, m c).
inline constexpr int kPayloadParams = 10;
using PayloadRegressor =
    Eigen::Matrix<double, Eigen::Dynamic, kPayloadParams, 0, kMaxJoints, kPayloadParams>;

// Full inverse dynamics into ws.tau (gravity included unless with_gravity is false).
void inverse_dynamics(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq,
                      const VecJ& ddq, bool with_gravity = true) noexcept;
// Gravity torque G(q) into ws.tau: the fast path (no velocity terms).
void gravity_torque(const Model& m, Workspace& ws, const VecJ& q) noexcept;
// The same from the joint rotations a forward_kinematics() call for this q left in ws
// (saves the trigonometry when both are needed, as in the teaching law).
void gravity_torque_after_fk(const Model& m, Workspace& ws) noexcept;
// Coriolis and centripetal torque C(q, dq) dq into ws.tau.
void coriolis_torque(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq) noexcept;
// Joint-space inertia matrix M(q) into ws.M, from the link Jacobians
// (M = sum m_i Jv_i^T Jv_i + Jw_i^T I_i Jw_i): independent of the RNEA recursion.
void mass_matrix(const Model& m, Workspace& ws, const VecJ& q) noexcept;
// Forward dynamics ddq = M^-1 (tau - C dq - G) (for the plant simulation).
void forward_dynamics(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq,
                      const VecJ& tau, VecJ& ddq) noexcept;
void payload_regressor(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq,
                       const VecJ& ddq, PayloadRegressor& Y) noexcept;

// Energies (tests, plant diagnostics). Potential energy is zero at the base height.
double potential_energy(const Model& m, Workspace& ws, const VecJ& q) noexcept;
double kinetic_energy(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq) noexcept;

}  // namespace ff::model
