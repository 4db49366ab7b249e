#include "tools/ffmodel/lab/add.hpp"

#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/lab/candidates.hpp"
#include "tools/ffmodel/lab/diagnose.hpp"
#include "tools/ffmodel/lab/plausibility.hpp"
#include "tools/ffmodel/lab/stats.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace ff::ffmodel::lablib {

namespace {
using namespace detail;
constexpr double kNegInf = -std::numeric_limits<double>::infinity();
// Long logs: add's shape search uses every k-th row so that at most this many remain.
constexpr std::size_t kAddShapeMaxRows = 60000;  // == kDiagnoseMaxRows
// refit_friction's claim (nested CV over up to ~170 Stribeck shapes, proposed each round for
// every joint with effects) on every k-th row so that at most this many remain; the chosen
// shape is then fitted on every row.
constexpr std::size_t kRefitShapeMaxRows = 20000;
// An existing friction term is re-fitted with a new effect when one of the effect's columns
// has at least this |cosine| with the term's column over the moving rows.
constexpr double kBaseRefitMinCosine = 0.3;
using JU = std::size_t;
inline JU u(int i) { return static_cast<JU>(i); }

double moving_rmse(const log::Log& lg, const Prediction& p, int j) {
  return lab::fit_stats(lg.effort[u(j)], p.predicted[u(j)], p.moving[u(j)]).rmse;
}

// Applies fitted base deltas to joint j's friction (table sets and linear effect params).
void apply_base(model::JointFriction& f, const std::vector<BaseColumn>& base, const double* delta) {
  model::FrictionTable t = f.table();
  for (std::size_t c = 0; c < base.size(); ++c) {
    const auto& b = base[c];
    for (auto& s : t.sets) {
      if (b.kind == BaseColumn::table_fc) s.fc += delta[c];
      if (b.kind == BaseColumn::table_fv) s.fv += delta[c];
      if (b.kind == BaseColumn::table_fb) s.fb += delta[c];
      if (b.kind == BaseColumn::table_ft) s.ft += delta[c];
    }
  }
  f.set_table(t);
  for (std::size_t c = 0; c < base.size(); ++c) {
    const auto& b = base[c];
    if (b.kind != BaseColumn::effect_linear) continue;
    model::Effect e = f.effect(b.effect_index);
    const auto lp = model::linear_part(e.kind);
    e.p[u(lp.index[u(b.k)])] += delta[c];
    std::string err;
    f.add_effect(e, &err);  // replaces the parameters
  }
}

// hysteresis replaces the Coulomb term (docs/lab-effects.md): the table's fc becomes 0 in
// every set and sign(v) coulomb effects get fc 0; their base columns are not re-fitted.
void drop_coulomb(model::JointFriction& f) {
  model::FrictionTable t = f.table();
  for (auto& s : t.sets) s.fc = 0.0;
  f.set_table(t);
  for (int e = 0; e < f.effect_count(); ++e) {
    model::Effect x = f.effect(e);
    if (x.kind != model::EffectKind::coulomb || x.p[1] != 0.0) continue;
    x.p[0] = 0.0;
    std::string err;
    f.add_effect(x, &err);
  }
}
std::vector<BaseColumn> without_coulomb(const model::JointFriction& f, std::vector<BaseColumn> base) {
  base.erase(std::remove_if(base.begin(), base.end(),
                            [&f](const BaseColumn& b) {
                              return b.kind == BaseColumn::table_fc ||
                                     (b.kind == BaseColumn::effect_linear && f.effect(b.effect_index).kind == model::EffectKind::coulomb &&
                                      f.effect(b.effect_index).p[1] == 0.0);
                            }),
             base.end());
  return base;
}

PlausibilityContext add_context(const model::Model& m, int j, double rated_payload_kg, const log::Log& lg,
                                const Prediction& p) {
  // The bounds that need no pass over the model's dynamics (the rest is diagnose's job).
  PlausibilityContext c;
  // The speeds the log is scored at (the Stribeck velocity range, plausibility.hpp).
  c.stribeck_v_scored_min_rad_s = p.rest_threshold_rad_s[u(j)];
  for (std::size_t r = 0; r < lg.rows; ++r)
    if (p.moving[u(j)][r]) c.stribeck_v_scored_max_rad_s = std::max(c.stribeck_v_scored_max_rad_s, std::abs(lg.dq_rad_s[u(j)][r]));
  const auto& f = m.friction(j);
  const auto& jm = m.joint(j);
  c.rated_payload_kg = rated_payload_kg;
  c.kt_ratio_config = f.kt_effective_Nm_per_A() / f.kt_Nm_per_A();
  c.peak_torque_Nm = jm.kt_joint_Nm_per_A * jm.peak_current_A * c.kt_ratio_config;
  c.rated_current_A = jm.rated_current_A;
  c.inertia_min_kg_m2 = std::numeric_limits<double>::infinity();  // checked by diagnose
  c.inertia_mean_kg_m2 = std::numeric_limits<double>::infinity();
  return c;
}

}  // namespace

