// The convex physical fit (tools/ffmodel/lab/convex_fit.hpp) on problems whose constrained
// optimum is known independently:
//  - a pseudo-inertia target outside the PSD cone, cost |J(x) - J_target|_F^2: the optimum is
//    J_target with its negative eigenvalues clipped to 0 (the Frobenius projection onto the
//    cone); the solution lies on the cone's boundary and satisfies the KKT conditions (the
//    multiplier Z = grad_J f = 2 (J - J_target) is PSD and complementary, tr(Z J) = 0);
//  - a feasible truth, noise-free data: recovered to rounding, the prior and the barrier
//    notwithstanding;
//  - a bound and a COM box that bind: the solution on the bound / the box face;
//  - the thickness LMIs hold at the solution, and the solve is deterministic.
#include "tools/ffmodel/lab/convex_fit.hpp"

#include "model/inertial_regressor.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace {

using namespace ff;
using ffmodel::ConvexBound;
using ffmodel::ConvexLink;
using ffmodel::ConvexOptions;
using ffmodel::ConvexProblem;

// The 10 x 10 map x -> svec(J(x)) (upper triangle, off-diagonals x sqrt 2): |svec A|^2 = |A|_F^2.
Eigen::MatrixXd svec_map() {
  Eigen::MatrixXd R(10, 10);
  for (int a = 0; a < 10; ++a) {
    const Eigen::Matrix4d E = ffmodel::pseudo_inertia(model::LinkParams::Unit(a));
    int r = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i; j < 4; ++j) R(r++, a) = (i == j ? 1.0 : std::sqrt(2.0)) * E(i, j);
  }
  return R;
}
Eigen::VectorXd svec(const Eigen::Matrix4d& A) {
  Eigen::VectorXd v(10);
  int r = 0;
  for (int i = 0; i < 4; ++i)
    for (int j = i; j < 4; ++j) v[r++] = (i == j ? 1.0 : std::sqrt(2.0)) * A(i, j);
  return v;
}

Eigen::Matrix4d random_rotation(unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  Eigen::Matrix4d G;
  for (int i = 0; i < 16; ++i) G(i / 4, i % 4) = nd(rng);
  return Eigen::HouseholderQR<Eigen::Matrix4d>(G).householderQ();
}

TEST(ConvexFit, target_outside_the_cone_gives_its_projection_on_the_boundary_with_kkt) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const Eigen::Matrix4d V = random_rotation(seed);
    const Eigen::Vector4d ev(-0.3 * seed, 0.5, 1.0, 2.0);  // one negative eigenvalue
    const Eigen::Matrix4d Jt = V * ev.asDiagonal() * V.transpose();
    const Eigen::Matrix4d Jclip = V * ev.cwiseMax(0.0).asDiagonal() * V.transpose();
    ConvexProblem p;
    p.R = svec_map();
    p.z = svec(Jt);
    p.x0 = Eigen::VectorXd::Zero(10);
    p.scale = Eigen::VectorXd::Ones(10);
    p.links.push_back(ConvexLink{});
    ConvexOptions o;
    o.gap_tol = 1e-12;
    const auto r = ffmodel::solve_convex(p, Eigen::VectorXd::Zero(10), o);
    ASSERT_TRUE(r.converged) << seed;
    EXPECT_LE(r.gap, 1e-12 * (1.0 + 1e-12));
    const Eigen::Matrix4d J = ffmodel::pseudo_inertia(r.x);
    EXPECT_LT((J - Jclip).norm(), 1e-5) << seed;
    EXPECT_NEAR(r.cost, (Jclip - Jt).squaredNorm(), 1e-10) << seed;
    // On the boundary: the smallest eigenvalue 0 (from above: strictly feasible).
    const Eigen::Vector4d e = Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d>(J).eigenvalues();
    EXPECT_GT(e[0], 0.0);
    EXPECT_LT(e[0], 1e-5);
    // KKT: Z = 2 (J - J_target) PSD, tr(Z J) = 0 (complementarity), Z = 0.6 seed v v^T.
    const Eigen::Matrix4d Z = 2.0 * (J - Jt);
    const Eigen::Vector4d ez = Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d>(Z).eigenvalues();
    EXPECT_GT(ez[0], -1e-5) << seed;
    EXPECT_NEAR(ez[3], 0.6 * seed, 1e-5) << seed;
    EXPECT_LT(std::abs((Z * J).trace()), 1e-6) << seed;
  }
}

