#include "tools/ffmodel/lab/convex_fit.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace ff::ffmodel {
namespace {

constexpr int kP = model::kLinkParams;
using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>;
using Vec10 = Eigen::Matrix<double, kP, 1>;
constexpr double kInf = std::numeric_limits<double>::infinity();

// J = sum_a pi_a E_a (J is linear in pi).
const std::array<Eigen::Matrix4d, kP>& pseudo_basis() {
  static const std::array<Eigen::Matrix4d, kP> E = [] {
    std::array<Eigen::Matrix4d, kP> e;
    for (int a = 0; a < kP; ++a) e[static_cast<std::size_t>(a)] = pseudo_inertia(model::LinkParams::Unit(a));
    return e;
  }();
  return E;
}

// The LMIs of a link: J[k:4, k:4] - r^2 m e_k e_k^T for k = 0..2 (r > 0), J alone (r = 0).
int lmi_count(const ConvexLink& l) { return l.min_thickness_m > 0.0 ? 3 : 1; }
Small lmi_matrix(const ConvexLink& l, const Vec10& th, int k) {
  const Eigen::Matrix4d J = pseudo_inertia(th);
  Small P = J.bottomRightCorner(4 - k, 4 - k);
  if (l.min_thickness_m > 0.0) P(0, 0) -= l.min_thickness_m * l.min_thickness_m * th[0];
  return P;
}
Small lmi_basis(const ConvexLink& l, int a, int k) {
  Small E = pseudo_basis()[static_cast<std::size_t>(a)].bottomRightCorner(4 - k, 4 - k);
  if (a == 0 && l.min_thickness_m > 0.0) E(0, 0) -= l.min_thickness_m * l.min_thickness_m;
  return E;
}
// The box rows: a^T th > 0 (lo_k m <= m c_k, m c_k <= hi_k m).
Vec10 box_row(const ConvexLink& l, int k, bool upper) {
  Vec10 a = Vec10::Zero();
  if (upper) {
    a[0] = l.com_hi_m[k];
    a[1 + k] = -1.0;
  } else {
    a[0] = -l.com_lo_m[k];
    a[1 + k] = 1.0;
  }
  return a;
}

double degree(const ConvexProblem& p) {
  double nu = 0.0;
  for (const auto& l : p.links) {
    for (int k = 0; k < lmi_count(l); ++k) nu += 4 - k;
    if (l.com_box) nu += 6;
  }
  for (const auto& b : p.bounds) nu += std::isfinite(b.lo) + std::isfinite(b.hi);
  return nu;
}

// phi(x) = -sum log det P - sum log s; +inf outside the interior.
double barrier(const ConvexProblem& p, const Eigen::VectorXd& x) {
  double phi = 0.0;
  for (const auto& l : p.links) {
    const Vec10 th = x.segment<kP>(l.first);
    for (int k = 0; k < lmi_count(l); ++k) {
      const Eigen::LLT<Small> llt(lmi_matrix(l, th, k));
      if (llt.info() != Eigen::Success) return kInf;
      const auto d = llt.matrixLLT().diagonal();
      if ((d.array() <= 0.0).any() || !d.allFinite()) return kInf;
      phi -= 2.0 * d.array().log().sum();
    }
    if (l.com_box)
      for (int k = 0; k < 3; ++k)
        for (bool up : {false, true}) {
          const double s = box_row(l, k, up).dot(th);
          if (!(s > 0.0)) return kInf;
          phi -= std::log(s);
        }
  }
  for (const auto& b : p.bounds) {
    const double v = x[b.index];
    if (std::isfinite(b.lo)) {
      if (!(v - b.lo > 0.0)) return kInf;
      phi -= std::log(v - b.lo);
    }
    if (std::isfinite(b.hi)) {
      if (!(b.hi - v > 0.0)) return kInf;
      phi -= std::log(b.hi - v);
    }
  }
  return phi;
}

// Square root of the barrier's second-order model at a strictly feasible x, in scaled units
// (column a times scale_a): rows W and right-hand sides w with W^T W = S hess(phi) S and
// W^T w = -S grad(phi). Per LMI P = L L^T: hess_ab = tr(P^-1 E_a P^-1 E_b) = svec(M_a).svec(M_b)
// and grad_a = -tr(M_a) = -svec(M_a).svec(1), M_a = L^-1 E_a L^-T; per slack s = a^T x: the row
// a^T / s, w = 1. Never the Hessian itself: near a binding constraint it holds entries ~1 / s^2
// beside O(1) ones, and its Cholesky factor would lose the latter (the tangential curvature).
struct Rows {
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic> W;
  Eigen::VectorXd w;
  int used = 0;
  void reset(int rows, int cols) {
    W.setZero(rows, cols);
    w.setZero(rows);
    used = 0;
  }
  template <class Row>
  void add(const Row& row, double rhs) {
    W.row(used) = row;
    w[used++] = rhs;
  }
};

int svec_size(int b) { return b * (b + 1) / 2; }
template <class M>
void svec_into(const M& A, Eigen::Ref<Eigen::VectorXd> out) {
  int r = 0;
  for (int i = 0; i < A.rows(); ++i)
    for (int j = i; j < A.cols(); ++j) out[r++] = (i == j ? 1.0 : std::sqrt(2.0)) * A(i, j);
}

// The link's rows (10 columns: its parameters, scaled by s10).
void link_rows(const ConvexLink& l, const Vec10& th, const Vec10& s10, Rows& rows) {
  for (int k = 0; k < lmi_count(l); ++k) {
    const int bsz = 4 - k, nv = svec_size(bsz);
    const Eigen::LLT<Small> llt(lmi_matrix(l, th, k));
    Eigen::MatrixXd Wk(nv, kP);
    for (int a = 0; a < kP; ++a) {
      const Small Y = llt.matrixL().solve(lmi_basis(l, a, k));
      const Small M = llt.matrixL().solve(Small(Y.transpose()));
      svec_into(M, Wk.col(a));
      Wk.col(a) *= s10[a];
    }
    Eigen::VectorXd one(nv);
    svec_into(Small::Identity(bsz, bsz), one);
    for (int r = 0; r < nv; ++r) rows.add(Wk.row(r), one[r]);
  }
  if (l.com_box)
    for (int k = 0; k < 3; ++k)
      for (bool up : {false, true}) {
        const Vec10 a = box_row(l, k, up);
        rows.add((a.cwiseProduct(s10) / a.dot(th)).transpose(), 1.0);
      }
}

}  // namespace

