#include "tools/ffmodel/lab/least_squares.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <limits>
#include <stdexcept>

namespace ff::lab {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}

LsAccumulator::LsAccumulator(int params) : p_(params) {
  if (params < 1) throw std::invalid_argument("LsAccumulator: params must be >= 1");
  t_ = Eigen::MatrixXd::Zero(p_ + 1, p_ + 1);
  work_.resize(p_ + 1 + kBlock, p_ + 1);
}

void LsAccumulator::add_row(std::span<const double> x, double y, double w) {
  if (x.size() != static_cast<std::size_t>(p_)) {
    throw std::invalid_argument("LsAccumulator::add_row: row has " + std::to_string(x.size()) +
                                " values, expected " + std::to_string(p_));
  }
  if (!(w >= 0.0) || !std::isfinite(w) || !std::isfinite(y)) {
    throw std::invalid_argument("LsAccumulator::add_row: y and w must be finite, w >= 0");
  }
  const double sw = w == 1.0 ? 1.0 : std::sqrt(w);  // (1 * v is v: the unweighted rows skip it)
  double* row = work_.data() + (p_ + 1 + fill_);  // column-major: entry k at row[k * ld]
  const Eigen::Index ld = work_.rows();
  for (int k = 0; k < p_; ++k) {
    const double v = x[static_cast<std::size_t>(k)];
    if (!std::isfinite(v)) throw std::invalid_argument("LsAccumulator::add_row: non-finite regressor");
    row[k * ld] = w == 1.0 ? v : sw * v;
  }
  row[p_ * ld] = w == 1.0 ? y : sw * y;
  ++fill_;
  ++n_;
  sum_w_ += w;
  derived_dirty_ = true;
  if (fill_ == kBlock) flush();
}

// T <- triangular factor of [T; rows] (Householder QR of the stacked matrix).
void LsAccumulator::absorb(const Eigen::Ref<const Eigen::MatrixXd>& rows) const {
  const Eigen::Index q = p_ + 1;
  Eigen::MatrixXd m(q + rows.rows(), q);
  m.topRows(q) = t_;
  m.bottomRows(rows.rows()) = rows;
  Eigen::HouseholderQR<Eigen::Ref<Eigen::MatrixXd>> qr(m);  // in place
  t_ = m.topRows(q).triangularView<Eigen::Upper>();
  derived_dirty_ = true;
}

void LsAccumulator::flush() const {
  if (fill_ == 0) return;
  const Eigen::Index q = p_ + 1;
  if (fill_ == kBlock) {
    // A full block is already below the factor's place in work_: the same [T; rows] matrix
    // absorb() would build (same size, so the same QR arithmetic), without the copy.
    work_.topRows(q) = t_;
    Eigen::HouseholderQR<Eigen::Ref<Eigen::MatrixXd>> qr(work_);  // in place
    t_ = work_.topRows(q).triangularView<Eigen::Upper>();
    derived_dirty_ = true;
  } else {
    absorb(work_.middleRows(q, fill_));
  }
  fill_ = 0;
}

void LsAccumulator::merge(const LsAccumulator& other) {
  if (other.p_ != p_) throw std::invalid_argument("LsAccumulator::merge: size differs");
  flush();
  other.flush();
  absorb(other.t_);
  n_ += other.n_;
  sum_w_ += other.sum_w_;
}

void LsAccumulator::update_derived() const {
  flush();
  if (!derived_dirty_) return;
  const auto r = t_.topLeftCorner(p_, p_);
  const auto z = t_.col(p_).head(p_);
  a_ = r.transpose() * r;
  b_ = r.transpose() * z;
  c_ = t_.col(p_).squaredNorm();
  derived_dirty_ = false;
}

const Eigen::MatrixXd& LsAccumulator::xtx() const {
  update_derived();
  return a_;
}

const Eigen::VectorXd& LsAccumulator::xty() const {
  update_derived();
  return b_;
}

double LsAccumulator::yty() const {
  update_derived();
  return c_;
}

Eigen::MatrixXd LsAccumulator::r_factor() const {
  flush();
  return t_.topLeftCorner(p_, p_);
}

Eigen::VectorXd LsAccumulator::qty() const {
  flush();
  return t_.col(p_).head(p_);
}

double LsAccumulator::rss_floor() const {
  flush();
  return t_(p_, p_) * t_(p_, p_);
}

double LsAccumulator::rss(const Eigen::VectorXd& theta) const {
  flush();
  const Eigen::VectorXd e =
      t_.topLeftCorner(p_, p_).triangularView<Eigen::Upper>() * theta - t_.col(p_).head(p_);
  return e.squaredNorm() + t_(p_, p_) * t_(p_, p_);
}

