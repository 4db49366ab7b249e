#include "kdl_chain.hpp"

namespace ff::testing {

KDL::Chain to_kdl(const model::Model& m) {
  KDL::Chain chain;
  for (int i = 0; i < m.joints(); ++i) {
    const model::JointModel& j = m.joint(i);
    const model::LinkInertia& L = m.link(i);
    const Eigen::Matrix3d& R = j.parent_R_fixed;
    const KDL::Vector p(j.parent_p.x(), j.parent_p.y(), j.parent_p.z());
    const KDL::Vector axis(R(0, 2), R(1, 2), R(2, 2));
    const KDL::Rotation rot(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2));
    const auto& I = L.inertia_com_kg_m2;
    const KDL::RigidBodyInertia inertia(L.mass_kg, KDL::Vector(L.com_m.x(), L.com_m.y(), L.com_m.z()),
        KDL::RotationalInertia(I(0, 0), I(1, 1), I(2, 2), I(0, 1), I(0, 2), I(1, 2)));
    chain.addSegment(KDL::Segment(KDL::Joint(p, axis, KDL::Joint::RotAxis), KDL::Frame(rot, p), inertia));
  }
  return chain;
}

void to_kdl_joints(const model::Model& m, const model::VecJ& q, const model::VecJ& dq,
                   const model::VecJ& ddq, KDL::JntArray& th, KDL::JntArray& dth, KDL::JntArray& ddth) {
  for (int i = 0; i < m.joints(); ++i) {
    const model::JointModel& j = m.joint(i);
    th(i) = j.theta_offset_rad + j.direction * q[i];
    dth(i) = j.direction * dq[i];
    ddth(i) = j.direction * ddq[i];
  }
}

}  // namespace ff::testing