Eigen::Matrix4d pseudo_inertia(const model::LinkParams& p) noexcept {
  Eigen::Matrix3d I;
  I << p[4], p[5], p[6], p[5], p[7], p[8], p[6], p[8], p[9];
  Eigen::Matrix4d J;
  J.topLeftCorner<3, 3>() = 0.5 * I.trace() * Eigen::Matrix3d::Identity() - I;
  J.topRightCorner<3, 1>() = p.segment<3>(1);
  J.bottomLeftCorner<1, 3>() = p.segment<3>(1).transpose();
  J(3, 3) = p[0];
  return J;
}

model::LinkParams params_of_pseudo_inertia(const Eigen::Matrix4d& J) noexcept {
  const Eigen::Matrix3d S = J.topLeftCorner<3, 3>();
  const Eigen::Matrix3d I = S.trace() * Eigen::Matrix3d::Identity() - S;
  model::LinkParams p;
  p << J(3, 3), J(0, 3), J(1, 3), J(2, 3), I(0, 0), I(0, 1), I(0, 2), I(1, 1), I(1, 2), I(2, 2);
  return p;
}

double convex_cost(const ConvexProblem& p, const Eigen::VectorXd& x) {
  return (p.R * x - p.z).squaredNorm() + p.rho2 + p.lambda * (x - p.x0).cwiseQuotient(p.scale).squaredNorm();
}

bool strictly_feasible(const ConvexProblem& p, const Eigen::VectorXd& x) { return std::isfinite(barrier(p, x)); }

Eigen::VectorXd feasible_start(const ConvexProblem& p, const Eigen::VectorXd& hint) {
  Eigen::VectorXd x = hint;
  for (const auto& l : p.links) {
    const Vec10 th = hint.segment<kP>(l.first);
    double m = th[0] > 0.0 ? th[0] : p.scale[l.first];
    Eigen::Vector3d c = th[0] > 0.0 ? Eigen::Vector3d(th.segment<3>(1) / th[0]) : Eigen::Vector3d::Zero();
    double floor = 2.25 * l.min_thickness_m * l.min_thickness_m;
    if (l.com_box) {
      const Eigen::Vector3d w = l.com_hi_m - l.com_lo_m;
      c = c.cwiseMax(l.com_lo_m + 0.05 * w).cwiseMin(l.com_hi_m - 0.05 * w);
      floor = std::max(floor, 1e-6 * 0.25 * w.squaredNorm());
    }
    floor = std::max(floor, 1e-12);
    // Covariance of the mass about the COM: J's 3 x 3 block less m c c^T (hint's COM), over m.
    const Eigen::Matrix4d J = pseudo_inertia(th);
    Eigen::Matrix3d C = th[0] > 0.0 ? Eigen::Matrix3d((J.topLeftCorner<3, 3>() - th.segment<3>(1) * th.segment<3>(1).transpose() / th[0]) / th[0])
                                    : Eigen::Matrix3d::Zero();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
    C = es.eigenvectors() * es.eigenvalues().cwiseMax(floor).asDiagonal() * es.eigenvectors().transpose();
    Eigen::Matrix4d Jn;
    Jn.topLeftCorner<3, 3>() = m * (C + c * c.transpose());
    Jn.topRightCorner<3, 1>() = m * c;
    Jn.bottomLeftCorner<1, 3>() = m * c.transpose();
    Jn(3, 3) = m;
    x.segment<kP>(l.first) = params_of_pseudo_inertia(Jn);
  }
  for (const auto& b : p.bounds) {
    double& v = x[b.index];
    if (std::isfinite(b.lo) && std::isfinite(b.hi)) {
      const double w = b.hi - b.lo;
      v = std::clamp(v, b.lo + 0.01 * w, b.hi - 0.01 * w);
    } else if (std::isfinite(b.lo)) {
      v = std::max(v, b.lo + 0.01 * p.scale[b.index]);
    } else if (std::isfinite(b.hi)) {
      v = std::min(v, b.hi - 0.01 * p.scale[b.index]);
    }
  }
  return x;
}

