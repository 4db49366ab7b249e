// Tests of tools/ffmodel/lab/least_squares: the streamed normal equations against Eigen's
// QR on the same data, identifiability reports, NNLS against brute force, cross-validation.
#include "tools/ffmodel/lab/least_squares.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace {

using namespace ff::lab;

struct Problem {
  Eigen::MatrixXd x;
  Eigen::VectorXd y;
  Eigen::VectorXd w;
};

Problem random_problem(int n, int p, std::uint64_t seed, double noise = 0.1, bool weights = false) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::uniform_real_distribution<double> ud(0.2, 3.0);
  Problem pr;
  pr.x.resize(n, p);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < p; ++k) pr.x(i, k) = nd(rng) * std::pow(3.0, k) + (k == 0 ? 1.0 : 0.0);
  Eigen::VectorXd theta(p);
  for (int k = 0; k < p; ++k) theta(k) = nd(rng);
  pr.y = pr.x * theta;
  for (int i = 0; i < n; ++i) pr.y(i) += noise * nd(rng);
  pr.w = Eigen::VectorXd::Ones(n);
  if (weights)
    for (int i = 0; i < n; ++i) pr.w(i) = ud(rng);
  return pr;
}

LsAccumulator accumulate(const Problem& pr) {
  LsAccumulator ne(static_cast<int>(pr.x.cols()));
  std::vector<double> row(static_cast<std::size_t>(pr.x.cols()));
  for (Eigen::Index i = 0; i < pr.x.rows(); ++i) {
    for (Eigen::Index k = 0; k < pr.x.cols(); ++k) row[static_cast<std::size_t>(k)] = pr.x(i, k);
    ne.add_row(row, pr.y(i), pr.w(i));
  }
  return ne;
}

TEST(LeastSquares, streamed_solution_equals_eigen_qr_to_1e_9) {
  for (bool weighted : {false, true}) {
    for (int p : {1, 3, 6, 10}) {
      const Problem pr = random_problem(5003, p, 100 + static_cast<std::uint64_t>(p), 0.1, weighted);
      const LsAccumulator ne = accumulate(pr);
      EXPECT_EQ(ne.rows(), 5003u);
      const LsResult r = solve(ne);
      const Eigen::VectorXd sw = pr.w.cwiseSqrt();
      const Eigen::MatrixXd xw = sw.asDiagonal() * pr.x;
      const Eigen::VectorXd yw = sw.cwiseProduct(pr.y);
      const Eigen::VectorXd ref = xw.colPivHouseholderQr().solve(yw);
      for (int k = 0; k < p; ++k) {
        EXPECT_NEAR(r.params(k), ref(k), 1e-9 * std::max(1.0, std::abs(ref(k))))
            << "p " << p << " k " << k << " weighted " << weighted;
      }
      const double rss_ref = (yw - xw * ref).squaredNorm();
      // The streamed QR keeps S accurate even though y^T y / rss ~ 1e10 here.
      EXPECT_NEAR(r.rss, rss_ref, 1e-9 * rss_ref);
      EXPECT_NEAR(ne.rss_floor(), rss_ref, 1e-9 * rss_ref);
      EXPECT_EQ(r.rank, p);
      EXPECT_TRUE(std::isfinite(r.condition));
      EXPECT_TRUE(r.unidentifiable.empty());
      // Textbook standard errors: sigma2 (X^T W X)^-1.
      const double sigma2 = r.rss / static_cast<double>(5003 - p);
      const Eigen::MatrixXd cov = sigma2 * (xw.transpose() * xw).inverse();
      for (int k = 0; k < p; ++k) EXPECT_NEAR(r.std_error(k), std::sqrt(cov(k, k)), 1e-8 * std::sqrt(cov(k, k)));
    }
  }
}

