// Orocos KDL as an independent reference (tests and benchmarks only). A modified-DH link
// maps to a KDL segment whose joint turns about the axis RotX(alpha) z through the origin
// P of eq. (6), with the tip frame [RotX(alpha), P] at zero angle; KDL's joint variable is
// theta = offset + direction q, so tau_q = direction * tau_theta.
#pragma once

#include "model/robot_model.hpp"

#include <kdl/chain.hpp>
#include <kdl/jntarray.hpp>

namespace ff::testing {

KDL::Chain to_kdl(const model::Model& m);
// q, dq, ddq in q coordinates -> KDL's theta coordinates.
void to_kdl_joints(const model::Model& m, const model::VecJ& q, const model::VecJ& dq,
                   const model::VecJ& ddq, KDL::JntArray& th, KDL::JntArray& dth, KDL::JntArray& ddth);

}  // namespace ff::testing
