// Least squares for the model lab: a streaming accumulator, an unbounded solve that reports
// identifiability, a box-bounded / non-negative solve by a Lawson-Hanson-style active set,
// and k-fold cross-validated scoring by contiguous time blocks. Not RT.
//
// Model: y_i = x_i^T theta + e_i, i = 1..n, x_i in R^p, weights w_i >= 0; minimise
//     S(theta) = sum_i w_i (y_i - x_i^T theta)^2.
// The accumulator never materialises the n x p regressor (600 000 x p streams in O(p^2)
// memory). It keeps the (p+1) x (p+1) upper-triangular factor T of the weighted augmented
// matrix [sqrt(W) X, sqrt(W) y] = Q T, T = [R z; 0 rho]: rows are buffered in blocks of 256
// and folded in by a Householder QR of [T; block] (a streamed QR). From T:
//     A = X^T W X = R^T R,  b = X^T W y = R^T z,  c = y^T W y = |z|^2 + rho^2,
//     S(theta) = |R theta - z|^2 + rho^2        (no cancellation, unlike c - 2 theta^T b + ...)
// so S is accurate to rounding even when the fit is near perfect, and the unbounded solve
// works on R (error ~ eps cond(X)), not on A (eps cond(X)^2).
//
// Unbounded solve: R is column-scaled, Rs = R D, D = diag(1/|R_:,i|) = diag(1/sqrt(A_ii))
// (1 for a zero column), and Rs = U diag(s) V^T (SVD, s descending). Singular values with
// s_k <= sv_tol * s_1 are treated as zero:
//     theta = D sum_{kept k} v_k (u_k^T z) / s_k           (minimum-norm in scaled units)
// condition = s_1 / s_p of the scaled regressor (inf when rank-deficient); rank = number of
// kept s. Each dropped direction v_k gives an unidentifiable combination of parameters,
// reported as D v_k (scaled to max |.| = 1, largest entry positive): X (D v_k) = 0, the data
// cannot tell those parameters apart (ffmodel's "ambiguous"). sigma2 = S / (n - rank);
// covariance = sigma2 D V_k diag(1/s_k^2) V_k^T D; std_error = sqrt(diag), +inf for
// parameters with weight (|v_ik| > 1e-3) in a dropped direction.
#pragma once

#include <Eigen/Dense>
#include <cstddef>
#include <functional>
#include <span>
#include <vector>

namespace ff::lab {

class LsAccumulator {
 public:
  explicit LsAccumulator(int params);

  // Adds one row. x.size() must equal params(); y, x finite; w >= 0 finite (else throws
  // std::invalid_argument).
  void add_row(std::span<const double> x, double y, double w = 1.0);
  // Adds another accumulator of the same size (e.g. the folds of a cross-validation).
  void merge(const LsAccumulator& other);

  int params() const noexcept { return p_; }
  std::size_t rows() const noexcept { return n_; }
  double sum_weights() const noexcept { return sum_w_; }
  const Eigen::MatrixXd& xtx() const;  // A = X^T W X, full symmetric
  const Eigen::VectorXd& xty() const;  // b = X^T W y
  double yty() const;                  // c = y^T W y
  Eigen::MatrixXd r_factor() const;    // R (p x p, upper triangular)
  Eigen::VectorXd qty() const;         // z
  double rss_floor() const;            // rho^2 = min over theta of S(theta)
  // S(theta) = |R theta - z|^2 + rho^2.
  double rss(const Eigen::VectorXd& theta) const;

 private:
  void flush() const;
  void absorb(const Eigen::Ref<const Eigen::MatrixXd>& rows) const;
  void update_derived() const;

