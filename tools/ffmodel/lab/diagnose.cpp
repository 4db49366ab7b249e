#include "tools/ffmodel/lab/diagnose.hpp"

#include "model/rnea.hpp"
#include "tools/ffmodel/lab/candidates.hpp"
#include "tools/ffmodel/lab/parallel.hpp"
#include "tools/ffmodel/lab/plausibility.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numeric>

namespace ff::ffmodel::lablib {

namespace {
using namespace detail;
constexpr double kNegInf = -std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
static_assert(kFolds == kFoldsDetail);
using JU = std::size_t;
inline JU u(int i) { return static_cast<JU>(i); }

struct Kept {
  CandidateFit fit;
  const CandidateDef* def = nullptr;
  int shape = 0;
  lab::LsResult full;
};
struct JointWork {
  JointDiagnosis d;
  JointView v;
  std::vector<std::shared_ptr<std::vector<double>>> storage;
  std::vector<CandidateDef> defs;
  double ss_before = 0.0;
  std::size_t n_moving = 0;
  std::vector<Kept> kept;  // one per def, in def order
  double smooth_explained = kNegInf;  // quadratic in q (the ripple's smooth rival)
  PlausibilityContext ctx;
};

// Held-out explained fraction of fits of `ncols` columns alone on the residual (no shapes).
double explained_alone(const JointView& v, int ncols, const std::function<void(std::size_t, double*)>& fill,
                       double ss_before) {
  const auto folds = fold_accumulators(v, ncols, &fill, false);
  const Evaluated e = evaluate({folds}, std::vector<double>(u(ncols), kNegInf));
  return ss_before > 0 ? (ss_before - e.ss_after) / ss_before : 0.0;
}

PlausibilityContext context_of(const model::Model& m, const log::Log& lg, const Prediction& p, int j,
                               double rated_payload_kg) {
  PlausibilityContext c;
  c.rated_payload_kg = rated_payload_kg;
  const auto& f = m.friction(j);
  const auto& jm = m.joint(j);
  c.peak_torque_Nm = jm.kt_joint_Nm_per_A * jm.peak_current_A * (f.kt_effective_Nm_per_A() / f.kt_Nm_per_A());
  c.rated_current_A = jm.rated_current_A;
  c.kt_ratio_config = f.kt_effective_Nm_per_A() / f.kt_Nm_per_A();
  c.presliding_min_rad = 0.01 * 3.14159265358979323846 / 180.0;
  c.ddq_raw_difference = lab::ddq_derived_unfiltered(lg, j);
  // Effective inertia M_jj along the log (at most 1000 rows, evenly spaced).
  const std::size_t step = std::max<std::size_t>(1, lg.rows / 1000);
  model::Workspace ws(m);
  model::VecJ q(m.joints());
  double mn = std::numeric_limits<double>::infinity(), sum = 0.0;
  std::size_t cnt = 0;
  for (std::size_t r = 0; r < lg.rows; r += step) {
    for (int k = 0; k < m.joints(); ++k) q[k] = lg.q_rad[u(k)][r];
    model::mass_matrix(m, ws, q);
    mn = std::min(mn, ws.M(j, j));
    sum += ws.M(j, j);
    ++cnt;
  }
  c.inertia_min_kg_m2 = cnt ? mn : 0.0;
  c.inertia_mean_kg_m2 = cnt ? sum / static_cast<double>(cnt) : 0.0;
  // Coulomb level, viscous coefficient, temperature and speed ranges over the moving rows.
  double cs = 0.0, fvs = 0.0;
  std::size_t n = 0;
  c.temp_lo_C = std::numeric_limits<double>::infinity();
  c.temp_hi_C = -c.temp_lo_C;
  for (std::size_t r = 0; r < lg.rows; r += step) {
    model::EffectInput in;
    in.dq_rad_s = lg.dq_rad_s[u(j)][r];
    in.temp_C = p.temp_C[u(j)][r];
    cs += coulomb_level_Nm(f, in);
    fvs += f.table_at(in.temp_C).fv * f.table_effort_to_Nm() * f.rad_s_to_table_velocity();
    c.temp_lo_C = std::min(c.temp_lo_C, in.temp_C);
    c.temp_hi_C = std::max(c.temp_hi_C, in.temp_C);
    ++n;
  }
  for (int e = 0; e < f.effect_count(); ++e)
    if (f.effect(e).kind == model::EffectKind::viscous) fvs += f.effect(e).p[0] * static_cast<double>(n);
  for (double x : lg.dq_rad_s[u(j)]) c.speed_max_rad_s = std::max(c.speed_max_rad_s, std::abs(x));
  c.coulomb_Nm = n ? cs / static_cast<double>(n) : 0.0;
  c.viscous_Nm_s_per_rad = n ? fvs / static_cast<double>(n) : 0.0;
  return c;
}


}  // namespace

Result<Diagnosis> diagnose_joints(const model::Model& m, const log::Log& lg, const Prediction& p,
                           const std::vector<int>& joints0, const DiagnoseOptions& options) {
  return guarded([&]() -> Diagnosis {
  Diagnosis out;
  out.rated_payload_kg = options.rated_payload_kg;
  if (out.rated_payload_kg <= 0.0) {
    double arm = 0.0;
    for (int j = 0; j < m.joints(); ++j) arm += m.link_without_payload(j).mass_kg;
    out.rated_payload_kg = 0.15 * arm;
    out.rated_payload_estimated = true;
  }
  // Long logs: the candidate search uses every stride-th row (at most kDiagnoseMaxRows rows;
  // neighbouring samples of a 1 kHz log carry nearly the same information). The folds stay
  // contiguous time blocks; the scores (rmse, noise, whiteness) use every row.
  const std::size_t stride = std::max<std::size_t>(1, (lg.rows + kDiagnoseMaxRows - 1) / kDiagnoseMaxRows);
  const auto load = load_columns(m, lg, p, stride);
  const int n = m.joints();
  // Every joint of the model is prepared (the payload is fitted over all moving joints); the
  // candidates are fitted only for the requested ones.
  std::vector<std::unique_ptr<JointWork>> all(u(n));
  std::vector<std::uint8_t> requested(u(n), 0);
  for (int j : joints0) requested[u(j)] = 1;
  lab::parallel_for(u(n), [&](std::size_t ju) {
    auto w = std::make_unique<JointWork>();
    const int j = static_cast<int>(ju);
    JointDiagnosis& d = w->d;
    d.joint0 = j;
    d.score = score_joint(lg, p, j);
    const double sigma = d.score.noise.sigma;
    d.at_noise_floor = d.score.moving.n == 0 ||
                       (d.score.moving.rmse <= kNoiseFloorFactor * sigma && d.score.whiteness.white);
    JointView& v = w->v;
    v.m = &m;
    v.lg = &lg;
    v.p = &p;
    v.j = j;
    v.epn = effort_per_Nm(m, j, lg.effort_kind);
    v.base = base_columns(m.friction(j));
    v.stride = stride;
    load_of(v, p, load, stride);
    // Candidates are scored ALONE on the residual (the existing friction is not re-fitted in
    // the cross-validation: with contiguous time blocks of a speed-stepped experiment a
    // re-fitted eq. (9) polynomial extrapolates to the held-out speeds, and every candidate
    // would then "explain" that extrapolation error). add re-fits them jointly.
    const auto res_folds = fold_accumulators(v, 1, nullptr, false);
    w->ss_before = ss_of(res_folds);
    w->n_moving = rows_of(res_folds);
    if (d.score.moving.n > 0 &&
        (w->n_moving < kMinRowsPerFold * static_cast<std::size_t>(kFolds) ||
         w->n_moving - max_fold_rows(res_folds) < kMinRowsPerFold * static_cast<std::size_t>(kFolds - 1))) {
      d.scored = false;
      d.not_scored = fmt("%zu moving rows (every %zu-th row), %zu of them in one of the %d held-out time blocks: fewer "
                         "than %zu per block on average, or a block whose training rows are that few; no candidate is "
                         "scored (record a longer log)",
                         w->n_moving, stride, max_fold_rows(res_folds), kFolds, kMinRowsPerFold);
    }
    if (requested[ju] && d.scored && d.score.moving.n > 0) {
      w->defs = candidate_defs(v, &d.skipped, &w->storage);
      w->ctx = context_of(m, lg, p, j, out.rated_payload_kg);
    }
    w->kept.resize(w->defs.size());
    all[ju] = std::move(w);
  });
  // Every (joint, candidate), the ones with more regressor work first (balance).
  std::vector<std::pair<std::size_t, std::size_t>> tasks;
  for (std::size_t k = 0; k < all.size(); ++k)
    for (std::size_t i = 0; i < all[k]->defs.size(); ++i) tasks.emplace_back(k, i);
  auto cost = [&](const std::pair<std::size_t, std::size_t>& t) {
    const CandidateDef& def = all[t.first]->defs[t.second];
    return def.shapes.size() * u(def.ncols + 2) * u(def.ncols + 2);
  };
  std::stable_sort(tasks.begin(), tasks.end(), [&](const auto& a, const auto& b) { return cost(a) > cost(b); });
  lab::parallel_for(tasks.size(), [&](std::size_t t) {
    JointWork& w = *all[tasks[t].first];
    const CandidateDef& def = w.defs[tasks[t].second];
    std::vector<std::vector<lab::LsAccumulator>> per_shape;
    for (const auto& s : def.shapes)
      per_shape.push_back(fold_accumulators(w.v, def.ncols, &s.fill, false, def.y_add ? &def.y_add : nullptr));
    Evaluated e = evaluate(per_shape, def.lower);
    const double ss_before = w.ss_before;
    CandidateFit c;
    c.effect = std::string(model::effect_info(def.kind).name);
    c.joint0 = w.v.j;
    c.explained = ss_before > 0 ? (ss_before - e.ss_after) / ss_before : 0.0;
    c.rmse_after = w.n_moving ? std::sqrt(e.ss_after / static_cast<double>(w.n_moving)) : 0.0;
    if (e.theta.size() > 0) {
      const Shape& sh = def.shapes[u(e.best_shape)];
      c.params = def.params(sh, e.theta.data());
      c.shape = sh.label;
    }
    c.why = std::string(model::effect_info(def.kind).physics);
    w.kept[tasks[t].second] = {c, &def, e.best_shape, std::move(e.full)};
  });
  // The ripple's smooth rival: a quadratic in the joint angle (an offset or a gravity error
  // over a short travel), scored the same way.
  lab::parallel_for(all.size(), [&](std::size_t k) {
    JointWork& w = *all[k];
    const bool ripple = std::any_of(w.defs.begin(), w.defs.end(),
                                    [](const CandidateDef& d) { return d.kind == model::EffectKind::position_ripple; });
    if (!ripple) return;
    const auto& qv = lg.q_rad[k];
    double qm = 0.0;
    for (double x : qv) qm += x;
    qm /= static_cast<double>(std::max<std::size_t>(1, qv.size()));
    const double epn = w.v.epn;
    w.smooth_explained = explained_alone(w.v, 3, [&qv, qm, epn](std::size_t r, double* o) {
      const double x = qv[r] - qm;
      o[0] = epn;
      o[1] = x * epn;
      o[2] = x * x * epn;
    }, w.ss_before);
  });
  // Claims: held-out explained, noise floor, physical bounds, the ripple's smooth rival.
  for (auto& wp : all) {
    JointWork& w = *wp;
    for (Kept& k : w.kept) {
      CandidateFit& c = k.fit;
      const Plausibility pl = judge(c.effect, c.params, w.ctx);
      c.meaning = pl.meaning;
      if (!pl.ok) {
        c.rejected = true;
        c.bound = "rejected: its best fit breaks the bound " + pl.bound;
      }
      c.claimed = !w.d.at_noise_floor && c.explained >= kClaimExplained && !c.rejected;
      if (c.claimed && c.effect == "position_ripple" &&
          !(c.explained >= 1.25 * w.smooth_explained && c.explained - w.smooth_explained >= kClaimExplained)) {
        c.claimed = false;
        c.bound = fmt("not claimed: a smooth (quadratic) function of the angle explains %.3f of %.3f: an offset or a "
                      "gravity error, not a periodic one",
                      w.smooth_explained, c.explained);
      }
    }
  }

  // ---- the payload: one arm-level fit over every moving joint (docs/lab-effects.md) ----
  PayloadVerdict& pv = out.payload;
  std::vector<int> arm;
  for (int j = 0; j < n; ++j)
    if (all[u(j)]->d.score.moving.n > 0 && all[u(j)]->d.scored) arm.push_back(j);
  std::vector<double> pay_explained(u(n), kNaN), pay_rmse(u(n), kNaN), pay_rms(u(n), 0.0);
  std::vector<double> Y;
  if (!arm.empty()) {
    Y = payload_columns(m, lg, stride);
    pv.tried = true;
    // Rows weighted by 1 / noise^2 of their joint, so that joints with large efforts do not
    // dominate the shared parameters; per joint and fold accumulators (4 columns).
    std::vector<double> wgt(u(n), 1.0);
    std::vector<std::vector<lab::LsAccumulator>> acc(u(n));
    lab::parallel_for(arm.size(), [&](std::size_t a) {
      const int j = arm[a];
      const double s = all[u(j)]->d.score.noise.sigma;
      wgt[u(j)] = s > 0 ? 1.0 / (s * s) : 1.0;
      const double epn = all[u(j)]->v.epn;
      const std::size_t stride4 = u(n) * 4;
      std::function<void(std::size_t, double*)> fill = [&Y, stride4, stride, j, epn](std::size_t r, double* o) {
        for (int c = 0; c < 4; ++c) o[c] = Y[(r / stride) * stride4 + u(j) * 4 + u(c)] * epn;
      };
      acc[u(j)] = fold_accumulators(all[u(j)]->v, 4, &fill, false);
    });
    const std::vector<double> lower = {0.0, kNegInf, kNegInf, kNegInf};
    // Weighted training sums built from the normal equations of each (joint, fold).
    auto solve_folds = [&](int except) {
      Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
      Eigen::Vector4d b = Eigen::Vector4d::Zero();
      double c = 0.0;
      for (int j : arm)
        for (int f = 0; f < kFolds; ++f) {
          if (f == except || acc[u(j)][u(f)].rows() == 0) continue;
          A += wgt[u(j)] * acc[u(j)][u(f)].xtx();
          b += wgt[u(j)] * acc[u(j)][u(f)].xty();
          c += wgt[u(j)] * acc[u(j)][u(f)].yty();
        }
      // An accumulator with these normal equations (weighted sums over joints and folds): the
      // rows of their Cholesky factor R (R^T R = A, R^T z = b) and one row for the rss floor.
      lab::LsAccumulator t(4);
      Eigen::LLT<Eigen::Matrix4d> llt(A + 1e-12 * A.trace() * Eigen::Matrix4d::Identity());
      const Eigen::Matrix4d R = llt.matrixU();
      const Eigen::Vector4d z = R.transpose().triangularView<Eigen::Lower>().solve(b);
      const double rho2 = std::max(0.0, c - z.squaredNorm());
      std::vector<double> x(4);
      for (int i = 0; i < 4; ++i) {
        for (int k = 0; k < 4; ++k) x[u(k)] = R(i, k);
        t.add_row(x, z[i]);
      }
      x.assign(4, 0.0);
      t.add_row(x, std::sqrt(rho2));
      return lab::solve_bounded(t, lower).params;
    };
    std::vector<double> held(u(n), 0.0);
    for (int f = 0; f < kFolds; ++f) {
      const Eigen::VectorXd th = solve_folds(f);
      for (int j : arm)
        if (acc[u(j)][u(f)].rows()) held[u(j)] += acc[u(j)][u(f)].rss(th);
    }
    const Eigen::VectorXd th = solve_folds(-1);
    const double mkg = th[0];
    const double inv = mkg > 1e-9 ? 1.0 / mkg : 0.0;
    pv.params = {{"mass_kg", mkg}, {"cx_m", th[1] * inv}, {"cy_m", th[2] * inv}, {"cz_m", th[3] * inv}};
    for (int j : arm) {
      const JointWork& w = *all[u(j)];
      pay_explained[u(j)] = w.ss_before > 0 ? (w.ss_before - held[u(j)]) / w.ss_before : 0.0;
      pay_rmse[u(j)] = w.n_moving ? std::sqrt(held[u(j)] / static_cast<double>(w.n_moving)) : kNaN;
      // rms of the fitted payload torque on the joint (effort units), moving rows used.
      Eigen::Matrix4d At = Eigen::Matrix4d::Zero();
      for (int f = 0; f < kFolds; ++f)
        if (acc[u(j)][u(f)].rows()) At += acc[u(j)][u(f)].xtx();
      const Eigen::Vector4d t4 = th.head<4>();
      pay_rms[u(j)] = w.n_moving ? std::sqrt(std::max(0.0, t4.dot(At * t4)) / static_cast<double>(w.n_moving)) : 0.0;
      if (pay_rms[u(j)] >= kPayloadLoadsFactor * w.d.score.noise.sigma) pv.loads0.push_back(j);
    }
    // Plausibility of the one fit (bounds of the payload rows of the table).
    PlausibilityContext pc;
    pc.rated_payload_kg = out.rated_payload_kg;
    const Plausibility pl = judge("payload", pv.params, pc);
    std::string joints_text;
    for (int j : pv.loads0) joints_text += (joints_text.empty() ? "" : ", ") + std::to_string(j + 1);
    if (!pl.ok) {
      pv.reason = "rejected: the arm-level fit (" + pl.meaning + ") breaks the bound " + pl.bound;
    } else if (pv.loads0.empty()) {
      pv.reason = "not claimed: the fitted payload (" + pl.meaning + ") loads no joint above its noise";
    } else {
      pv.claimed = true;
      for (int j : pv.loads0) {
        const JointWork& w = *all[u(j)];
        const double ex = pay_explained[u(j)];
        if (w.d.at_noise_floor) {
          pv.claimed = false;
          pv.reason = fmt("refuted by joint %d: the payload fitted over the arm (%s) would change its effort by %.3g rms "
                          "(%.1f x its noise), but the joint is at its noise floor",
                          j + 1, pl.meaning.c_str(), pay_rms[u(j)], pay_rms[u(j)] / w.d.score.noise.sigma);
          break;
        }
        if (ex < kClaimExplained) {
          pv.claimed = false;
          pv.reason = fmt("refuted by joint %d: the payload fitted over the arm (%s) loads it (%.3g rms, %.1f x its "
                          "noise) but explains only %.3f of its residual on held-out data",
                          j + 1, pl.meaning.c_str(), pay_rms[u(j)], pay_rms[u(j)] / w.d.score.noise.sigma, ex);
          break;
        }
      }
      if (pv.claimed)
        pv.reason = "claimed: one fit over the arm (" + pl.meaning + ") explains every joint it loads (" + joints_text + ")";
    }
  }
  // The payload's entry in each requested joint's list; joint-level alternatives (Kt, offset)
  // on the joints it loads are then scored on top of it (what they add to the payload).
  for (int j : joints0) {
    JointWork& w = *all[u(j)];
    if (!pv.tried || !w.d.scored || w.d.score.moving.n == 0) continue;
    CandidateFit c;
    c.effect = "payload";
    c.joint0 = j;
    c.explained = pay_explained[u(j)];
    c.rmse_after = pay_rmse[u(j)];
    c.params = pv.params;
    c.why = std::string(model::effect_info(model::EffectKind::payload).physics) + " (one fit over the arm)";
    const bool loads = std::find(pv.loads0.begin(), pv.loads0.end(), j) != pv.loads0.end();
    c.claimed = pv.claimed && (loads || c.explained >= kClaimExplained) && !w.d.at_noise_floor;
    c.rejected = pv.reason.rfind("rejected", 0) == 0;
    c.bound = c.claimed || !pv.claimed ? pv.reason : "the arm's payload does not load this joint above its noise";
    PlausibilityContext pc;
    pc.rated_payload_kg = out.rated_payload_kg;
    c.meaning = judge("payload", pv.params, pc).meaning;
    if (c.claimed) {
      const double epn = w.v.epn;
      const std::size_t stride4 = u(n) * 4;
      const Eigen::Vector4d th(pv.params.at("mass_kg"), pv.params.at("cx_m") * pv.params.at("mass_kg"),
                               pv.params.at("cy_m") * pv.params.at("mass_kg"), pv.params.at("cz_m") * pv.params.at("mass_kg"));
      std::function<double(std::size_t)> minus_payload = [&Y, stride4, stride, j, epn, th](std::size_t r) {
        double t = 0.0;
        for (int k = 0; k < 4; ++k) t += Y[(r / stride) * stride4 + u(j) * 4 + u(k)] * th[k];
        return -t * epn;
      };
      const double ss_pay = w.ss_before * (1.0 - c.explained);
      for (Kept& k : w.kept) {
        if (!k.def || (k.def->kind != model::EffectKind::torque_constant && k.def->kind != model::EffectKind::current_offset))
          continue;
        const auto folds = fold_accumulators(w.v, k.def->ncols, &k.def->shapes[0].fill, false, &minus_payload);
        const Evaluated e = evaluate({folds}, k.def->lower);
        const double extra = w.ss_before > 0 ? (ss_pay - e.ss_after) / w.ss_before : 0.0;
        k.fit.params = k.def->params(k.def->shapes[0], e.theta.data());
        k.fit.meaning = judge(k.fit.effect, k.fit.params, w.ctx).meaning;
        if (extra < kClaimExplained) {
          if (k.fit.claimed)
            k.fit.bound = fmt("not claimed: the arm-level payload explains this joint's error; on top of it %s adds %.3f",
                              k.fit.effect.c_str(), extra);
          k.fit.claimed = false;
        } else {
          k.fit.explained = extra;
          k.fit.rmse_after = w.n_moving ? std::sqrt(e.ss_after / static_cast<double>(w.n_moving)) : 0.0;
          k.fit.bound = "scored on top of the arm-level payload (explained = what it adds)";
          const Plausibility pl = judge(k.fit.effect, k.fit.params, w.ctx);
          k.fit.claimed = pl.ok && !w.d.at_noise_floor;
          if (!pl.ok) {
            k.fit.rejected = true;
            k.fit.bound = "rejected: its best fit breaks the bound " + pl.bound;
          }
        }
      }
    }
    w.kept.push_back({c, nullptr, 0, {}});
  }
  // The ambiguity checks of every joint (a claimed candidate against the existing friction;
  // pairs of claimed candidates) as one task list; their findings are collected in the
  // order the checks are listed, per joint.
  struct Check {
    std::size_t joint = 0;
    std::size_t a = 0;
    std::size_t b = 0;  // == a: candidate a against the existing friction
    std::optional<Ambiguity> found;
  };
  std::vector<Check> checks;
  std::vector<std::size_t> work_of;
  for (int j : joints0) work_of.push_back(u(j));
  for (std::size_t k : work_of) {
    std::vector<Kept>& kept = all[k]->kept;
    std::stable_sort(kept.begin(), kept.end(), [](const Kept& a, const Kept& b) {
      if (a.fit.claimed != b.fit.claimed) return a.fit.claimed;
      return a.fit.explained > b.fit.explained;
    });
    // Ambiguity 1: a claimed candidate's parameter nearly collinear with an existing friction
    // parameter (the data cannot tell the new effect from re-scaled existing friction).
    for (std::size_t a = 0; a < kept.size(); ++a)
      if (kept[a].fit.claimed && kept[a].def && !all[k]->v.base.empty()) checks.push_back({k, a, a, std::nullopt});
    // Ambiguity 2: two claimed candidates with near-equal held-out scores (within 10 % of the
    // better one) or whose joint fit has near-collinear parameters.
    for (std::size_t a = 0; a < kept.size(); ++a) {
      if (!kept[a].fit.claimed || !kept[a].def) continue;
      for (std::size_t b = a + 1; b < kept.size(); ++b) {
        if (!kept[b].fit.claimed || !kept[b].def) continue;
        if (kept[b].fit.explained < 0.5 * kept[a].fit.explained) continue;
        checks.push_back({k, a, b, std::nullopt});
      }
    }
  }
  lab::parallel_for(checks.size(), [&](std::size_t oi) {
    Check& c = checks[oi];
    const JointWork& w = *all[c.joint];
    const JointView& v = w.v;
    const std::vector<Kept>& kept = w.kept;
    const std::size_t nb = v.base.size();
    if (c.a == c.b) {
      const Kept& k = kept[c.a];
      const auto folds = fold_accumulators(v, k.def->ncols, &k.def->shapes[u(k.shape)].fill, true,
                                           k.def->y_add ? &k.def->y_add : nullptr);
      const lab::LsResult full = lab::solve_bounded(merged(folds, -1), lower_bounds(v, k.def->lower));
      for (const auto& pr : lab::correlated_pairs(full, 0.95)) {
        const int a = std::min(pr.i, pr.j), b = std::max(pr.i, pr.j);
        if (a < static_cast<int>(nb) && b >= static_cast<int>(nb)) {
          c.found = Ambiguity{{k.fit.effect, v.base[u(a)].effect},
                              fmt("near-collinear regressors: the %s fit and the existing %s are correlated "
                                  "(r = %.3f)",
                                  k.fit.effect.c_str(), v.base[u(a)].name.c_str(), pr.correlation)};
          break;
        }
      }
      return;
    }
    const double ea = kept[c.a].fit.explained, eb = kept[c.b].fit.explained;
    std::string reason;
    if (ea - eb <= 0.1 * ea) reason = fmt("near-equal held-out scores (%.3f vs %.3f)", ea, eb);
    const CandidateDef& da = *kept[c.a].def;
    const CandidateDef& db = *kept[c.b].def;
    const Shape& sa = da.shapes[u(kept[c.a].shape)];
    const Shape& sb = db.shapes[u(kept[c.b].shape)];
    const int nab = da.ncols + db.ncols;
    std::function<void(std::size_t, double*)> both = [&](std::size_t r, double* o) {
      sa.fill(r, o);
      sb.fill(r, o + da.ncols);
    };
    std::function<double(std::size_t)> yadd = [&](std::size_t r) {
      return (da.y_add ? da.y_add(r) : 0.0) + (db.y_add ? db.y_add(r) : 0.0);
    };
    const auto folds = fold_accumulators(v, nab, &both, true, &yadd);
    auto lower = lower_bounds(v, da.lower);
    lower.insert(lower.end(), db.lower.begin(), db.lower.end());
    const lab::LsResult jr = lab::solve_bounded(merged(folds, -1), lower);
    for (const auto& pr : lab::correlated_pairs(jr, 0.95)) {
      const int lo = std::min(pr.i, pr.j), hi = std::max(pr.i, pr.j);
      const int sa0 = static_cast<int>(nb), sb0 = sa0 + da.ncols;
      if (lo >= sa0 && lo < sb0 && hi >= sb0) {
        reason += (reason.empty() ? "" : "; ") + fmt("near-collinear regressors (parameter correlation %.3f)", pr.correlation);
        break;
      }
    }
    if (!reason.empty()) c.found = Ambiguity{{kept[c.a].fit.effect, kept[c.b].fit.effect}, reason};
  });
  for (std::size_t k : work_of) {
    JointDiagnosis& d = all[k]->d;
    for (auto& c : checks)
      if (c.joint == k && c.found) d.ambiguous.push_back(std::move(*c.found));
    for (auto& kp : all[k]->kept) d.candidates.push_back(std::move(kp.fit));
    if (!d.scored) d.skipped.push_back("every candidate: " + d.not_scored);
    out.joints.push_back(std::move(d));
  }
  return out;
  });
}

Json diagnose_json(const log::Log& lg, const Diagnosis& dg) {
  Json out;
  out["effort_unit"] = std::string(log::effort_unit(lg.effort_kind));
  out["log"] = lg.file;
  out["rows"] = lg.rows;
  out["claim_threshold_explained"] = kClaimExplained;
  out["noise_floor_factor"] = kNoiseFloorFactor;
  out["folds"] = kFolds;
  out["min_rows_per_fold"] = detail::kMinRowsPerFold;
  out["rated_payload_kg"] = num(dg.rated_payload_kg);
  out["rated_payload_estimated"] = dg.rated_payload_estimated;
  Json pay;
  pay["tried"] = dg.payload.tried;
  pay["claimed"] = dg.payload.claimed;
  Json pp;
  for (const auto& [k, val] : dg.payload.params) pp[k] = num(val);
  pay["params"] = pp;
  Json loads = Json::array();
  for (int j : dg.payload.loads0) loads.push_back(j + 1);
  pay["loads_joints"] = loads;
  pay["reason"] = dg.payload.reason;
  out["payload"] = pay;
  Json joints = Json::array();
  for (const auto& d : dg.joints) {
    Json o;
    o["joint"] = d.joint0 + 1;
    o["status"] = !d.scored ? "not_scored" : (d.at_noise_floor ? "at_noise_floor" : "model_incomplete");
    if (!d.scored) o["not_scored"] = d.not_scored;
    o["rmse"] = num(d.score.moving.rmse);
    o["noise"] = num(d.score.noise.sigma);
    o["rmse_over_noise"] = num(d.score.noise.sigma > 0 ? d.score.moving.rmse / d.score.noise.sigma : kNaN);
    o["whiteness"] = whiteness_json(d.score.whiteness);
    o["excluded_at_rest"] = d.score.excluded_at_rest;
    Json cands = Json::array();
    for (const auto& c : d.candidates) {
      Json params;
      for (const auto& [k, val] : c.params) params[k] = num(val);
      cands.push_back({{"effect", c.effect}, {"explained", num(c.explained)}, {"rmse_after", num(c.rmse_after)},
                       {"params", params}, {"why", c.why}, {"claimed", c.claimed}, {"rejected", c.rejected},
                       {"bound", c.bound}, {"meaning", c.meaning}, {"shape", c.shape}});
    }
    o["candidates"] = cands;
    Json amb = Json::array();
    for (const auto& a : d.ambiguous) amb.push_back({{"effects", a.effects}, {"reason", a.reason}});
    o["ambiguous"] = amb;
    o["not_tried"] = d.skipped;
    joints.push_back(o);
  }
  out["joints"] = joints;
  return out;
}

}  // namespace ff::ffmodel::lablib
