#include "model/kinematics.hpp"

namespace ff::model {

void forward_kinematics(const Model& m, Workspace& ws, const VecJ& q) noexcept {
  Eigen::Isometry3d base_T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < m.joints(); ++i) {
    const JointModel& j = m.joint(i);
    // eq. (5): {i-1}_R_i = RotX(alpha) RotZ(theta), theta = offset + direction q (Table III)
    const double theta = j.theta_offset_rad + j.direction * q[i];
    const double c = std::cos(theta), s = std::sin(theta);
    Eigen::Matrix3d& R = ws.parent_R[i];
    R.col(0) = c * j.parent_R_fixed.col(0) + s * j.parent_R_fixed.col(1);
    R.col(1) = -s * j.parent_R_fixed.col(0) + c * j.parent_R_fixed.col(1);
    R.col(2) = j.parent_R_fixed.col(2);
    Eigen::Isometry3d parent_T = Eigen::Isometry3d::Identity();
    parent_T.linear() = R;
    parent_T.translation() = j.parent_p;  // eq. (6)
    base_T = base_T * parent_T;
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