TEST(LeastSquares, ill_conditioned_polynomial_basis_still_matches_qr) {
  // Monomials v^0..v^7 on [0, 1]: scaled condition ~ 8e4; normal equations would lose ~10
  // digits, the streamed QR keeps the QR accuracy.
  const int n = 20000;
  const int p = 8;
  std::mt19937_64 rng(41);
  std::normal_distribution<double> nd(0.0, 1e-3);
  Problem pr;
  pr.x.resize(n, p);
  pr.y.resize(n);
  pr.w = Eigen::VectorXd::Ones(n);
  for (int i = 0; i < n; ++i) {
    const double v = (i + 0.5) / n;
    double m = 1.0;
    for (int k = 0; k < p; ++k, m *= v) pr.x(i, k) = m;
    pr.y(i) = std::sin(3.0 * v) + nd(rng);
  }
  const LsResult r = solve(accumulate(pr));
  const Eigen::VectorXd ref = pr.x.colPivHouseholderQr().solve(pr.y);
  EXPECT_GT(r.condition, 5e4);
  EXPECT_EQ(r.rank, p);
  for (int k = 0; k < p; ++k) EXPECT_NEAR(r.params(k), ref(k), 1e-7 * std::max(1.0, std::abs(ref(k)))) << k;
}

TEST(LeastSquares, merge_equals_one_accumulator) {
  const Problem pr = random_problem(1000, 4, 5);
  const LsAccumulator all = accumulate(pr);
  Problem a{pr.x.topRows(300), pr.y.head(300), pr.w.head(300)};
  Problem b{pr.x.bottomRows(700), pr.y.tail(700), pr.w.tail(700)};
  LsAccumulator m = accumulate(a);
  m.merge(accumulate(b));
  EXPECT_EQ(m.rows(), 1000u);
  EXPECT_LT((m.xtx() - all.xtx()).norm(), 1e-9 * all.xtx().norm());
  EXPECT_NEAR(m.yty(), all.yty(), 1e-9 * all.yty());
}

TEST(LeastSquares, reports_unidentifiable_combinations) {
  Problem pr = random_problem(2000, 3, 8);
  pr.x.col(2) = pr.x.col(0) + 2.0 * pr.x.col(1);  // theta0, theta1, theta2 cannot be told apart
  pr.y = pr.x.col(0) * 1.5 + pr.x.col(1) * -0.5;
  const LsResult r = solve(accumulate(pr));
  EXPECT_EQ(r.rank, 2);
  EXPECT_TRUE(std::isinf(r.condition));
  ASSERT_EQ(r.unidentifiable.size(), 1u);
  // X u = 0 for u ~ (1, 2, -1).
  const Eigen::VectorXd& u = r.unidentifiable[0];
  EXPECT_LT((pr.x * u).norm(), 1e-6 * pr.x.norm());
  EXPECT_NEAR(u(1), 1.0, 1e-6);
  EXPECT_NEAR(u(0), 0.5, 1e-6);
  EXPECT_NEAR(u(2), -0.5, 1e-6);
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(std::isinf(r.std_error(k)));
  EXPECT_LT(r.rss, 1e-8 * pr.y.squaredNorm());  // the fit itself is still exact
  // A column never excited: its parameter is 0 and unidentifiable, the rest is fine.
  Problem z = random_problem(500, 3, 9);
  z.x.col(1).setZero();
  const LsResult rz = solve(accumulate(z));
  EXPECT_EQ(rz.rank, 2);
  EXPECT_EQ(rz.params(1), 0.0);
  EXPECT_TRUE(std::isinf(rz.std_error(1)));
  EXPECT_TRUE(std::isfinite(rz.std_error(0)));
}