namespace {

// Equilibration D = diag(1/sqrt(A_ii)), 1 for a zero (never excited) column.
Eigen::VectorXd equilibration(const Eigen::MatrixXd& a) {
  Eigen::VectorXd d(a.rows());
  for (Eigen::Index i = 0; i < a.rows(); ++i) {
    d(i) = a(i, i) > 0.0 ? 1.0 / std::sqrt(a(i, i)) : 1.0;
  }
  return d;
}

struct Spectral {
  Eigen::VectorXd lambda;  // ascending
  Eigen::MatrixXd v;
  int rank = 0;
  double condition = 0.0;
  double cutoff = 0.0;  // lambda below this is treated as zero
};

Spectral spectral(const Eigen::MatrixXd& as, double sv_tol) {
  Spectral s;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(as);
  s.lambda = es.eigenvalues();
  s.v = es.eigenvectors();
  const double lmax = std::max(0.0, s.lambda.maxCoeff());
  s.cutoff = lmax * sv_tol * sv_tol;
  for (Eigen::Index i = 0; i < s.lambda.size(); ++i) {
    if (s.lambda(i) > s.cutoff && s.lambda(i) > 0.0) ++s.rank;
  }
  const double lmin = s.lambda.minCoeff();
  s.condition = (s.rank == as.rows() && lmin > 0.0) ? std::sqrt(lmax / lmin) : kInf;
  return s;
}

// Pseudo-inverse of a symmetric PSD matrix from its spectral decomposition.
Eigen::MatrixXd pinv(const Spectral& s) {
  const Eigen::Index p = s.lambda.size();
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(p, p);
  for (Eigen::Index i = 0; i < p; ++i) {
    if (s.lambda(i) > s.cutoff && s.lambda(i) > 0.0) {
      out.noalias() += s.v.col(i) * (s.v.col(i).transpose() / s.lambda(i));
    }
  }
  return out;
}

// Fills rank, condition, unidentifiable directions (in parameter units) for the full problem.
void identifiability(const Spectral& s, const Eigen::VectorXd& d, LsResult& r) {
  r.rank = s.rank;
  r.condition = s.condition;
  r.unidentifiable.clear();
  for (Eigen::Index i = 0; i < s.lambda.size(); ++i) {
    if (s.lambda(i) > s.cutoff && s.lambda(i) > 0.0) continue;
    Eigen::VectorXd u = d.cwiseProduct(s.v.col(i));
    const double m = u.cwiseAbs().maxCoeff();
    if (m > 0.0) u /= m;
    // Sign convention: largest entry positive.
    Eigen::Index imax = 0;
    u.cwiseAbs().maxCoeff(&imax);
    if (u(imax) < 0.0) u = -u;
    r.unidentifiable.push_back(u);
  }
}

// Sets std_error/covariance from the pseudo-inverse of the scaled sub-problem on `idx`.
void uncertainty(const Eigen::MatrixXd& as, const Eigen::VectorXd& d, const std::vector<int>& idx,
                 double sv_tol, LsResult& r) {
  const Eigen::Index p = as.rows();
  r.covariance = Eigen::MatrixXd::Zero(p, p);
  r.std_error = Eigen::VectorXd::Zero(p);
  if (idx.empty()) return;
  const auto m = static_cast<Eigen::Index>(idx.size());
  Eigen::MatrixXd sub(m, m);
  for (Eigen::Index i = 0; i < m; ++i)
    for (Eigen::Index j = 0; j < m; ++j) sub(i, j) = as(idx[static_cast<std::size_t>(i)], idx[static_cast<std::size_t>(j)]);
  const Spectral s = spectral(sub, sv_tol);
  const Eigen::MatrixXd inv = pinv(s);
  // Parameters with weight in a dropped direction are unidentifiable.
  std::vector<bool> unident(static_cast<std::size_t>(m), false);
  for (Eigen::Index k = 0; k < s.lambda.size(); ++k) {
    if (s.lambda(k) > s.cutoff && s.lambda(k) > 0.0) continue;
    for (Eigen::Index i = 0; i < m; ++i) {
      if (std::abs(s.v(i, k)) > 1e-3) unident[static_cast<std::size_t>(i)] = true;
    }
  }
  for (Eigen::Index i = 0; i < m; ++i) {
    const int gi = idx[static_cast<std::size_t>(i)];
    for (Eigen::Index j = 0; j < m; ++j) {
      const int gj = idx[static_cast<std::size_t>(j)];
      r.covariance(gi, gj) = r.sigma2 * d(gi) * inv(i, j) * d(gj);
    }
    r.std_error(gi) = unident[static_cast<std::size_t>(i)] ? kInf
                                                          : std::sqrt(std::max(0.0, r.covariance(gi, gi)));
  }
}

void finish_rss(const LsAccumulator& ne, LsResult& r, int dof_params) {
  r.n = ne.rows();
  r.rss = ne.rss(r.params);
  const double dof = static_cast<double>(r.n) - static_cast<double>(dof_params);
  r.sigma2 = dof > 0.0 ? r.rss / dof : 0.0;
}

}  // namespace

