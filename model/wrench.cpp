#include "model/wrench.hpp"

#include "model/kinematics.hpp"

#include <Eigen/Eigenvalues>

#include <cmath>
#include <limits>

namespace ff::model {

void wrench_map(const Model& m, Workspace& ws, const VecJ& q, WrenchPoint point, const WrenchSettings& s,
                WrenchMap& out) noexcept {
  const int n = m.joints();
  forward_kinematics(m, ws, q);
  const Eigen::Vector3d p = point == WrenchPoint::tcp ? ws.base_T_tcp.translation()
                                                      : ws.base_T_flange.translation();
  jacobian_at(m, ws, p, n - 1, ws.J);
  const Eigen::Matrix<double, 6, 6> JJt = ws.J * ws.J.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(JJt);
  const Vec6 ev = eig.eigenvalues().cwiseMax(0.0);  // ascending: s_i^2
  const double s_min = std::sqrt(ev[0]), s_max = std::sqrt(ev[5]);
  out.condition = s_min > 0.0 ? s_max / s_min : std::numeric_limits<double>::infinity();
  double lambda2 = 0.0;
  const double s0 = s_max / s.condition_threshold, lambda_max = s.damping_max_ratio * s_max;
  if (s_min < s0) {
    const double r = s_min / s0;
    lambda2 = (1.0 - r * r) * lambda_max * lambda_max;
  }
  out.damping = std::sqrt(lambda2);
  // A = V diag(1 / (s^2 + lambda^2)) V^T J; a zero pivot (rank-deficient, no damping
  // configured) gets no component.
  Vec6 inv;
  for (int i = 0; i < 6; ++i) {
    const double d = ev[i] + lambda2;
    inv[i] = d > 1e-12 * (ev[5] + 1e-300) ? 1.0 / d : 0.0;
  }
  const Eigen::Matrix<double, 6, 6> V = eig.eigenvectors();
  const Eigen::Matrix<double, 6, 6> P = V * inv.asDiagonal() * V.transpose();
  out.A.resize(6, n);
  out.A.noalias() = P * ws.J;
}

void apply_wrench_map(const WrenchMap& map, const VecJ& tau_ext_Nm, const VecJ& band_Nm,
                      WrenchEstimate& out) noexcept {
  out.condition = map.condition;
  out.damping = map.damping;
  out.wrench.noalias() = map.A * tau_ext_Nm;
  out.band.noalias() = map.A.cwiseAbs() * band_Nm;
}

void wrench_from_joint_torque(const Model& m, Workspace& ws, const VecJ& q, const VecJ& tau_ext_Nm,
                              const VecJ& band_Nm, WrenchPoint point, const WrenchSettings& s,
                              WrenchEstimate& out) noexcept {
  WrenchMap map;
  wrench_map(m, ws, q, point, s, map);
  apply_wrench_map(map, tau_ext_Nm, band_Nm, out);
}


}  // namespace ff::model
