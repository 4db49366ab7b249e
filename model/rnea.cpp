#include "model/rnea.hpp"

#include "model/cpu_dispatch.hpp"
#include "model/kinematics.hpp"

namespace ff::model {
namespace {

const Eigen::Vector3d kZ = Eigen::Vector3d::UnitZ();

// Orientation part of forward kinematics only: {i-1}_R_i (enough for the recursion).
FF_HOT_CLONES void joint_rotations(const Model& m, Workspace& ws, const VecJ& q) noexcept {
  for (int i = 0; i < m.joints(); ++i) joint_rotation(m.joint(i), q[i], ws.parent_R[i]);
}

// Outward recursion (Craig 6.45-6.49) for given velocities, then the inward one
// (6.50-6.52). `with_velocity` false skips the w, dw terms (they are zero).
FF_HOT_CLONES void rnea(const Model& m, Workspace& ws, const VecJ* dq, const VecJ* ddq, bool with_gravity) noexcept {
  const int n = m.joints();
  Eigen::Vector3d w = Eigen::Vector3d::Zero(), dw = Eigen::Vector3d::Zero();
  // Gravity enters as an upward acceleration of the base (Craig 6.5, "dv0 = -g").
  Eigen::Vector3d dv = with_gravity ? Eigen::Vector3d(-m.gravity()) : Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    const JointModel& j = m.joint(i);
    const auto Rt = ws.parent_R[i].transpose();  // {i}_R_{i-1}
    const Eigen::Vector3d& p = j.parent_p;                     // {i-1}_P_i
    const LinkInertia& L = m.link(i);
    if (dq != nullptr) {
      const double dth = j.direction * (*dq)[i];
      const double ddth = ddq ? j.direction * (*ddq)[i] : 0.0;
      const Eigen::Vector3d w_prev = Rt * w;
      dv = Rt * (dw.cross(p) + w.cross(w.cross(p)) + dv);  // 6.47
      // 6.46: dw = R dw + (R w) x (dth z) + ddth z; (a x z) = (a_y, -a_x, 0)
      dw = Rt * dw;
      dw.x() += dth * w_prev.y();
      dw.y() -= dth * w_prev.x();
      dw.z() += ddth;
      w = w_prev;  // 6.45
      w.z() += dth;
      // 6.48-6.49 with the first moment m c: F = m dv + dw x mc + w x (w x mc)
      const Eigen::Vector3d& mc = L.first_moment;
      ws.f[i] = L.mass_kg * dv + dw.cross(mc) + w.cross(w.cross(mc));
      ws.n_moment[i] = L.inertia_com_kg_m2 * dw + w.cross(L.inertia_com_kg_m2 * w);
    } else {
      dv = Rt * dv;
      ws.f[i] = L.mass_kg * dv;
      ws.n_moment[i].setZero();
    }
    ws.w[i] = w;
    ws.dw[i] = dw;
    ws.dv[i] = dv;
  }
  ws.tau.resize(n);
  for (int i = n - 1; i >= 0; --i) {
    const LinkInertia& L = m.link(i);
    const Eigen::Vector3d F = ws.f[i];
    Eigen::Vector3d nn = ws.n_moment[i] + L.com_m.cross(F);
    if (i + 1 < n) {
      const Eigen::Vector3d Rf = ws.parent_R[i + 1] * ws.f[i + 1];
      nn += ws.parent_R[i + 1] * ws.n_moment[i + 1] + m.joint(i + 1).parent_p.cross(Rf);  // 6.51
      ws.f[i] = F + Rf;                                                                   // 6.50
    }
    ws.n_moment[i] = nn;
    ws.tau[i] = m.joint(i).direction * nn.z();  // 6.52, about q = torque about theta times direction
    if (ddq != nullptr) ws.tau[i] += m.joint(i).armature_kg_m2 * (*ddq)[i];  // armature I_a ddq
  }
}

}  // namespace

void inverse_dynamics(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq,
                      const VecJ& ddq, bool with_gravity) noexcept {
  joint_rotations(m, ws, q);
  rnea(m, ws, &dq, &ddq, with_gravity);
}

void gravity_torque(const Model& m, Workspace& ws, const VecJ& q) noexcept {
  joint_rotations(m, ws, q);
  rnea(m, ws, nullptr, nullptr, true);
}

void gravity_torque_after_fk(const Model& m, Workspace& ws) noexcept { rnea(m, ws, nullptr, nullptr, true); }

