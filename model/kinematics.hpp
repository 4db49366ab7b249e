// Forward kinematics and the geometric Jacobian on the chain of model/robot_model.hpp
// (modified DH, Craig: paper 000 eq. 4-6). RT-safe: noexcept, no allocation.
#pragma once

#include "model/fast_trig.hpp"
#include "model/robot_model.hpp"

namespace ff::model {

// {i-1}_R_i = RotX(alpha) RotZ(theta), theta = offset + direction q (eq. 5, Table III).
// Always inlined so that each clone of a caller (model/cpu_dispatch.hpp) compiles it for its ISA.
[[gnu::always_inline]] inline void joint_rotation(const JointModel& j, double q, Eigen::Matrix3d& R) noexcept {
  double s = 0.0, c = 1.0;
  fast_sincos(j.theta_offset_rad + j.direction * q, &s, &c);
  R.col(0) = c * j.parent_R_fixed.col(0) + s * j.parent_R_fixed.col(1);
  R.col(1) = -s * j.parent_R_fixed.col(0) + c * j.parent_R_fixed.col(1);
  R.col(2) = j.parent_R_fixed.col(2);
}

// base_T_i for every link frame, the flange and the TCP; also ws.parent_R for RNEA.
void forward_kinematics(const Model& m, Workspace& ws, const VecJ& q) noexcept;

// Geometric Jacobian (6 x n, base frame; rows 0-2 linear velocity of `point_base`, rows
// 3-5 angular velocity) of a point rigidly attached to link `link` (columns of later
// joints are zero). Columns are per dq (q coordinates, direction applied).
// Requires forward_kinematics() for the same q.
void jacobian_at(const Model& m, const Workspace& ws, const Eigen::Vector3d& point_base,
                 int link, Mat6J& J) noexcept;

// Jacobian of the TCP into ws.J. Requires forward_kinematics().
void jacobian_tcp(const Model& m, Workspace& ws) noexcept;

}  // namespace ff::model