ConvexResult solve_convex(const ConvexProblem& p, const Eigen::VectorXd& start, const ConvexOptions& o) {
  const int n = static_cast<int>(p.x0.size());
  ConvexResult res;
  res.barrier_degree = degree(p);
  Eigen::VectorXd x = strictly_feasible(p, start) ? start : feasible_start(p, start);
  const Eigen::VectorXd& S = p.scale;
  const Eigen::VectorXd inv_s2 = S.cwiseInverse().cwiseAbs2();
  const Eigen::MatrixXd RS = p.R * S.asDiagonal();  // the Newton step in scaled units x = S y
  const double nu = std::max(res.barrier_degree, 1.0);
  // t0: the duality gap nu / t0 about f's excess at the start (Boyd & Vandenberghe 11.3.1), and
  // at least 1 / (2 kappa), kappa = f's smallest curvature in scaled units (sigma_min(R S)^2 +
  // lambda): t f then grows by >= d^2 along any direction d (scaled), so the first centre lies
  // within ~sqrt(nu) scale units of the start. Without it the barrier alone, which decreases
  // without bound along the PSD cone's rays, runs the first centres off along the directions
  // only the prior holds (the non-identifiable ones: kappa = lambda there).
  double t = nu / std::max(convex_cost(p, x) - p.rho2, o.gap_tol);
  {
    const Eigen::VectorXd sv = Eigen::BDCSVD<Eigen::MatrixXd>(RS).singularValues();
    const double kappa = (sv.size() >= n ? sv[n - 1] * sv[n - 1] : 0.0) + p.lambda;
    if (kappa > 0.0) t = std::max(t, 0.5 / kappa);
  }
  const double t_final = nu / o.gap_tol;  // nu / t_final = gap_tol (up to rounding: compare t, not the gap)
  t = std::min(t, t_final);
  double phi = barrier(p, x);
  // Groups of columns whose barrier rows couple only them: each link, each other parameter.
  std::vector<int> group_of(static_cast<std::size_t>(n), -1);
  for (std::size_t i = 0; i < p.links.size(); ++i)
    for (int a = 0; a < kP; ++a) group_of[static_cast<std::size_t>(p.links[i].first + a)] = static_cast<int>(i);
  std::vector<std::vector<const ConvexBound*>> bounds_of(static_cast<std::size_t>(n));
  for (const auto& bd : p.bounds) bounds_of[static_cast<std::size_t>(bd.index)].push_back(&bd);
  Eigen::MatrixXd A(n + RS.rows(), n);
  Eigen::VectorXd b(n + RS.rows()), Gs(n);
  Rows rows;
  // One group's rows: its barrier rows, its bounds' rows, and per column the prior's row
  // sqrt(2 t lambda) with the regularisation 1e-7 (positive definite when a parameter has
  // neither bound nor prior). QR'd into the group's block of T (A = [T; sqrt(2t) R S]).
  auto add_group = [&](int first, int cols, const ConvexLink* link, double tt) {
    const int lmi_rows = link ? (link->min_thickness_m > 0.0 ? 19 : 10) + (link->com_box ? 6 : 0) : 0;
    int bound_rows = 0;
    for (int c = 0; c < cols; ++c) bound_rows += 2 * static_cast<int>(bounds_of[static_cast<std::size_t>(first + c)].size());
    rows.reset(lmi_rows + bound_rows + cols, cols);
    if (link) link_rows(*link, x.segment<kP>(first), S.segment<kP>(first), rows);
    for (int c = 0; c < cols; ++c) {
      const int k = first + c;
      for (const ConvexBound* bd : bounds_of[static_cast<std::size_t>(k)]) {
        Eigen::RowVectorXd e = Eigen::RowVectorXd::Zero(cols);
        if (std::isfinite(bd->lo)) {
          e[c] = S[k] / (x[k] - bd->lo);
          rows.add(e, 1.0);
        }
        if (std::isfinite(bd->hi)) {
          e[c] = -S[k] / (bd->hi - x[k]);
          rows.add(e, 1.0);
        }
      }
      const double pw = std::sqrt(2.0 * tt * p.lambda + 1e-14);
      Eigen::RowVectorXd e = Eigen::RowVectorXd::Zero(cols);
      e[c] = pw;
      rows.add(e, -2.0 * tt * p.lambda * (x[k] - p.x0[k]) / S[k] / pw);
    }
    const auto W = rows.W.topRows(rows.used);
    const auto w = rows.w.head(rows.used);
    Gs.segment(first, cols) = -(W.transpose() * w);
    const Eigen::HouseholderQR<Eigen::MatrixXd> qr(W);
    A.block(first, first, cols, cols) = qr.matrixQR().topRows(cols).triangularView<Eigen::Upper>();
    b.segment(first, cols) = (qr.householderQ().transpose() * w).head(cols);
  };
  for (;;) {
    // Centring: damped Newton on t f + phi.
    double dec2 = kInf;
    int stall = 0;
    for (; res.newton_steps < o.max_newton; ++res.newton_steps) {
      const Eigen::VectorXd r = p.R * x - p.z;
      const Eigen::VectorXd gf = 2.0 * (p.R.transpose() * r) + 2.0 * p.lambda * inv_s2.cwiseProduct(x - p.x0);
      // The Newton step as the least-squares solution of A dy = b, A^T A = S (t hess f +
      // hess phi) S + 1e-14, A^T b = -S G: T's groups on top (their rows are the heavy ones near
      // a binding constraint), then sqrt(2t) R S.
      A.topRows(n).setZero();
      for (std::size_t i = 0; i < p.links.size(); ++i) add_group(p.links[i].first, kP, &p.links[i], t);
      for (int k = 0; k < n; ++k)
        if (group_of[static_cast<std::size_t>(k)] < 0) add_group(k, 1, nullptr, t);
      const double st = std::sqrt(2.0 * t);
      A.bottomRows(RS.rows()) = st * RS;
      b.tail(RS.rows()) = -st * r;
      Gs += 2.0 * t * (RS.transpose() * r);
      const Eigen::VectorXd dy = A.householderQr().solve(b);
      const Eigen::VectorXd dx = S.cwiseProduct(dy);
      const double gd = Gs.dot(dy);
      const double prev = dec2;
      dec2 = -gd;
      if (!(dec2 > 2.0 * o.newton_tol)) break;
      // Small and no longer falling quadratically: the rounding floor of t f's gradient (t f's
      // rounding reaches O(1) when nu / t nears 1e-14 |f|): at once below 2e-3, after 5 steps
      // in a row within the region of quadratic convergence (decrement^2 <= 0.25).
      const bool stalled = dec2 <= 0.25 && dec2 > 0.25 * prev;
      stall = stalled ? stall + 1 : 0;
      if ((stalled && dec2 <= 2e-3) || stall >= 5) break;
      // Backtracking (Armijo, alpha 0.25, beta 0.5), strictly feasible; f's change exactly:
      // f(x + s d) - f(x) = s gf.d + s^2 (|R d|^2 + lambda |d ./ scale|^2).
      const double q = (p.R * dx).squaredNorm() + p.lambda * dx.cwiseQuotient(S).squaredNorm();
      const double gfd = gf.dot(dx);
      double s = 1.0;
      bool accepted = false;
      for (int k = 0; k < 60; ++k, s *= 0.5) {
        const Eigen::VectorXd xn = x + s * dx;
        const double pn = barrier(p, xn);
        if (!std::isfinite(pn)) continue;
        const double dphi = t * (s * gfd + s * s * q) + (pn - phi);
        if (dphi <= 0.25 * s * gd) {
          x = xn;
          phi = pn;
          accepted = true;
          break;
        }
      }
      if (!accepted) break;  // no decrease representable: the centre within rounding
    }
    ++res.centrings;
    res.newton_decrement2 = dec2;
    res.gap = nu / t;
    const bool broken = !std::isfinite(dec2) && dec2 != kInf;
    if (t >= t_final || res.newton_steps >= o.max_newton || broken) {
      // Converged: the gap reached, the last centring within the region of quadratic
      // convergence (there f(x) - f* <= (nu + decrement^2) / t).
      res.converged = t >= t_final && dec2 <= 0.25;
      break;
    }
    t = std::min(t * o.t_factor, t_final);
    phi = barrier(p, x);
  }
  res.x = x;
  res.cost = convex_cost(p, x);
  return res;
}

}  // namespace ff::ffmodel