Result<AddResult> add_effect(const model::Model& m, const log::Log& lg, const std::string& effect,
                             const std::vector<int>& joints0, const AddOptions& options) {
  return guarded([&]() -> AddResult {
  const model::EffectInfo* info = model::find_effect(effect);
  if (!info) {
    std::string names;
    for (const auto& e : model::effect_catalog())
      if (!e.truth_only) names += (names.empty() ? "" : ", ") + std::string(e.name);
    invalid_input("unknown effect '" + effect + "' (one of: " + names + ")");
  }
  if (info->truth_only) invalid_input("effect '" + effect + "' exists only in plant truth files");
  if (joints0.empty()) invalid_input("no joints given");
  std::optional<Prediction> own;
  if (!options.prediction) own = predict(m, lg).value();
  const Prediction& p = options.prediction ? *options.prediction : *own;
  AddResult res;
  res.effect = effect;
  res.joints0 = joints0;
  res.fitted = m;
  const int n = m.joints();
  res.new_sets.resize(u(n));
  res.new_effect_params.resize(u(n));
  res.added_spec.resize(u(n));
  double rated = options.rated_payload_kg;
  if (rated <= 0.0) {
    for (int j = 0; j < n; ++j) rated += 0.15 * m.link_without_payload(j).mass_kg;
  }
  for (int j : joints0) res.rmse_before.push_back(moving_rmse(lg, p, j));
  const auto load = load_columns(m, lg, p, 1);

  std::vector<JointView> views;
  views.reserve(joints0.size());
  for (int j : joints0) {
    JointView v;
    v.m = &m;
    v.lg = &lg;
    v.p = &p;
    v.j = j;
    v.epn = effort_per_Nm(m, j, lg.effort_kind);
    v.base = base_columns(m.friction(j));
    load_of(v, p, load, 1);
    views.push_back(v);
  }
  auto record = [&res](int j, const model::JointFriction& f) {
    res.new_sets[u(j)] = f.table().sets;
    res.new_effect_params[u(j)].clear();
    for (int e = 0; e < f.effect_count(); ++e) res.new_effect_params[u(j)].push_back(f.effect(e).to_spec());
  };
  std::vector<std::shared_ptr<std::vector<double>>> storage;
  if (info->scope == model::EffectScope::joint) {
    for (auto& v : views) {
      if (m.friction(v.j).has_effect(info->kind))
        invalid_input(fmt("joint %d already has effect '%s'", v.j + 1, effect.c_str()));
      std::vector<std::string> skipped;
      const auto defs = candidate_defs(v, &skipped, &storage, info->kind, true, true);
      if (defs.empty())
        invalid_input(fmt("effect '%s' cannot be added to joint %d: %s", effect.c_str(), v.j + 1,
                          skipped.empty() ? "the model already has this term (friction table)" : skipped[0].c_str()));
      const CandidateDef& def = defs[0];
      JointView fv = v;  // the view of the joint fit (hysteresis: without the Coulomb columns)
      if (def.replaces_coulomb) fv.base = without_coulomb(m.friction(v.j), v.base);
      const std::size_t nb = fv.base.size();
      const auto lower = lower_bounds(fv, def.lower);
      // The shape grid is searched on every stride-th row of a long log (at most
      // kAddShapeMaxRows rows; neighbouring samples carry nearly the same information), the
      // chosen shape then fitted on every row.
      JointView sv = fv;
      sv.stride = def.shapes.size() > 1 ? std::max<std::size_t>(1, (lg.rows + kAddShapeMaxRows - 1) / kAddShapeMaxRows) : 1;
      double best = std::numeric_limits<double>::infinity();
      lab::LsResult best_r;
      std::optional<lab::LsAccumulator> best_acc;
      int best_s = 0;
      const PlausibilityContext shape_ctx = add_context(m, v.j, rated, lg, p);
      bool any_shape = false;
      for (std::size_t s = 0; s < def.shapes.size(); ++s) {
        // A Stribeck shape the log does not resolve is not fitted (its delta_fs would be an
        // extrapolation; plausibility.hpp kStribeckSeenMin).
        if (info->kind == model::EffectKind::stribeck &&
            !stribeck_shape_resolved(def.shapes[s].fixed.at("vs_rad_s"), def.shapes[s].fixed.at("exponent"), shape_ctx))
          continue;
        any_shape = true;
        auto acc = merged(fold_accumulators(sv, def.ncols, &def.shapes[s].fill, true,
                                            def.y_add ? &def.y_add : nullptr), -1);
        if (acc.rows() == 0) invalid_input(fmt("joint %d: no moving samples in the log", v.j + 1));
        lab::LsResult r = lab::solve_bounded(acc, lower);
        const double rss = acc.rss(r.params);
        if (rss < best) {
          best = rss;
          best_r = std::move(r);
          best_s = static_cast<int>(s);
          best_acc = std::move(acc);
        }
      }
      if (!any_shape)
        invalid_input(fmt("joint %d: no Stribeck velocity on the search grid is resolved by the log (bound: %s); not added",
                          v.j + 1, judge("stribeck", {{"vs_rad_s", 0.0}}, shape_ctx).bound.c_str()));
      {
        // The chosen shape on every row. The joint's existing terms are re-fitted only where
        // the new effect's columns overlap them (|cosine| >= kBaseRefitMinCosine over the
        // moving rows): those are the terms whose values the new effect shifts. A term the
        // effect does not overlap stays as configured, so it cannot take up a second,
        // unrelated error of the joint (e.g. a re-fitted eq. (9) table mimicking a Stribeck
        // dip while a position ripple is added); that error stays for the next round.
        if (sv.stride > 1)
          best_acc = merged(fold_accumulators(fv, def.ncols, &def.shapes[u(best_s)].fill, true,
                                              def.y_add ? &def.y_add : nullptr), -1);
        const lab::LsAccumulator& acc = *best_acc;
        const Eigen::MatrixXd R = acc.r_factor();
        const Eigen::MatrixXd G = R.transpose() * R;
        std::vector<double> lo(lower.begin(), lower.end()), hi(lower.size(), std::numeric_limits<double>::infinity());
        bool fixed_any = false;
        for (std::size_t b = 0; b < nb; ++b) {
          double c = 0.0;
          for (int e = 0; e < def.ncols; ++e) {
            const auto ie = static_cast<Eigen::Index>(nb + u(e)), ib = static_cast<Eigen::Index>(b);
            const double d = std::sqrt(G(ib, ib) * G(ie, ie));
            if (d > 0.0) c = std::max(c, std::abs(G(ib, ie)) / d);
          }
          if (c < kBaseRefitMinCosine) {
            lo[b] = hi[b] = 0.0;
            fixed_any = true;
          }
        }
        if (fixed_any) best_r = lab::solve_box(acc, lo, hi);
        else if (sv.stride > 1) best_r = lab::solve_bounded(acc, lower);
      }
      auto params = def.params(def.shapes[u(best_s)], best_r.params.data() + nb);
      model::JointFriction f = res.fitted.friction(v.j);
      PlausibilityContext pc = shape_ctx;
      model::EffectInput in0;
      in0.temp_C = m.joint(v.j).fixed_temperature_C;
      in0.dq_rad_s = 1.0;
      pc.coulomb_Nm = coulomb_level_Nm(f, in0);
      pc.presliding_min_rad = 0.0;
      if (def.replaces_coulomb) drop_coulomb(f);
      apply_base(f, fv.base, best_r.params.data());
      // The Coulomb level is re-fitted together with a Stribeck term here: the extra is judged
      // against the level written with it (3 x fc, docs/lab-effects.md "Bounds").
      if (info->kind == model::EffectKind::stribeck) pc.coulomb_Nm = coulomb_level_Nm(f, in0);
      const Plausibility pl = judge(effect, params, pc);
      if (!pl.ok)
        invalid_input(fmt("joint %d: the best fit of %s breaks the physical bound %s; not added", v.j + 1,
                          effect.c_str(), pl.bound.c_str()));
      model::EffectSpec spec;
      spec.effect = effect;
      spec.params = params;
      model::Effect e;
      std::string err;
      if (!model::Effect::from_spec(spec, &e, &err)) {
        // Clamp into the catalogue's ranges (a bound the fit reached).
        for (std::size_t i = 0; i < info->params.size(); ++i) {
          auto it = spec.params.find(std::string(info->params[i].name));
          if (it != spec.params.end()) it->second = std::clamp(it->second, info->params[i].min, info->params[i].max);
        }
        if (!model::Effect::from_spec(spec, &e, &err)) runtime_failure("fitted " + effect + ": " + err);
      }
      record(v.j, f);
      if (!f.add_effect(e, &err)) runtime_failure(err);
      res.fitted.set_friction(v.j, f);
      res.added_spec[u(v.j)] = spec;
      if (views.size() == 1) res.params = spec.params;
      else
        for (const auto& [k, val] : spec.params) res.params["joint" + std::to_string(v.j + 1) + "." + k] = val;
    }
  } else {
    // Arm level (payload): one fit over the stacked rows of every joint, each joint with its
    // own re-fitted friction columns (block diagonal) and the shared payload parameters.
    const std::vector<double> Y = payload_columns(m, lg, 1);
    std::size_t nb_total = 0;
    std::vector<std::size_t> offset;
    for (const auto& v : views) {
      offset.push_back(nb_total);
      nb_total += v.base.size();
    }
    // Rows weighted by 1 / noise^2 of their joint (estimated from the log), so that joints with
    // large currents do not dominate the shared payload parameters.
    std::vector<double> weight;
    for (const auto& v : views) {
      const double s = lab::estimate_noise(lg.effort[u(v.j)], p.hold).sigma;
      weight.push_back(s > 0 ? 1.0 / (s * s) : 1.0);
    }
    const int p_all = static_cast<int>(nb_total) + 4;
    lab::LsAccumulator acc(p_all);
    std::vector<double> x(u(p_all));
    std::vector<double> bx(16);
    for (std::size_t vi = 0; vi < views.size(); ++vi) {
      const auto& v = views[vi];
      for (std::size_t r = 0; r < lg.rows; ++r) {
        if (!p.moving[u(v.j)][r]) continue;
        std::fill(x.begin(), x.end(), 0.0);
        fill_base(v, r, bx.data());
        for (std::size_t c = 0; c < v.base.size(); ++c) x[offset[vi] + c] = bx[c];
        for (int c = 0; c < 4; ++c) x[nb_total + u(c)] = Y[(r * u(n) + u(v.j)) * 4 + u(c)] * v.epn;
        acc.add_row(x, p.residual[u(v.j)][r], weight[vi]);
      }
    }
    if (acc.rows() == 0) invalid_input("no moving samples on the given joints");
    std::vector<double> lower(u(p_all), kNegInf);
    for (std::size_t vi = 0; vi < views.size(); ++vi) {
      const auto bl = base_lower(m.friction(views[vi].j), views[vi].base);
      std::copy(bl.begin(), bl.end(), lower.begin() + static_cast<std::ptrdiff_t>(offset[vi]));
    }
    lower[nb_total] = 0.0;
    const lab::LsResult r = lab::solve_bounded(acc, lower);
    const double mkg = r.params[static_cast<Eigen::Index>(nb_total)];
    Eigen::Vector3d first = r.params.segment<3>(static_cast<Eigen::Index>(nb_total) + 1);
    const double inv = mkg > 1e-9 ? 1.0 / mkg : 0.0;
    res.params = {{"mass_kg", mkg}, {"cx_m", first[0] * inv}, {"cy_m", first[1] * inv}, {"cz_m", first[2] * inv}};
    PlausibilityContext pc;
    pc.rated_payload_kg = rated;
    const Plausibility pl = judge("payload", res.params, pc);
    if (!pl.ok) invalid_input("the best payload fit (" + pl.meaning + ") breaks the physical bound " + pl.bound + "; not added");
    for (std::size_t vi = 0; vi < views.size(); ++vi) {
      const auto& v = views[vi];
      model::JointFriction f = res.fitted.friction(v.j);
      apply_base(f, v.base, r.params.data() + offset[vi]);
      record(v.j, f);
      res.fitted.set_friction(v.j, f);
    }
    model::PayloadDescription pl2 = m.payload();
    const double m_tot = pl2.mass_kg + mkg;
    if (m_tot > 1e-9) pl2.com_m = (pl2.mass_kg * pl2.com_m + first) / m_tot;
    pl2.mass_kg = m_tot;
    res.fitted.set_payload(pl2);
    res.payload = pl2;
  }
  if (info->scope == model::EffectScope::joint) {
    // A joint-level effect changes only the friction of its joints (the rigid body stays).
    for (int j : joints0)
      res.rmse_after.push_back(
          lab::fit_stats(lg.effort[u(j)], predict_joint_effort(res.fitted, lg, p, j).value(), p.moving[u(j)]).rmse);
  } else {
    const Prediction after = predict(res.fitted, lg).value();
    for (int j : joints0) res.rmse_after.push_back(moving_rmse(lg, after, j));
  }
  return res;
  });
}


