#include "model/inertial_regressor.hpp"

#include "model/rnea.hpp"

namespace ff::model {
namespace {

// I_O as a symmetric matrix from pi[4..9].
Eigen::Matrix3d inertia_of(const LinkParams& p) {
  Eigen::Matrix3d I;
  I << p[4], p[5], p[6], p[5], p[7], p[8], p[6], p[8], p[9];
  return I;
}

// (|c|^2 1 - c c^T) scaled by m: the parallel-axis term.
Eigen::Matrix3d shift(double mass, const Eigen::Vector3d& c) {
  return mass * (c.squaredNorm() * Eigen::Matrix3d::Identity() - c * c.transpose());
}

}  // namespace

void inertial_regressor(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq, const VecJ& ddq,
                        InertialRegressor& Y, bool with_gravity) noexcept {
  const int n = m.joints();
  inverse_dynamics(m, ws, q, dq, ddq, with_gravity);  // w, dw, dv of every link frame; parent_R
  Y.setZero(n, n * kLinkParams);
  Eigen::Matrix<double, 6, kLinkParams> A;  // wrench [f; n_O] per unit parameter
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d& w = ws.w[i];
    const Eigen::Vector3d& dw = ws.dw[i];
    const Eigen::Vector3d& dv = ws.dv[i];
    A.setZero();
    A.block<3, 1>(0, 0) = dv;  // m
    for (int k = 0; k < 3; ++k) {  // m c_k: f = dw x e_k + w x (w x e_k), n = e_k x dv
      const Eigen::Vector3d e = Eigen::Vector3d::Unit(k);
      A.block<3, 1>(0, 1 + k) = dw.cross(e) + w.cross(w.cross(e));
      A.block<3, 1>(3, 1 + k) = e.cross(dv);
    }
    // n = I dw + w x (I w) for the six entries of I (xx, xy, xz, yy, yz, zz).
    const int ij[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};
    for (int k = 0; k < 6; ++k) {
      Eigen::Matrix3d E = Eigen::Matrix3d::Zero();
      E(ij[k][0], ij[k][1]) = E(ij[k][1], ij[k][0]) = 1.0;
      A.block<3, 1>(3, 4 + k) = E * dw + w.cross(E * w);
    }
    // Move the wrench inward frame by frame (Craig 6.50-6.51) and read the joint torques.
    for (int j = i; j >= 0; --j) {
      Y.block(j, i * kLinkParams, 1, kLinkParams) = m.joint(j).direction * A.row(5);
      if (j == 0) break;
      const Eigen::Matrix3d& R = ws.parent_R[j];  // {j-1}_R_j
      const Eigen::Vector3d& p = m.joint(j).parent_p;
      for (int c = 0; c < kLinkParams; ++c) {
        const Eigen::Vector3d f = R * A.block<3, 1>(0, c);
        const Eigen::Vector3d nn = R * A.block<3, 1>(3, c) + p.cross(f);
        A.block<3, 1>(0, c) = f;
        A.block<3, 1>(3, c) = nn;
      }
    }
  }
}

LinkParams link_params(const LinkInertia& l) noexcept {
  LinkParams p;
  const Eigen::Matrix3d I = l.inertia_com_kg_m2 + shift(l.mass_kg, l.com_m);
  p << l.mass_kg, l.mass_kg * l.com_m.x(), l.mass_kg * l.com_m.y(), l.mass_kg * l.com_m.z(), I(0, 0), I(0, 1),
      I(0, 2), I(1, 1), I(1, 2), I(2, 2);
  return p;
}

LinkInertia link_inertia(const LinkParams& p) noexcept {
  LinkInertia l;
  if (!(p[0] > 0.0)) return l;
  l.mass_kg = p[0];
  l.com_m = p.segment<3>(1) / p[0];
  l.inertia_com_kg_m2 = inertia_of(p) - shift(l.mass_kg, l.com_m);
  l.first_moment = l.mass_kg * l.com_m;
  return l;
}

const char* link_param_name(int k) noexcept {
  static const char* kNames[kLinkParams] = {"m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz"};
  return k >= 0 && k < kLinkParams ? kNames[k] : "?";
}

}  // namespace ff::model