  static constexpr int kBlock = 256;
  int p_;
  std::size_t n_ = 0;
  double sum_w_ = 0.0;
  mutable Eigen::MatrixXd t_;     // (p+1) x (p+1) upper triangular [R z; 0 rho]
  mutable Eigen::MatrixXd work_;  // (p+1 + kBlock) x (p+1): below the first p+1 rows, the
                                  // buffered rows [sqrt(w) x, sqrt(w) y]
  mutable int fill_ = 0;
  mutable bool derived_dirty_ = true;
  mutable Eigen::MatrixXd a_;
  mutable Eigen::VectorXd b_;
  mutable double c_ = 0.0;
};

struct LsOptions {
  double sv_tol = 1e-7;  // relative singular value below which a direction is unidentifiable
  int max_iterations = 0;  // bounded solve; 0 = 10 p + 10
};

struct LsResult {
  Eigen::VectorXd params;
  Eigen::VectorXd std_error;  // +inf: unidentifiable; 0: held at a bound
  Eigen::MatrixXd covariance;
  double rss = 0.0;
  double sigma2 = 0.0;  // rss / (n - rank), 0 if n <= rank
  std::size_t n = 0;
  int rank = 0;
  double condition = 0.0;  // of the equilibrated regressor
  std::vector<Eigen::VectorXd> unidentifiable;
  std::vector<bool> at_bound;  // bounded solve: parameter held at a bound
  int iterations = 0;          // bounded solve: parameters released (outer iterations)
};

// Unbounded least squares.
LsResult solve(const LsAccumulator& acc, const LsOptions& options = {});

// Near-ambiguity short of rank loss: parameter pairs whose estimates are correlated beyond
// `threshold`, |cov_ij| / sqrt(cov_ii cov_jj) > threshold (i < j; parameters with zero or
// infinite std_error are skipped). Sorted by |correlation|, largest first.
struct CorrelatedPair {
  int i = 0;
  int j = 0;
  double correlation = 0.0;
};
std::vector<CorrelatedPair> correlated_pairs(const LsResult& result, double threshold = 0.95);

// Box-constrained least squares, lower[i] <= theta_i <= upper[i] (+-inf: unbounded on that
// side; lower == upper fixes the parameter), by a primal active-set method on the
// equilibrated normal equations -- Lawson & Hanson's NNLS ("Solving Least Squares Problems",
// 1974, ch. 23) generalised to two-sided bounds:
//   start at the feasible point nearest 0, parameters on a bound held there. Repeat:
//   z = minimiser over the free parameters (held ones fixed); if z is inside the box, move
//   there and check the held parameters' gradient g = A theta - b (g_i >= 0 at a lower,
//   g_i <= 0 at an upper bound: optimal, stop; else release the worst violator); if not,
//   step towards z until the first bound (alpha = min (bound_i - theta_i) / (z_i - theta_i))
//   and hold that parameter.
// For lower = 0, upper = inf this is exactly Lawson-Hanson. Sizes must equal params().
// It works on A = R^T R, b = R^T z (sub-problem error ~ eps cond^2: fine up to cond ~ 1e6);
// S at the solution is still evaluated from T, accurately.
LsResult solve_box(const LsAccumulator& acc, std::span<const double> lower,
                   std::span<const double> upper, const LsOptions& options = {});
// theta_i >= lower[i] (lower[i] = -inf: free).
LsResult solve_bounded(const LsAccumulator& acc, std::span<const double> lower,
                       const LsOptions& options = {});
// All parameters >= 0.
LsResult solve_nonneg(const LsAccumulator& acc, const LsOptions& options = {});

// ---- cross-validation -------------------------------------------------------------------
// Row source: fills x (size p), y and w for row i; returns false to leave the row out
// (e.g. near zero velocity).
using RowSource = std::function<bool(std::size_t row, std::span<double> x, double& y, double& w)>;

struct CvResult {
  int folds = 0;
  // explained = 1 - sum_f S_f(theta_{-f}) / sum_f c_f: the fraction of the held-out sum of
  // squares of y (typically the residual of a base model) that a fit on the other folds
  // removes. Can be negative (the fit makes held-out data worse).
  double explained = 0.0;
  double ss_before = 0.0;  // sum_f c_f
  double ss_after = 0.0;   // sum_f S_f(theta_{-f})
  std::vector<double> fold_explained;
};

// Splits rows 0..n_rows-1 into k contiguous time blocks (row i in fold floor(i k / n_rows)),
// accumulates one LsAccumulator per fold in a single pass, then fits on k-1 folds and
// scores the held-out one. lower: empty = unbounded, else as solve_bounded. k >= 2.
CvResult cross_validate(std::size_t n_rows, int params, int k, const RowSource& source,
                        std::span<const double> lower = {}, const LsOptions& options = {});
// Same from per-fold accumulators already built (fold f is held out in turn).
CvResult cross_validate(std::span<const LsAccumulator> folds, std::span<const double> lower = {},
                        const LsOptions& options = {});

}  // namespace ff::lab