TEST(LeastSquares, flags_nearly_collinear_parameters_as_correlated) {
  Problem pr = random_problem(3000, 3, 31);
  std::mt19937_64 rng(32);
  std::normal_distribution<double> nd(0.0, 1.0);
  for (Eigen::Index i = 0; i < pr.x.rows(); ++i) pr.x(i, 2) = pr.x(i, 0) + 0.01 * nd(rng);
  pr.y = pr.x * Eigen::Vector3d(1.0, 0.5, 1.0);
  for (Eigen::Index i = 0; i < pr.y.size(); ++i) pr.y(i) += 0.1 * nd(rng);
  const LsResult r = solve(accumulate(pr));
  EXPECT_EQ(r.rank, 3);
  EXPECT_GT(r.condition, 50.0);
  const auto pairs = correlated_pairs(r);
  ASSERT_EQ(pairs.size(), 1u);
  EXPECT_EQ(pairs[0].i, 0);
  EXPECT_EQ(pairs[0].j, 2);
  EXPECT_LT(pairs[0].correlation, -0.95);  // x0 and x2 trade off against each other
  EXPECT_TRUE(correlated_pairs(solve(accumulate(random_problem(3000, 3, 33)))).empty());
}

TEST(LeastSquares, add_row_rejects_bad_input) {
  LsAccumulator ne(2);
  const double x[2] = {1.0, 2.0};
  EXPECT_THROW(ne.add_row(std::span<const double>(x, 1), 1.0), std::invalid_argument);
  EXPECT_THROW(ne.add_row(x, std::numeric_limits<double>::quiet_NaN()), std::invalid_argument);
  EXPECT_THROW(ne.add_row(x, 1.0, -1.0), std::invalid_argument);
  EXPECT_THROW(LsAccumulator(0), std::invalid_argument);
}

// Brute force for theta >= lower: every subset of bounded parameters held at the bound, the
// rest solved by QR; the best feasible candidate.
struct Brute {
  Eigen::VectorXd theta;
  double rss = std::numeric_limits<double>::infinity();
};
Brute brute_force(const Problem& pr, const std::vector<double>& lower) {
  const int p = static_cast<int>(pr.x.cols());
  Brute best;
  for (int mask = 0; mask < (1 << p); ++mask) {
    bool skip = false;
    Eigen::VectorXd theta = Eigen::VectorXd::Zero(p);
    std::vector<int> freeidx;
    for (int k = 0; k < p; ++k) {
      if (mask & (1 << k)) {
        if (!std::isfinite(lower[static_cast<std::size_t>(k)])) skip = true;
        theta(k) = lower[static_cast<std::size_t>(k)];
      } else {
        freeidx.push_back(k);
      }
    }
    if (skip) continue;
    Eigen::VectorXd rhs = pr.y - pr.x * theta;
    if (!freeidx.empty()) {
      Eigen::MatrixXd sub(pr.x.rows(), static_cast<Eigen::Index>(freeidx.size()));
      for (std::size_t c = 0; c < freeidx.size(); ++c) sub.col(static_cast<Eigen::Index>(c)) = pr.x.col(freeidx[c]);
      const Eigen::VectorXd s = sub.colPivHouseholderQr().solve(rhs);
      for (std::size_t c = 0; c < freeidx.size(); ++c) theta(freeidx[c]) = s(static_cast<Eigen::Index>(c));
    }
    bool feasible = true;
    for (int k = 0; k < p; ++k) {
      if (theta(k) < lower[static_cast<std::size_t>(k)] - 1e-12) feasible = false;
    }
    if (!feasible) continue;
    const double rss = (pr.y - pr.x * theta).squaredNorm();
    if (rss < best.rss) {
      best.rss = rss;
      best.theta = theta;
    }
  }
  return best;
}

TEST(BoundedLeastSquares, nnls_matches_brute_force_on_small_problems) {
  int active_seen = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int p = 1 + trial % 5;
    Problem pr = random_problem(60 + trial, p, 1000 + static_cast<std::uint64_t>(trial), 0.5);
    const std::vector<double> zero(static_cast<std::size_t>(p), 0.0);
    const LsResult r = solve_nonneg(accumulate(pr));
    const Brute b = brute_force(pr, zero);
    ASSERT_TRUE(std::isfinite(b.rss));
    const double rss = (pr.y - pr.x * r.params).squaredNorm();
    EXPECT_NEAR(rss, b.rss, 1e-9 * b.rss + 1e-12) << "trial " << trial;
    for (int k = 0; k < p; ++k) {
      EXPECT_GE(r.params(k), 0.0);
      EXPECT_NEAR(r.params(k), b.theta(k), 1e-6 * std::max(1.0, std::abs(b.theta(k)))) << "trial " << trial;
      if (r.at_bound[static_cast<std::size_t>(k)]) {
        ++active_seen;
        EXPECT_EQ(r.std_error(k), 0.0);
      }
    }
  }
  EXPECT_GT(active_seen, 50);  // the test exercised the active set
}