void coriolis_torque(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq) noexcept {
  joint_rotations(m, ws, q);
  rnea(m, ws, &dq, nullptr, false);
}

void mass_matrix(const Model& m, Workspace& ws, const VecJ& q) noexcept {
  forward_kinematics(m, ws, q);
  const int n = m.joints();
  ws.M.setZero(n, n);
  Mat6J J;
  for (int i = 0; i < n; ++i) {
    const LinkInertia& L = m.link(i);
    const Eigen::Matrix3d& R = ws.base_T[i].linear();
    jacobian_at(m, ws, ws.base_T[i] * L.com_m, i, J);
    const Eigen::Matrix3d I_base = R * L.inertia_com_kg_m2 * R.transpose();
    const auto Jv = J.topRows<3>();
    const auto Jw = J.bottomRows<3>();
    ws.M.noalias() += L.mass_kg * Jv.transpose() * Jv;
    ws.M.noalias() += Jw.transpose() * I_base * Jw;
    ws.M(i, i) += m.joint(i).armature_kg_m2;  // the rotors (armature), docs/physics.md
  }
}

void forward_dynamics(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq,
                      const VecJ& tau, VecJ& ddq) noexcept {
  mass_matrix(m, ws, q);
  joint_rotations(m, ws, q);
  rnea(m, ws, &dq, nullptr, true);  // ws.tau = C dq + G
  ws.llt.compute(ws.M);
  ddq = tau - ws.tau;
  ws.llt.solveInPlace(ddq);
}

void payload_regressor(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq,
                       const VecJ& ddq, PayloadRegressor& Y) noexcept {
  const int n = m.joints();
  inverse_dynamics(m, ws, q, dq, ddq, true);  // fills w, dw, dv of every link
  forward_kinematics(m, ws, q);
  // Flange motion from the last link's (Craig 6.47 once more, fixed transform).
  const Eigen::Matrix3d Rnf = m.last_T_flange().linear();
  const Eigen::Vector3d pnf = m.last_T_flange().translation();
  const Eigen::Vector3d& wn = ws.w[n - 1];
  const Eigen::Vector3d& dwn = ws.dw[n - 1];
  const Eigen::Vector3d w = Rnf.transpose() * wn;
  const Eigen::Vector3d dw = Rnf.transpose() * dwn;
  const Eigen::Vector3d dv = Rnf.transpose() * (ws.dv[n - 1] + dwn.cross(pnf) + wn.cross(wn.cross(pnf)));
  Mat6J J;
  jacobian_at(m, ws, ws.base_T_flange.translation(), n - 1, J);
  const Eigen::Matrix3d R = ws.base_T_flange.linear();
  Y.setZero(n, kPayloadParams);
  // Wrench the flange exerts on the payload, per unit parameter (Newton-Euler about the
  // flange origin): f = m dv + dw x mc + w x (w x mc), n = I_O dw + w x I_O w + mc x dv.
  for (int k = 0; k < kPayloadParams; ++k) {
    double mass = 0.0;
    Eigen::Vector3d mc = Eigen::Vector3d::Zero();
    Eigen::Matrix3d I = Eigen::Matrix3d::Zero();
    switch (k) {
      case 0: mass = 1.0; break;
      case 1: case 2: case 3: mc[k - 1] = 1.0; break;
      case 4: I(0, 0) = 1.0; break;
      case 5: I(0, 1) = I(1, 0) = 1.0; break;
      case 6: I(0, 2) = I(2, 0) = 1.0; break;
      case 7: I(1, 1) = 1.0; break;
      case 8: I(1, 2) = I(2, 1) = 1.0; break;
      default: I(2, 2) = 1.0; break;
    }
    const Eigen::Vector3d f = mass * dv + dw.cross(mc) + w.cross(w.cross(mc));
    const Eigen::Vector3d nm = I * dw + w.cross(I * w) + mc.cross(dv);
    Eigen::Matrix<double, 6, 1> wrench;
    wrench << R * f, R * nm;
    Y.col(k) = J.transpose() * wrench;
  }
}

double potential_energy(const Model& m, Workspace& ws, const VecJ& q) noexcept {
  forward_kinematics(m, ws, q);
  double pe = 0.0;
  for (int i = 0; i < m.joints(); ++i)
    pe -= m.link(i).mass_kg * m.gravity().dot(ws.base_T[i] * m.link(i).com_m);
  return pe;
}

double kinetic_energy(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq) noexcept {
  mass_matrix(m, ws, q);
  return 0.5 * dq.dot(ws.M * dq);
}

}  // namespace ff::model
