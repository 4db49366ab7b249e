// The linear regressor of the links' inertial parameters (Newton-Euler on the modified-DH
// frames of model/rnea.hpp; Atkeson, An & Hollerbach 1986; Khalil & Dombre ch. 14):
//     tau = Y(q, dq, ddq) pi,   pi = [pi_1; ...; pi_n],
//     pi_i = [m, m cx, m cy, m cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]   (kLinkParams = 10)
// with c the COM and I the inertia about the ORIGIN of link frame i (Craig's frame i), both
// in link frame i. I_O = I_C + m (|c|^2 1 - c c^T) (parallel axes) converts from the
// barycentric inertia the config and model::LinkInertia hold.
// Per link, in its own frame (w, dw, dv of the RNEA's outward recursion, gravity included):
//     f = m dv + dw x mc + w x (w x mc),   n_O = I_O dw + w x (I_O w) + mc x dv
// and tau_j = direction_j z^T (wrench of links i >= j moved to frame j, Craig 6.50-6.51).
// The armature I_a ddq (model::JointModel, docs/physics.md) is not in Y: it is a configured
// term. The oracle: Y pi(model's links) + I_a ddq == model::inverse_dynamics
// (tests/tools/lab_rigid_body_test.cpp).
// Not used in the cycle (no allocation, but not needed there).
#pragma once

#include "model/robot_model.hpp"

namespace ff::model {

inline constexpr int kLinkParams = 10;
using InertialRegressor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxJoints,
                                        kMaxJoints * kLinkParams>;
using LinkParams = Eigen::Matrix<double, kLinkParams, 1>;

// Y (n x 10 n) at one state. Gravity included unless with_gravity is false.
void inertial_regressor(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq, const VecJ& ddq,
                        InertialRegressor& Y, bool with_gravity = true) noexcept;

// Conversions between LinkInertia (mass, COM, inertia about the COM) and pi_i.
LinkParams link_params(const LinkInertia& l) noexcept;
// mass <= 0 gives a zero link (COM and inertia 0).
LinkInertia link_inertia(const LinkParams& pi) noexcept;

// Name of parameter k of pi_i ("m", "mcx", .., "Izz": the suffix of "link3.mcx").
const char* link_param_name(int k) noexcept;

}  // namespace ff::model