Result<AddResult> refit_friction(const model::Model& m, const log::Log& lg, int j, const AddOptions& options) {
  return guarded([&]() -> AddResult {
    using K = model::EffectKind;
    const int n = m.joints();
    if (j < 0 || j >= n) invalid_input(fmt("joint %d does not exist (the model has %d)", j + 1, n));
    std::optional<Prediction> own;
    if (!options.prediction) own = predict(m, lg).value();
    const Prediction& p = options.prediction ? *options.prediction : *own;
    double rated = options.rated_payload_kg;
    if (rated <= 0.0)
      for (int k = 0; k < n; ++k) rated += 0.15 * m.link_without_payload(k).mass_kg;
    const model::JointFriction& f0 = m.friction(j);
    const PlausibilityContext ctx = add_context(m, j, rated, lg, p);
    // The Stribeck term, when the joint has one: fitted whole on the shape grid (its old value
    // added back to the residual), from a view of the model without it.
    int si = -1;
    for (int e = 0; e < f0.effect_count(); ++e)
      if (f0.effect(e).kind == K::stribeck) si = e;
    model::Model without = m;
    std::vector<CandidateDef> defs;
    std::vector<std::shared_ptr<std::vector<double>>> storage;
    std::vector<Shape> shapes;
    const auto load = load_columns(m, lg, p, 1);
    JointView v;
    v.lg = &lg;
    v.p = &p;
    v.j = j;
    v.epn = effort_per_Nm(m, j, lg.effort_kind);
    load_of(v, p, load, 1);
    bool stribeck_refit = false;
    std::function<double(std::size_t)> y_add;
    if (si >= 0) {
      model::JointFriction fw = f0;
      fw.remove_effect(K::stribeck);
      without.set_friction(j, fw);
      v.m = &without;
      defs = candidate_defs(v, nullptr, &storage, K::stribeck, true, true);
      const model::Effect old = f0.effect(si);
      // The configured shape first (the refit is never worse on the training rows than the
      // configured shape with re-fitted values), then add's grid; only resolved shapes.
      if (stribeck_shape_resolved(old.p[1], old.p[2], ctx))
        shapes.push_back({"configured", {{"vs_rad_s", old.p[1]}, {"exponent", old.p[2]}},
                          [vp = &v, old](std::size_t r, double* o) {
                            std::array<double, model::kMaxEffectParams> row{};
                            model::effect_regressor(old, vp->input(r), 0.0, row);
                            o[0] = row[0] * vp->epn;
                          }});
      if (!defs.empty())
        for (const Shape& sh : defs[0].shapes)
          if (stribeck_shape_resolved(sh.fixed.at("vs_rad_s"), sh.fixed.at("exponent"), ctx)) shapes.push_back(sh);
      stribeck_refit = !shapes.empty() && !defs.empty();
      if (stribeck_refit)
        y_add = [vp = &v, old](std::size_t r) {
          std::array<double, model::kMaxEffectParams> row{};
          model::effect_regressor(old, vp->input(r), 0.0, row);
          return row[0] * old.p[0] * vp->epn;
        };
    }
    if (!stribeck_refit) {
      v.m = &m;
      shapes = {Shape{"", {}, {}}};
    }
    v.base = base_columns(v.m->friction(j));
    // The table's speed terms (fv, fb, ft: identify's, over the whole speed range) stay: with
    // them free, a speed-stepped log of a few speeds does not tell a Stribeck shape from the
    // eq. (9) polynomial (a Stribeck extra of 2.7 x the truth with fv x 30 fits as well). The
    // table's fc is re-fitted (it trades with the Stribeck extra). An unresolved Stribeck term
    // stays as configured (its extra would be an extrapolation).
    v.base.erase(std::remove_if(v.base.begin(), v.base.end(),
                                [&](const BaseColumn& b) {
                                  return b.kind == BaseColumn::table_fv || b.kind == BaseColumn::table_fb ||
                                         b.kind == BaseColumn::table_ft ||
                                         (si >= 0 && !stribeck_refit && b.kind == BaseColumn::effect_linear &&
                                          b.effect_index == si);
                                }),
                 v.base.end());
    const int ncols = stribeck_refit ? 1 : 0;
    if (v.base.empty() && ncols == 0) invalid_input(fmt("joint %d has no friction term to re-fit", j + 1));
    const std::vector<double> lower = lower_bounds(v, stribeck_refit ? std::vector<double>{0.0} : std::vector<double>{});
    // Held-out explained (5 interleaved folds, nested over the shapes) on every stride-th row.
    JointView sv = v;
    sv.stride = std::max<std::size_t>(1, (lg.rows + kRefitShapeMaxRows - 1) / kRefitShapeMaxRows);
    // Interleaved folds: a re-fitted table must not be scored on speeds its training folds lack.
    const auto before = fold_accumulators(sv, 0, nullptr, false, nullptr, true);
    if (max_fold_rows(before) == 0) invalid_input(fmt("joint %d: no moving samples in the log", j + 1));
    std::vector<std::vector<lab::LsAccumulator>> per_shape;
    for (const Shape& sh : shapes)
      per_shape.push_back(fold_accumulators(sv, ncols, ncols ? &sh.fill : nullptr, true, ncols ? &y_add : nullptr, true));
    const Evaluated ev = evaluate(per_shape, lower);
    const double ss0 = ss_of(before);
    const double explained = ss0 > 0.0 ? 1.0 - ev.ss_after / ss0 : 0.0;
    if (!(explained >= kClaimExplained))
      invalid_input(fmt("joint %d: re-fitting its friction explains %.4f of the held-out residual (claim threshold %.2f)",
                        j + 1, explained, kClaimExplained));
    // The chosen shape on every row.
    const Shape& best = shapes[u(ev.best_shape)];
    const lab::LsAccumulator acc =
        merged(fold_accumulators(v, ncols, ncols ? &best.fill : nullptr, true, ncols ? &y_add : nullptr), -1);
    const lab::LsResult r = lab::solve_bounded(acc, lower);
    const std::size_t nb = v.base.size();
    model::JointFriction tmp = v.m->friction(j);
    apply_base(tmp, v.base, r.params.data());
    model::JointFriction f = f0;  // the configured order of the effects
    f.set_table(tmp.table());
    std::string err;
    for (int e = 0; e < tmp.effect_count(); ++e)
      if (!f.add_effect(tmp.effect(e), &err)) runtime_failure(err);
    AddResult res;
    res.effect = kRefitFriction;
    res.joints0 = {j};
    res.explained = explained;
    model::EffectInput in0;
    in0.temp_C = m.joint(j).fixed_temperature_C;
    in0.dq_rad_s = 1.0;
    PlausibilityContext pc = ctx;
    pc.speed_max_rad_s = ctx.stribeck_v_scored_max_rad_s;
    if (stribeck_refit) {
      model::EffectSpec spec;
      spec.effect = "stribeck";
      spec.params = defs[0].params(best, r.params.data() + nb);
      model::Effect e;
      if (!model::Effect::from_spec(spec, &e, &err)) runtime_failure("refitted stribeck: " + err);
      if (!f.add_effect(e, &err)) runtime_failure(err);
      pc.coulomb_Nm = coulomb_level_Nm(f, in0);
      const Plausibility pl = judge("stribeck", spec.params, pc);
      if (!pl.ok)
        invalid_input(fmt("joint %d: the refitted stribeck breaks the physical bound %s; not re-fitted", j + 1, pl.bound.c_str()));
      for (const auto& [k, x] : spec.params) res.params["stribeck." + k] = x;
    }
    const double fc = coulomb_level_Nm(f, in0);
    const model::FrictionSet s0 = f.table_at(in0.temp_C);
    const double fv = s0.fv * f.table_effort_to_Nm() * f.rad_s_to_table_velocity();
    for (const auto& [effect, params] : {std::pair<const char*, std::map<std::string, double>>{"coulomb", {{"fc_Nm", fc}}},
                                         {"viscous", {{"fv_Nm_s_per_rad", fv}}}}) {
      const Plausibility pl = judge(effect, params, pc);
      if (!pl.ok) invalid_input(fmt("joint %d: the refitted %s breaks the physical bound %s; not re-fitted", j + 1, effect, pl.bound.c_str()));
    }
    res.params["coulomb_Nm"] = fc;
    res.params["fv_Nm_s_per_rad"] = fv;
    res.params["explained"] = explained;
    res.fitted = m;
    res.fitted.set_friction(j, f);
    res.new_sets.resize(u(n));
    res.new_effect_params.resize(u(n));
    res.added_spec.resize(u(n));
    res.new_sets[u(j)] = f.table().sets;
    for (int e = 0; e < f.effect_count(); ++e) res.new_effect_params[u(j)].push_back(f.effect(e).to_spec());
    res.rmse_before.push_back(moving_rmse(lg, p, j));
    res.rmse_after.push_back(
        lab::fit_stats(lg.effort[u(j)], predict_joint_effort(res.fitted, lg, p, j).value(), p.moving[u(j)]).rmse);
    return res;
  });
}

}  // namespace ff::ffmodel::lablib