// A random regressor for two links and two extra parameters (one bounded below, one in an interval).
struct Problem {
  ConvexProblem p;
  Eigen::VectorXd truth;
};
Problem two_link_problem(unsigned seed, double noise) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  Problem out;
  const int n = 22;
  out.truth = Eigen::VectorXd(n);
  for (int i = 0; i < 2; ++i) {
    model::LinkInertia l;
    l.mass_kg = 1.0 + i;
    l.com_m = Eigen::Vector3d(0.05, -0.02, 0.1 * (i + 1));
    l.inertia_com_kg_m2 = Eigen::Vector3d(0.01, 0.012, 0.008).asDiagonal();
    out.truth.segment<10>(10 * i) = model::link_params(l);
    ConvexLink cl;
    cl.first = 10 * i;
    cl.min_thickness_m = 0.002;
    cl.com_box = true;
    cl.com_lo_m = Eigen::Vector3d(-0.1, -0.1, -0.1);
    cl.com_hi_m = Eigen::Vector3d(0.2, 0.2, 0.3);
    out.p.links.push_back(cl);
  }
  out.truth[20] = 0.4;   // >= 0
  out.truth[21] = -0.2;  // in [-1, 1]
  out.p.bounds.push_back({20, 0.0, std::numeric_limits<double>::infinity()});
  out.p.bounds.push_back({21, -1.0, 1.0});
  Eigen::MatrixXd Y(200, n);
  for (int i = 0; i < Y.size(); ++i) Y.data()[i] = nd(rng);
  out.p.R = Y;
  out.p.z = Y * out.truth;
  for (int k = 0; k < out.p.z.size(); ++k) out.p.z[k] += noise * nd(rng);
  out.p.x0 = out.truth;
  for (int i = 0; i < 2; ++i) out.p.x0[10 * i] *= 1.3;  // the prior elsewhere
  out.p.scale = Eigen::VectorXd::Ones(n);
  out.p.lambda = 1e-9;
  return out;
}

TEST(ConvexFit, feasible_truth_is_recovered_from_noise_free_data) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    Problem pr = two_link_problem(seed, 0.0);
    ConvexOptions o;
    o.gap_tol = 1e-14;
    const auto r = ffmodel::solve_convex(pr.p, pr.p.x0, o);
    ASSERT_TRUE(r.converged) << seed;
    EXPECT_LT((r.x - pr.truth).norm(), 1e-6 * pr.truth.norm()) << seed;
    EXPECT_TRUE(ffmodel::strictly_feasible(pr.p, r.x));
  }
}

