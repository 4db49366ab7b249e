#include "model/kinematics.hpp"

namespace ff::model {

void forward_kinematics(const Model& m, Workspace& ws, const VecJ& q) noexcept {
  Eigen::Isometry3d base_T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < m.joints(); ++i) {
    const JointModel& j = m.joint(i);
    Eigen::Matrix3d& R = ws.parent_R[i];
    joint_rotation(j, q[i], R);
    // base_T_i = base_T_{i-1} [R, P] (eq. 4; P of eq. 6 does not depend on theta)
    base_T.translation() += base_T.linear() * j.parent_p;
    base_T.linear() = base_T.linear() * R;
    ws.base_T[i] = base_T;
  }
  ws.base_T_flange = base_T * m.last_T_flange();
  ws.base_T_tcp = ws.base_T_flange * m.flange_T_tcp();
}

void jacobian_at(const Model& m, const Workspace& ws, const Eigen::Vector3d& point_base,
                 int link, Mat6J& J) noexcept {
  J.setZero(6, m.joints());
  for (int j = 0; j <= link && j < m.joints(); ++j) {
    // Joint j turns link frame j about its own z axis (modified DH).
    const Eigen::Vector3d z = ws.base_T[j].linear().col(2) * m.joint(j).direction;
    const Eigen::Vector3d o = ws.base_T[j].translation();
    J.block<3, 1>(0, j) = z.cross(point_base - o);
    J.block<3, 1>(3, j) = z;
  }
}

void jacobian_tcp(const Model& m, Workspace& ws) noexcept {
  jacobian_at(m, ws, ws.base_T_tcp.translation(), m.joints() - 1, ws.J);
}

}  // namespace ff::model
