// Convex physical fit of inertial parameters (docs/lab-effects.md "Rigid-body identification";
// Wensing, Kim & Slotine 2017, docs/sources.md). Not RT.
//
// The inertial parameters of a link, pi = [m, m c (3), I_O (6)] (model::LinkParams, inertia
// about the link frame origin), enter its 4x4 pseudo-inertia linearly:
//     J(pi) = [0.5 tr(I_O) 1 - I_O, m c; m c^T, m]  (= the mass distribution's second moments
//     [int x x^T dm, int x dm; int x^T dm, int dm]),
// and the link is physically consistent (m > 0, inertia about the COM positive definite and
// obeying the triangle inequalities) exactly when J is positive definite. So the weighted least
// squares over pi under these constraints is a convex problem:
//     minimise f(x) = |R x - z|^2 + lambda |(x - x0) ./ scale|^2 + rho2
//     subject to, per link (ConvexLink):
//       thickness:  the Cholesky pivots of J = U U^T (U upper triangular, from the bottom row
//                   up) at least r^2 m: the nested LMIs  J[k:4, k:4] - r^2 m e_k e_k^T >= 0,
//                   k = 0, 1, 2 (r = 0: J > 0 alone). r is the "no link flatter than r" floor
//                   of the former log-Cholesky coordinates (e^d_k >= r, U = sqrt(m) [e^d ...]);
//       COM box:    lo_k m <= m c_k <= hi_k m, linear in (m, m c) (m > 0 follows);
//     and bounds lo < x_k < hi on single parameters (ConvexBound).
// Solver: the barrier method (Boyd & Vandenberghe, Convex Optimization, sec. 11.3): minimise
// t f(x) + phi(x), phi = -sum log det of the LMIs - sum log of the linear slacks, by damped
// Newton (backtracking line search that keeps every iterate strictly feasible), for t growing
// by t_factor. Each Newton step is the least-squares solution, by Householder QR, of the
// stacked square roots [barrier and prior rows; sqrt(2t) R] (scaled by `scale`), never the
// normal equations: R's null space (the non-identifiable directions) must not drown the small
// prior in rounding, nor a binding constraint's 1 / s^2 the curvature along it. Stopping criterion: at the centre of t the
// matrices Z = P^-1 / t (per LMI P) and the multipliers 1 / (t s) (per slack s) are dual
// feasible with the duality gap nu / t (nu = the sum of the LMI sizes and the slack count),
// so f(x) - f* <= nu / t: the outer loop stops when nu / t <= gap_tol; each centring stops when
// half the squared Newton decrement (the suboptimality of the centring, in t f + phi) is
// <= newton_tol, or stops falling 4x a step (at <= 1e-3 at once, at <= 0.125 after 5 such
// steps: quadratic convergence ended at the rounding floor of t f's gradient, where nu / t nears
// 1e-14 |f|). Converged: the gap reached with the last decrement^2 <= 0.25 (quadratic region:
// f(x) - f* <= (nu + decrement^2) / t). Deterministic (no randomness, fixed operation order).
#pragma once

#include "model/inertial_regressor.hpp"

#include <Eigen/Dense>
#include <limits>
#include <vector>

namespace ff::ffmodel {

// The pseudo-inertia of pi and back (linear, one-to-one).
Eigen::Matrix4d pseudo_inertia(const model::LinkParams& pi) noexcept;
model::LinkParams params_of_pseudo_inertia(const Eigen::Matrix4d& J) noexcept;

struct ConvexLink {
  int first = 0;                // index of the link's m in x (model::LinkParams order from there; links disjoint)
  double min_thickness_m = 0.0;  // r of the thickness LMIs
  bool com_box = false;
  Eigen::Vector3d com_lo_m = Eigen::Vector3d::Zero(), com_hi_m = Eigen::Vector3d::Zero();
};

struct ConvexBound {
  int index = 0;
  double lo = -std::numeric_limits<double>::infinity(), hi = std::numeric_limits<double>::infinity();
};

struct ConvexProblem {
  Eigen::MatrixXd R;  // p columns (any number of rows; rigid_body passes its p x p factor)
  Eigen::VectorXd z;
  double rho2 = 0.0;  // the residual R cannot reach (constant)
  double lambda = 0.0;
  Eigen::VectorXd x0, scale;  // prior and its scales (scale > 0)
  std::vector<ConvexLink> links;
  std::vector<ConvexBound> bounds;
};

struct ConvexOptions {
  double gap_tol = 1e-6;     // stop when nu / t <= gap_tol (f's units)
  double newton_tol = 1e-6;  // centring: lambda_N^2 / 2 <= newton_tol (or stalled, below)
  double t_factor = 20.0;
  int max_newton = 1000;     // Newton steps in all
};

struct ConvexResult {
  Eigen::VectorXd x;
  bool converged = false;  // gap <= gap_tol, the last centring's decrement^2 <= 0.25
  int newton_steps = 0, centrings = 0;
  double cost = 0.0;              // f(x)
  double gap = 0.0;               // nu / t at the end: f(x) - f* <= gap (at an exact centre)
  double newton_decrement2 = 0.0;  // lambda_N^2 of the last centring step
  double barrier_degree = 0.0;     // nu
};

double convex_cost(const ConvexProblem& p, const Eigen::VectorXd& x);
// Every LMI positive definite and every slack > 0.
bool strictly_feasible(const ConvexProblem& p, const Eigen::VectorXd& x);
// A strictly feasible point near `hint`: each link's COM pulled 5 % of the box inside it, its
// mass kept (scale's where hint's is <= 0), the covariance of its mass about the COM with its
// eigenvalues raised to >= (1.5 r)^2 (and 1e-6 of the box's half-diagonal squared); each bounded
// parameter at least 1 % of its interval (or of its scale, one-sided) inside.
Eigen::VectorXd feasible_start(const ConvexProblem& p, const Eigen::VectorXd& hint);
// From a strictly feasible start (else feasible_start(start) is used).
ConvexResult solve_convex(const ConvexProblem& p, const Eigen::VectorXd& start, const ConvexOptions& o);

}  // namespace ff::ffmodel