LsResult solve(const LsAccumulator& acc, const LsOptions& options) {
  const int p = acc.params();
  const Eigen::MatrixXd r = acc.r_factor();
  const Eigen::VectorXd z = acc.qty();
  // Column scaling D = diag(1 / |column of R|) = diag(1 / sqrt(A_ii)), 1 for a zero column.
  Eigen::VectorXd d(p);
  for (int i = 0; i < p; ++i) {
    const double nrm = r.col(i).norm();
    d(i) = nrm > 0.0 ? 1.0 / nrm : 1.0;
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(r * d.asDiagonal(),
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::VectorXd& sv = svd.singularValues();  // descending
  const Eigen::MatrixXd& u = svd.matrixU();
  const Eigen::MatrixXd& v = svd.matrixV();
  const double smax = sv(0);
  auto kept = [&](Eigen::Index k) { return sv(k) > 0.0 && sv(k) > options.sv_tol * smax; };

  LsResult res;
  res.params = Eigen::VectorXd::Zero(p);
  Eigen::MatrixXd inv2 = Eigen::MatrixXd::Zero(p, p);  // V S^-2 V^T over kept directions
  std::vector<bool> unident(static_cast<std::size_t>(p), false);
  for (Eigen::Index k = 0; k < p; ++k) {
    if (kept(k)) {
      ++res.rank;
      res.params += v.col(k) * (u.col(k).dot(z) / sv(k));
      inv2.noalias() += v.col(k) * (v.col(k).transpose() / (sv(k) * sv(k)));
      continue;
    }
    Eigen::VectorXd dir = d.cwiseProduct(v.col(k));
    Eigen::Index imax = 0;
    const double m = dir.cwiseAbs().maxCoeff(&imax);
    if (m > 0.0) dir /= (dir(imax) < 0.0 ? -m : m);  // max |.| = 1, largest entry positive
    res.unidentifiable.push_back(dir);
    for (Eigen::Index i = 0; i < p; ++i) {
      if (std::abs(v(i, k)) > 1e-3) unident[static_cast<std::size_t>(i)] = true;
    }
  }
  res.params = d.cwiseProduct(res.params);
  res.condition = res.rank == p ? smax / sv(p - 1) : kInf;
  finish_rss(acc, res, res.rank);
  res.covariance = res.sigma2 * (d.asDiagonal() * inv2 * d.asDiagonal());
  res.std_error.resize(p);
  for (int i = 0; i < p; ++i) {
    res.std_error(i) = unident[static_cast<std::size_t>(i)]
                           ? kInf
                           : std::sqrt(std::max(0.0, res.covariance(i, i)));
  }
  res.at_bound.assign(static_cast<std::size_t>(p), false);
  return res;
}

std::vector<CorrelatedPair> correlated_pairs(const LsResult& result, double threshold) {
  std::vector<CorrelatedPair> out;
  const Eigen::Index p = result.covariance.rows();
  for (Eigen::Index i = 0; i < p; ++i) {
    for (Eigen::Index j = i + 1; j < p; ++j) {
      const double si = result.std_error(i);
      const double sj = result.std_error(j);
      if (!(si > 0.0) || !(sj > 0.0) || std::isinf(si) || std::isinf(sj)) continue;
      const double rho = result.covariance(i, j) / (si * sj);
      if (std::abs(rho) > threshold) {
        out.push_back({static_cast<int>(i), static_cast<int>(j), rho});
      }
    }
  }
  std::sort(out.begin(), out.end(), [](const CorrelatedPair& a, const CorrelatedPair& b) {
    return std::abs(a.correlation) > std::abs(b.correlation);
  });
  return out;
}

LsResult solve_box(const LsAccumulator& ne, std::span<const double> lower,
                   std::span<const double> upper, const LsOptions& options) {
  const int p = ne.params();
  const auto pu = static_cast<std::size_t>(p);
  if (lower.size() != pu || upper.size() != pu) {
    throw std::invalid_argument("solve_box: bounds have the wrong size");
  }
  for (std::size_t i = 0; i < pu; ++i) {
    if (std::isnan(lower[i]) || std::isnan(upper[i]) || lower[i] == kInf || upper[i] == -kInf ||
        lower[i] > upper[i]) {
      throw std::invalid_argument("solve_box: bounds of parameter " + std::to_string(i) +
                                  " are not an interval");
    }
  }
  const Eigen::MatrixXd& a = ne.xtx();
  const Eigen::VectorXd d = equilibration(a);
  const Eigen::MatrixXd as = d.asDiagonal() * a * d.asDiagonal();
  const Eigen::VectorXd bs = d.cwiseProduct(ne.xty());
  // Scaled bounds: theta = D phi, D > 0.
  Eigen::VectorXd lo(p), hi(p);
  for (int i = 0; i < p; ++i) {
    lo(i) = lower[static_cast<std::size_t>(i)] / d(i);
    hi(i) = upper[static_cast<std::size_t>(i)] / d(i);
  }
  enum class State : std::uint8_t { free, at_lower, at_upper };
  std::vector<State> state(pu, State::free);
  // Start at the feasible point closest to 0; whatever sits on a bound starts held there.
  Eigen::VectorXd phi(p);
  for (int i = 0; i < p; ++i) {
    const auto iu = static_cast<std::size_t>(i);
    phi(i) = std::clamp(0.0, lo(i), hi(i));
    if (phi(i) == lo(i)) state[iu] = State::at_lower;
    else if (phi(i) == hi(i)) state[iu] = State::at_upper;
  }

  // Minimiser over the free parameters with the held ones fixed (pseudo-inverse, min-norm).
  auto solve_free = [&]() {
    std::vector<int> f;
    for (int i = 0; i < p; ++i) {
      if (state[static_cast<std::size_t>(i)] == State::free) f.push_back(i);
    }
    Eigen::VectorXd z = phi;
    if (f.empty()) return z;
    const auto m = static_cast<Eigen::Index>(f.size());
    Eigen::MatrixXd sub(m, m);
    Eigen::VectorXd rhs(m);
    Eigen::VectorXd held = phi;
    for (int i : f) held(i) = 0.0;
    const Eigen::VectorXd coupling = as * held;
    for (Eigen::Index r = 0; r < m; ++r) {
      const int gr = f[static_cast<std::size_t>(r)];
      rhs(r) = bs(gr) - coupling(gr);
      for (Eigen::Index c = 0; c < m; ++c) sub(r, c) = as(gr, f[static_cast<std::size_t>(c)]);
    }
    const Eigen::VectorXd zs = pinv(spectral(sub, options.sv_tol)) * rhs;
    for (Eigen::Index r = 0; r < m; ++r) z(f[static_cast<std::size_t>(r)]) = zs(r);
    return z;
  };

  const int max_it = options.max_iterations > 0 ? options.max_iterations : 10 * p + 10;
  const double tol =
      1e-11 * std::max(bs.cwiseAbs().maxCoeff(), 1e-300) * std::sqrt(static_cast<double>(p));
  int it = 0;
  int just_released = -1;
  for (int step = 0; step < 4 * max_it && it < max_it; ++step) {
    const Eigen::VectorXd z = solve_free();
    // Largest step alpha in [0, 1] towards z that stays inside the box.
    double alpha = 1.0;
    int blocking = -1;
    for (int i = 0; i < p; ++i) {
      if (state[static_cast<std::size_t>(i)] != State::free) continue;
      const double dz = z(i) - phi(i);
      if (z(i) < lo(i) && dz < 0.0) {
        const double ai = (lo(i) - phi(i)) / dz;
        if (ai < alpha) { alpha = ai; blocking = i; }
      } else if (z(i) > hi(i) && dz > 0.0) {
        const double ai = (hi(i) - phi(i)) / dz;
        if (ai < alpha) { alpha = ai; blocking = i; }
      }
    }
    if (blocking < 0) {
      phi = z;
      // Optimality of the held parameters: gradient g = As phi - bs must point out of the box
      // (g_i >= 0 at a lower bound, g_i <= 0 at an upper one); release the worst violator.
      const Eigen::VectorXd g = as * phi - bs;
      int worst = -1;
      double viol = tol;
      for (int i = 0; i < p; ++i) {
        const auto iu = static_cast<std::size_t>(i);
        if (lo(i) == hi(i)) continue;  // fixed parameter
        const double v = state[iu] == State::at_lower ? -g(i) : state[iu] == State::at_upper ? g(i) : 0.0;
        if (v > viol) { viol = v; worst = i; }
      }
      if (worst < 0) break;  // optimal (KKT conditions hold)
      state[static_cast<std::size_t>(worst)] = State::free;
      just_released = worst;
      ++it;
      continue;
    }
    // Anti-cycling at rounding level: the parameter just released cannot move inwards.
    if (blocking == just_released && alpha <= 0.0) {
      state[static_cast<std::size_t>(blocking)] =
          z(blocking) < lo(blocking) ? State::at_lower : State::at_upper;
      break;
    }
    phi += alpha * (z - phi);
    // The blocking parameter lands exactly on the bound it hit; any other free parameter
    // that reached a bound within rounding while heading out is held there too.
    for (int i = 0; i < p; ++i) {
      const auto iu = static_cast<std::size_t>(i);
      if (state[iu] != State::free) continue;
      const double scale = 1e-14 * std::max(1.0, std::abs(phi(i)));
      if (z(i) < lo(i) && (i == blocking || phi(i) <= lo(i) + scale)) {
        phi(i) = lo(i);
        state[iu] = State::at_lower;
      } else if (z(i) > hi(i) && (i == blocking || phi(i) >= hi(i) - scale)) {
        phi(i) = hi(i);
        state[iu] = State::at_upper;
      }
    }
    just_released = -1;
  }

  LsResult r;
  r.iterations = it;
  r.params = d.cwiseProduct(phi);
  r.at_bound.assign(pu, false);
  std::vector<int> idx;
  for (int i = 0; i < p; ++i) {
    const auto iu = static_cast<std::size_t>(i);
    if (state[iu] == State::at_lower) {
      r.params(i) = lower[iu];
      r.at_bound[iu] = true;
    } else if (state[iu] == State::at_upper) {
      r.params(i) = upper[iu];
      r.at_bound[iu] = true;
    } else {
      idx.push_back(i);
    }
  }
  const Spectral s = spectral(as, options.sv_tol);
  identifiability(s, d, r);
  finish_rss(ne, r, static_cast<int>(idx.size()));
  uncertainty(as, d, idx, options.sv_tol, r);
  return r;
}

LsResult solve_bounded(const LsAccumulator& ne, std::span<const double> lower,
                       const LsOptions& options) {
  const std::vector<double> upper(lower.size(), kInf);
  return solve_box(ne, lower, upper, options);
}

LsResult solve_nonneg(const LsAccumulator& ne, const LsOptions& options) {
  const std::vector<double> zero(static_cast<std::size_t>(ne.params()), 0.0);
  return solve_bounded(ne, zero, options);
}

CvResult cross_validate(std::span<const LsAccumulator> folds, std::span<const double> lower,
                        const LsOptions& options) {
  if (folds.size() < 2) throw std::invalid_argument("cross_validate: need at least 2 folds");
  const int p = folds.front().params();
  CvResult cv;
  cv.folds = static_cast<int>(folds.size());
  for (std::size_t f = 0; f < folds.size(); ++f) {
    LsAccumulator train(p);
    for (std::size_t g = 0; g < folds.size(); ++g) {
      if (g != f) train.merge(folds[g]);
    }
    const LsResult fit = lower.empty() ? solve(train, options) : solve_bounded(train, lower, options);
    const double before = folds[f].yty();
    const double after = folds[f].rss(fit.params);
    cv.ss_before += before;
    cv.ss_after += after;
    cv.fold_explained.push_back(before > 0.0 ? 1.0 - after / before : 0.0);
  }
  cv.explained = cv.ss_before > 0.0 ? 1.0 - cv.ss_after / cv.ss_before : 0.0;
  return cv;
}

CvResult cross_validate(std::size_t n_rows, int params, int k, const RowSource& source,
                        std::span<const double> lower, const LsOptions& options) {
  if (k < 2) throw std::invalid_argument("cross_validate: k must be >= 2");
  if (n_rows < static_cast<std::size_t>(k)) throw std::invalid_argument("cross_validate: fewer rows than folds");
  std::vector<LsAccumulator> folds;
  folds.reserve(static_cast<std::size_t>(k));
  for (int f = 0; f < k; ++f) folds.emplace_back(params);
  std::vector<double> x(static_cast<std::size_t>(params));
  const auto ku = static_cast<std::size_t>(k);
  for (std::size_t i = 0; i < n_rows; ++i) {
    double y = 0.0;
    double w = 1.0;
    if (!source(i, x, y, w)) continue;
    const std::size_t f = i * ku / n_rows;  // floor(i k / n): contiguous blocks
    folds[f].add_row(x, y, w);
  }
  return cross_validate(std::span<const LsAccumulator>(folds), lower, options);
}

}  // namespace ff::lab