TEST(BoundedLeastSquares, mixed_free_and_lower_bounded_parameters_match_brute_force) {
  const double inf = std::numeric_limits<double>::infinity();
  for (int trial = 0; trial < 100; ++trial) {
    const int p = 2 + trial % 4;
    Problem pr = random_problem(80, p, 5000 + static_cast<std::uint64_t>(trial), 0.5);
    std::vector<double> lower(static_cast<std::size_t>(p));
    for (int k = 0; k < p; ++k) lower[static_cast<std::size_t>(k)] = (k % 2 == 0) ? -inf : 0.3 * (k - 2);
    const LsResult r = solve_bounded(accumulate(pr), lower);
    const Brute b = brute_force(pr, lower);
    const double rss = (pr.y - pr.x * r.params).squaredNorm();
    EXPECT_NEAR(rss, b.rss, 1e-9 * b.rss + 1e-12) << "trial " << trial;
    for (int k = 0; k < p; ++k) EXPECT_GE(r.params(k), lower[static_cast<std::size_t>(k)]);
  }
}

// Brute force for lower <= theta <= upper: every parameter free, at its lower or at its
// upper bound (3^p cases), the free ones by QR; the best feasible candidate.
Brute brute_force_box(const Problem& pr, const std::vector<double>& lower, const std::vector<double>& upper) {
  const int p = static_cast<int>(pr.x.cols());
  int cases = 1;
  for (int k = 0; k < p; ++k) cases *= 3;
  Brute best;
  for (int c = 0; c < cases; ++c) {
    Eigen::VectorXd theta = Eigen::VectorXd::Zero(p);
    std::vector<int> freeidx;
    bool skip = false;
    int code = c;
    for (int k = 0; k < p; ++k, code /= 3) {
      const auto ku = static_cast<std::size_t>(k);
      if (code % 3 == 0) {
        freeidx.push_back(k);
      } else {
        theta(k) = code % 3 == 1 ? lower[ku] : upper[ku];
        if (!std::isfinite(theta(k))) skip = true;
      }
    }
    if (skip) continue;
    if (!freeidx.empty()) {
      Eigen::MatrixXd sub(pr.x.rows(), static_cast<Eigen::Index>(freeidx.size()));
      for (std::size_t q = 0; q < freeidx.size(); ++q) sub.col(static_cast<Eigen::Index>(q)) = pr.x.col(freeidx[q]);
      const Eigen::VectorXd s = sub.colPivHouseholderQr().solve(pr.y - pr.x * theta);
      for (std::size_t q = 0; q < freeidx.size(); ++q) theta(freeidx[q]) = s(static_cast<Eigen::Index>(q));
    }
    bool feasible = true;
    for (int k = 0; k < p; ++k) {
      const auto ku = static_cast<std::size_t>(k);
      if (theta(k) < lower[ku] - 1e-12 || theta(k) > upper[ku] + 1e-12) feasible = false;
    }
    if (!feasible) continue;
    const double rss = (pr.y - pr.x * theta).squaredNorm();
    if (rss < best.rss) {
      best.rss = rss;
      best.theta = theta;
    }
  }
  return best;
}