TEST(ConvexFit, binding_bound_and_com_box_hold_the_solution_on_them) {
  Problem pr = two_link_problem(7, 0.0);
  // The data want the extra parameter at -0.5 (below its bound 0) and link 2's COM at z = 0.5 m
  // (above its box's 0.3 m).
  Eigen::VectorXd want = pr.truth;
  want[20] = -0.5;
  model::LinkInertia l = model::link_inertia(want.segment<10>(10));
  l.com_m.z() = 0.5;
  want.segment<10>(10) = model::link_params(l);
  pr.p.z = pr.p.R * want;
  ConvexOptions o;
  o.gap_tol = 1e-12;
  const auto r = ffmodel::solve_convex(pr.p, pr.p.x0, o);
  ASSERT_TRUE(r.converged) << r.newton_steps << " steps, " << r.centrings << " centrings, gap " << r.gap << ", decrement^2 " << r.newton_decrement2;
  EXPECT_GT(r.x[20], 0.0);
  EXPECT_LT(r.x[20], 1e-4) << "on its bound";
  const model::LinkInertia f = model::link_inertia(r.x.segment<10>(10));
  EXPECT_LT(f.com_m.z(), 0.3);
  EXPECT_GT(f.com_m.z(), 0.3 - 1e-4) << "on the box's face";
  EXPECT_GT(r.cost, 1e-3) << "the data cannot be met";
  // Thickness: every Cholesky pivot of J (from the bottom row up) >= r^2 m.
  for (int i = 0; i < 2; ++i) {
    const Eigen::Matrix4d J = ffmodel::pseudo_inertia(r.x.segment<10>(10 * i));
    const double m = J(3, 3), r2 = 0.002 * 0.002;
    for (int k = 0; k < 3; ++k) {
      const Eigen::MatrixXd B = J.bottomRightCorner(4 - k, 4 - k);
      const double schur = B(0, 0) - B.row(0).tail(3 - k).dot(B.bottomRightCorner(3 - k, 3 - k).ldlt().solve(B.col(0).tail(3 - k)));
      EXPECT_GE(schur, r2 * m) << "link " << i << " pivot " << k;
    }
  }
  // Deterministic: the same problem gives the same bits.
  const auto r2 = ffmodel::solve_convex(pr.p, pr.p.x0, o);
  EXPECT_EQ(r2.newton_steps, r.newton_steps);
  EXPECT_TRUE(r2.x == r.x);
}

TEST(ConvexFit, feasible_start_is_strictly_feasible_from_an_impossible_hint) {
  Problem pr = two_link_problem(3, 0.0);
  Eigen::VectorXd hint = pr.truth;
  hint[0] = -2.0;                   // negative mass
  hint.segment<3>(11) *= 50.0;      // link 2's COM far outside its box
  hint.segment<6>(14).setZero();    // no inertia at all
  hint[20] = -3.0;                  // below its bound
  hint[21] = 7.0;                   // above its interval
  EXPECT_FALSE(ffmodel::strictly_feasible(pr.p, hint));
  const Eigen::VectorXd x = ffmodel::feasible_start(pr.p, hint);
  EXPECT_TRUE(ffmodel::strictly_feasible(pr.p, x));
  // solve_convex starts from it by itself, and the optimum is the same as from the truth.
  ConvexOptions o;
  o.gap_tol = 1e-14;
  const auto a = ffmodel::solve_convex(pr.p, hint, o), b = ffmodel::solve_convex(pr.p, pr.truth, o);
  EXPECT_LT((a.x - b.x).norm(), 1e-6 * b.x.norm());
}

TEST(ConvexFit, noisy_data_cost_at_most_that_of_the_truth) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    Problem pr = two_link_problem(seed, 0.05);
    const auto r = ffmodel::solve_convex(pr.p, pr.p.x0, ConvexOptions{});
    ASSERT_TRUE(r.converged);
    EXPECT_LE(r.cost, ffmodel::convex_cost(pr.p, pr.truth) + r.gap) << seed << ": the truth is feasible";
  }
}

}  // namespace

namespace {

// Termination for any tolerance, from a far start and from the solution (on the boundary, a
// poor start for small t: the path is traced again). The outer loop compares t with
// nu / gap_tol, never the rounded gap nu / t with gap_tol: a former version looped forever
// when nu / (nu / gap_tol) rounded above gap_tol and the centrings took no Newton step (seen
// in HiddenEffectFit.two_effects_on_one_joint).
TEST(ConvexFit, ends_converged_for_any_tolerance_from_any_start) {
  Problem pr = two_link_problem(5, 0.05);
  int ended = 0;
  for (int k = 0; k < 40; ++k) {
    ConvexOptions o;
    o.gap_tol = 1e-3 * std::pow(0.7, k);
    const auto a = ffmodel::solve_convex(pr.p, pr.p.x0, o);
    ASSERT_TRUE(a.converged) << o.gap_tol;
    const auto b = ffmodel::solve_convex(pr.p, a.x, o);
    EXPECT_TRUE(b.converged) << o.gap_tol;
    EXPECT_LE(b.gap, o.gap_tol * (1.0 + 1e-12));
    ended += b.converged;
  }
  EXPECT_EQ(ended, 40);
}

}  // namespace