TEST(BoundedLeastSquares, box_bounds_match_brute_force_on_small_problems) {
  const double inf = std::numeric_limits<double>::infinity();
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> ud(-1.5, 1.0);
  int held_upper = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int p = 1 + trial % 4;
    Problem pr = random_problem(70, p, 9000 + static_cast<std::uint64_t>(trial), 0.5);
    std::vector<double> lower(static_cast<std::size_t>(p)), upper(static_cast<std::size_t>(p));
    for (int k = 0; k < p; ++k) {
      const auto ku = static_cast<std::size_t>(k);
      const double lo = ud(rng);
      const int kind = (trial + k) % 5;
      lower[ku] = kind == 0 ? -inf : lo;
      upper[ku] = kind == 1 ? inf : (kind == 2 ? lo : lo + std::abs(ud(rng)));  // kind 2: fixed
    }
    const LsResult r = solve_box(accumulate(pr), lower, upper);
    const Brute b = brute_force_box(pr, lower, upper);
    ASSERT_TRUE(std::isfinite(b.rss));
    const double rss = (pr.y - pr.x * r.params).squaredNorm();
    EXPECT_NEAR(rss, b.rss, 1e-9 * b.rss + 1e-12) << "trial " << trial;
    for (int k = 0; k < p; ++k) {
      const auto ku = static_cast<std::size_t>(k);
      EXPECT_GE(r.params(k), lower[ku]);
      EXPECT_LE(r.params(k), upper[ku]);
      if (r.at_bound[ku] && r.params(k) == upper[ku] && lower[ku] < upper[ku]) ++held_upper;
    }
  }
  EXPECT_GT(held_upper, 20);  // upper bounds were active, not only lower ones
  const std::vector<double> bad_lo = {1.0}, bad_hi = {0.0};
  EXPECT_THROW(solve_box(accumulate(random_problem(10, 1, 1)), bad_lo, bad_hi), std::invalid_argument);
}

TEST(BoundedLeastSquares, unconstrained_optimum_inside_the_bounds_is_the_plain_solution) {
  Problem pr = random_problem(1000, 3, 77, 0.01);
  pr.y = pr.x * Eigen::Vector3d(1.0, 2.0, 3.0);
  const LsAccumulator ne = accumulate(pr);
  const LsResult a = solve(ne);
  const LsResult b = solve_nonneg(ne);
  EXPECT_LT((a.params - b.params).norm(), 1e-9);
  for (bool held : b.at_bound) EXPECT_FALSE(held);
}

TEST(CrossValidation, explains_a_real_effect_and_not_noise) {
  std::mt19937_64 rng(21);
  std::normal_distribution<double> nd(0.0, 1.0);
  const std::size_t n = 20000;
  std::vector<double> v(n), e(n);
  for (std::size_t i = 0; i < n; ++i) {
    v[i] = std::sin(0.001 * static_cast<double>(i));
    e[i] = 0.1 * nd(rng);
  }
  // Residual = 2 * sign(v) + noise: a Coulomb-like effect; regressor sign(v).
  const RowSource effect = [&](std::size_t i, std::span<double> x, double& y, double& w) {
    x[0] = v[i] > 0 ? 1.0 : -1.0;
    y = 2.0 * x[0] + e[i];
    w = 1.0;
    return true;
  };
  const CvResult cv = cross_validate(n, 1, 5, effect);
  EXPECT_EQ(cv.folds, 5);
  EXPECT_NEAR(cv.explained, 1.0 - 0.01 / 4.01, 2e-3);
  ASSERT_EQ(cv.fold_explained.size(), 5u);
  // Pure noise: nothing to explain out of sample.
  const RowSource noise = [&](std::size_t i, std::span<double> x, double& y, double& w) {
    x[0] = v[i];
    y = e[i];
    w = 1.0;
    return i % 7 != 0;  // and rows can be left out
  };
  const CvResult cn = cross_validate(n, 1, 5, noise);
  EXPECT_LT(cn.explained, 0.01);
  const std::vector<double> zero = {0.0};
  const CvResult cb = cross_validate(n, 1, 4, effect, zero);
  EXPECT_GT(cb.explained, 0.99);
  EXPECT_THROW(cross_validate(n, 1, 1, effect), std::invalid_argument);
}

}  // namespace
