#include "tools/ffmodel/lab/candidates.hpp"

#include "model/rnea.hpp"
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/lab/parallel.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace ff::ffmodel::lablib::detail {

namespace {
constexpr double kTwoPi = 6.28318530717958647692;
constexpr double kNegInf = -std::numeric_limits<double>::infinity();
constexpr int kFolds = kFoldsDetail;
using JU = std::size_t;
inline JU u(int i) { return static_cast<JU>(i); }

// The unit-saturation Dahl state (fc = 1, sigma = 1 / x0) along the log at every stride-th row,
// [row / stride] (long logs in diagnose: the state is advanced over stride samples at once with
// the velocity of the row, exact for constant velocity, an approximation otherwise).
std::vector<double> dahl_series(const log::Log& lg, int j, double x0_rad, std::size_t stride) {
  model::Effect e;
  e.kind = model::EffectKind::hysteresis;
  e.p[0] = 1.0 / x0_rad;
  e.p[1] = 1.0;
  std::vector<double> out((lg.rows + stride - 1) / stride, 0.0);
  double state = 0.0;
  for (std::size_t r = stride; r < lg.rows; r += stride) {
    model::EffectInput in;
    in.dq_rad_s = lg.dq_rad_s[u(j)][r];
    state = model::effect_advance_state(e, in, state, lg.t_s[r] - lg.t_s[r - stride]);
    out[r / stride] = state;
  }
  return out;
}

// n values from lo to hi, geometric; with_zero prepends 0.
std::vector<double> geometric(double lo, double hi, int n, bool with_zero) {
  std::vector<double> v;
  if (with_zero) v.push_back(0.0);
  for (int i = 0; i < n; ++i) v.push_back(lo * std::pow(hi / lo, static_cast<double>(i) / (n - 1)));
  return v;
}

bool table_has(const model::JointFriction& f, int which) {
  for (const auto& s : f.table().sets) {
    if (which == 0 && s.fc != 0.0) return true;
    if (which == 1 && s.fv != 0.0) return true;
    if (which == 2 && (s.fb != 0.0 || s.ft != 0.0)) return true;
  }
  return false;
}

model::Effect make_effect(model::EffectKind k, std::initializer_list<std::pair<int, double>> params) {
  model::Effect e;
  e.kind = k;
  const auto& info = model::effect_info(k);
  for (std::size_t i = 0; i < info.params.size(); ++i)
    e.p[i] = info.params[i].default_value ? *info.params[i].default_value : 0.0;
  for (const auto& [i, x] : params) e.p[u(i)] = x;
  return e;
}

// A shape whose columns are the effect's regressor row (model::effect_regressor) times scale.
std::function<void(std::size_t, double*)> regressor_fill(const JointView* v, model::Effect e, double scale) {
  return [v, e, scale](std::size_t r, double* o) {
    std::array<double, model::kMaxEffectParams> row{};
    model::effect_regressor(e, v->input(r), 0.0, row);
    const int n = model::linear_part(e.kind).count;
    for (int k = 0; k < n; ++k) o[k] = row[u(k)] * scale;
  };
}

// Continuous period search of position_ripple (docs/lab-effects.md): the residual binned by
// angle (bin means weighted by count; a ripple varies little inside a bin), a 3-harmonic
// least-squares fit per period on a grid of 0.05 repeats in the travel from 1.25 repeats to
// the shortest period, then golden-section refinement of the best local minima, each taken
// down to its fundamental (below). Returns periods, best first.
std::vector<double> ripple_periods(const JointView& v, double qlo, double range, double min_period, int keep) {
  const auto& qv = v.lg->q_rad[u(v.j)];
  const auto& mv = v.p->moving[u(v.j)];
  const auto& res = v.p->residual[u(v.j)];
  const double r_max = range / min_period, r_min = 1.25;
  const int nbins = std::clamp(static_cast<int>(40.0 * r_max), 400, 8000);
  std::vector<double> sum(u(nbins), 0.0), cnt(u(nbins), 0.0);
  for (std::size_t r = 0; r < qv.size(); r += v.stride) {
    if (!mv[r]) continue;
    const int b = std::clamp(static_cast<int>((qv[r] - qlo) / range * nbins), 0, nbins - 1);
    sum[u(b)] += res[r];
    cnt[u(b)] += 1.0;
  }
  auto rss = [&](double repeats) {
    const double period = range / repeats;
    model::Effect e = make_effect(model::EffectKind::position_ripple, {{0, period}});
    lab::LsAccumulator acc(6);
    std::array<double, model::kMaxEffectParams> row{};
    std::vector<double> x(6);
    for (int b = 0; b < nbins; ++b) {
      if (cnt[u(b)] == 0) continue;
      model::EffectInput in;
      in.q_rad = qlo + (b + 0.5) * range / nbins;
      model::effect_regressor(e, in, 0.0, row);
      std::copy(row.begin(), row.begin() + 6, x.begin());
      acc.add_row(x, sum[u(b)] / cnt[u(b)], cnt[u(b)]);
    }
    if (acc.rows() < 7) return std::numeric_limits<double>::infinity();
    return acc.rss(lab::solve(acc).params);
  };
  struct G {
    double rep, rss;
  };
  std::vector<G> grid;
  for (double rep = r_min; rep <= r_max + 1e-9; rep += 0.05) grid.push_back({rep, rss(rep)});
  std::vector<G> minima;
  for (std::size_t i = 0; i < grid.size(); ++i) {
    const bool left = i == 0 || grid[i].rss <= grid[i - 1].rss;
    const bool right = i + 1 == grid.size() || grid[i].rss <= grid[i + 1].rss;
    if (left && right) minima.push_back(grid[i]);
  }
  std::sort(minima.begin(), minima.end(), [](const G& a, const G& b) { return a.rss < b.rss; });
  if (minima.size() > u(keep)) minima.resize(u(keep));
  std::vector<double> out;
  const double phi = 0.5 * (std::sqrt(5.0) - 1.0);
  // Golden-section refinement over [rep - h, rep + h]: (repeats, rss), never worse than rep.
  auto refine = [&](double rep0, double h) {
    const double rss0 = rss(rep0);
    double a = std::max(r_min, rep0 - h), b = std::min(r_max, rep0 + h);
    double c = b - phi * (b - a), d = a + phi * (b - a);
    double fc = rss(c), fd = rss(d);
    for (int it = 0; it < 20; ++it) {
      if (fc < fd) {
        b = d;
        d = c;
        fd = fc;
        c = b - phi * (b - a);
        fc = rss(c);
      } else {
        a = c;
        c = d;
        fc = fd;
        d = a + phi * (b - a);
        fd = rss(d);
      }
    }
    const double rep = fc < fd ? c : d, f = std::min(fc, fd);
    return f <= rss0 ? G{rep, f} : G{rep0, rss0};
  };
  // The fundamental: a period P fits as well as 2P or 3P with its harmonics (a 2P fit holds P
  // as its second harmonic). The shortest period that explains >= 97 % of what the best one
  // explains is the ripple's period (a sub-multiple keeps the same 3 harmonics' freedom).
  double ss0 = 0.0;
  for (int b = 0; b < nbins; ++b)
    if (cnt[u(b)] > 0) ss0 += sum[u(b)] * sum[u(b)] / cnt[u(b)];
  for (const G& g : minima) {
    G best = refine(g.rep, 0.05);
    for (bool changed = true; changed;) {
      changed = false;
      for (int k : {2, 3}) {
        if (best.rep * k > r_max) continue;
        const G sub = refine(best.rep * k, 0.05 * k);
        if (ss0 - sub.rss >= 0.97 * (ss0 - best.rss)) {
          best = sub;
          changed = true;
          break;
        }
      }
    }
    out.push_back(range / best.rep);
  }
  return out;
}

}  // namespace

model::EffectInput JointView::input(std::size_t r) const {
  model::EffectInput in;
  in.q_rad = lg->q_rad[u(j)][r];
  in.dq_rad_s = lg->dq_rad_s[u(j)][r];
  in.ddq_rad_s2 = lg->ddq_rad_s2[u(j)][r];
  in.temp_C = p->temp_C[u(j)][r];
  in.load_Nm = load ? (*load)[u(j)][r / load_stride] : 0.0;
  return in;
}

double coulomb_level_Nm(const model::JointFriction& f, const model::EffectInput& in) {
  double c = std::abs(f.table_at(in.temp_C).fc) * f.table_effort_to_Nm();
  for (int e = 0; e < f.effect_count(); ++e)
    if (f.effect(e).kind == model::EffectKind::coulomb && f.effect(e).p[1] == 0.0) c += f.effect(e).p[0];
  return c;
}

std::vector<BaseColumn> base_columns(const model::JointFriction& f) {
  std::vector<BaseColumn> cols;
  bool fc = false, fv = false, fb = false, ft = false;
  for (const auto& s : f.table().sets) {
    fc |= s.fc != 0.0;
    fv |= s.fv != 0.0;
    fb |= s.fb != 0.0;
    ft |= s.ft != 0.0;
  }
  if (fc) cols.push_back({BaseColumn::table_fc, -1, 0, "coulomb", "table fc"});
  if (fv) cols.push_back({BaseColumn::table_fv, -1, 0, "viscous", "table fv"});
  if (fb) cols.push_back({BaseColumn::table_fb, -1, 0, "velocity_poly", "table fb"});
  if (ft) cols.push_back({BaseColumn::table_ft, -1, 0, "velocity_poly", "table ft"});
  for (int e = 0; e < f.effect_count(); ++e) {
    const auto kind = f.effect(e).kind;
    if (kind == model::EffectKind::current_offset || kind == model::EffectKind::torque_constant ||
        kind == model::EffectKind::torque_offset)
      continue;
    const auto lp = model::linear_part(kind);
    const auto& info = model::effect_info(kind);
    for (int k = 0; k < lp.count; ++k)
      cols.push_back({BaseColumn::effect_linear, e, k, std::string(info.name),
                      std::string(info.name) + " " + std::string(info.params[u(lp.index[u(k)])].name)});
  }
  return cols;
}

// Lower bounds of the base deltas so that the re-fitted values stay valid: table fc, fv >= 0
// in every set (the schema), effect parameters >= their catalogue minimum.
std::vector<double> base_lower(const model::JointFriction& f, const std::vector<BaseColumn>& base) {
  std::vector<double> lo;
  for (const auto& b : base) {
    double l = kNegInf;
    if (b.kind == BaseColumn::table_fc || b.kind == BaseColumn::table_fv) {
      l = std::numeric_limits<double>::infinity();
      for (const auto& s : f.table().sets) l = std::min(l, -(b.kind == BaseColumn::table_fc ? s.fc : s.fv));
    } else if (b.kind == BaseColumn::effect_linear) {
      const model::Effect& e = f.effect(b.effect_index);
      const int idx = model::linear_part(e.kind).index[u(b.k)];
      const double mn = model::effect_info(e.kind).params[u(idx)].min;
      if (std::isfinite(mn)) l = mn - e.p[u(idx)];
    }
    lo.push_back(l);
  }
  return lo;
}
void fill_base(const JointView& v, std::size_t r, double* out) {
  const auto& f = v.m->friction(v.j);
  const double dq = v.lg->dq_rad_s[u(v.j)][r];
  const double vt = dq * f.rad_s_to_table_velocity();
  const double sc = f.table_effort_to_Nm() * v.epn;
  const double sg = model::sign_of(dq);
  const model::EffectInput in = v.input(r);
  for (std::size_t c = 0; c < v.base.size(); ++c) {
    const auto& b = v.base[c];
    switch (b.kind) {
      case BaseColumn::table_fc: out[c] = sg * sc; break;
      case BaseColumn::table_fv: out[c] = vt * sc; break;
      case BaseColumn::table_fb: out[c] = sg * vt * vt * sc; break;
      case BaseColumn::table_ft: out[c] = vt * vt * vt * sc; break;
      case BaseColumn::effect_linear: {
        std::array<double, model::kMaxEffectParams> row{};
        model::effect_regressor(f.effect(b.effect_index), in, 0.0, row);
        out[c] = row[u(b.k)] * v.epn;
        break;
      }
    }
  }
}

std::vector<CandidateDef> candidate_defs(const JointView& v, std::vector<std::string>* skipped,
                                         std::vector<std::shared_ptr<std::vector<double>>>* storage,
                                         std::optional<model::EffectKind> only, bool dense, bool with_base) {
  using K = model::EffectKind;
  const auto& f = v.m->friction(v.j);
  const log::Log& lg = *v.lg;
  const int j = v.j;
  const double epn = v.epn;
  const JointView* vp = &v;
  const bool current_log = lg.effort_kind == log::EffortKind::current_A;
  std::vector<CandidateDef> defs;
  auto skip = [&](K k, const std::string& why) {
    if (skipped) skipped->push_back(std::string(model::effect_info(k).name) + ": " + why);
  };
  auto wanted = [&](K k) { return !only || *only == k; };
  const auto& qv = lg.q_rad[u(j)];
  const auto& tv = v.p->temp_C[u(j)];
  const auto& pred = v.p->predicted[u(j)];
  const auto& tableA = v.p->table_A_Nm[u(j)];
  const auto& mv = v.p->moving[u(j)];
  for (const auto& info : model::effect_catalog()) {
    const K k = info.kind;
    if (info.truth_only || !wanted(k)) continue;
    if (info.scope != model::EffectScope::joint) continue;  // payload: arm level (diagnose, add)
    if (f.has_effect(k)) continue;                           // the model has it
    CandidateDef d;
    d.kind = k;
    switch (k) {
      case K::coulomb: {
        if (table_has(f, 0)) continue;  // the table's fc is the Coulomb term
        d.ncols = 1;
        d.lower = {0.0};
        for (double b : dense ? geometric(2.0, 200.0, 16, true) : std::vector<double>{0.0, 5.0, 10.0, 20.0, 50.0, 100.0})
          d.shapes.push_back({"b_s_per_rad=" + fmt("%g", b), {{"b_s_per_rad", b}, {"v_offset_rad_s", 0.0}},
                              regressor_fill(vp, make_effect(k, {{1, b}}), epn)});
        d.params = [](const Shape& s, const double* th) {
          auto p = s.fixed;
          p["fc_Nm"] = th[0];
          return p;
        };
        break;
      }
      case K::viscous:
        if (table_has(f, 1)) continue;
        d.ncols = 1;
        d.lower = {0.0};
        d.shapes.push_back({"", {}, regressor_fill(vp, make_effect(k, {}), epn)});
        d.params = [](const Shape&, const double* th) { return std::map<std::string, double>{{"fv_Nm_s_per_rad", th[0]}}; };
        break;
      case K::velocity_poly:
        if (table_has(f, 2)) continue;
        d.ncols = 2;
        d.lower = {kNegInf, kNegInf};
        d.shapes.push_back({"", {}, regressor_fill(vp, make_effect(k, {}), epn)});
        d.params = [](const Shape&, const double* th) {
          return std::map<std::string, double>{{"fb_Nm_s2_per_rad2", th[0]}, {"ft_Nm_s3_per_rad3", th[1]}};
        };
        break;
      case K::stribeck:
        d.ncols = 1;
        d.lower = {0.0};
        for (double ex : dense ? std::vector<double>{0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5} : std::vector<double>{1.0, 2.0})
          for (double vs : dense ? geometric(0.015, 1.0, 24, false)
                                 : std::vector<double>{0.02, 0.035, 0.05, 0.07, 0.1, 0.15, 0.22, 0.33, 0.5, 0.75})
            d.shapes.push_back({fmt("vs_rad_s=%g,exponent=%g", vs, ex), {{"vs_rad_s", vs}, {"exponent", ex}},
                                regressor_fill(vp, make_effect(k, {{1, vs}, {2, ex}}), epn)});
        d.params = [](const Shape& s, const double* th) {
          auto p = s.fixed;
          p["delta_fs_Nm"] = th[0];
          return p;
        };
        break;
      case K::temperature_viscous: {
        if (!lg.has_temp()) {
          skip(k, "the log has no temperature columns");
          continue;
        }
        double lo = tv.empty() ? 0.0 : tv[0], hi = lo, sum = 0.0;
        for (double x : tv) {
          lo = std::min(lo, x);
          hi = std::max(hi, x);
          sum += x;
        }
        if (hi - lo < 2.0) {
          skip(k, fmt("temperature range %.2f K < 2 K", hi - lo));
          continue;
        }
        // dfv (T - Tref) v has two degrees of freedom, dfv and dfv Tref: columns (T - Tm) v and v
        // (Tm = mean temperature, for conditioning); Tref = Tm - theta1 / theta0. When the
        // joint's viscous term is re-fitted with it (add: base has fv) only the first column.
        const double tm = sum / static_cast<double>(tv.size());
        const bool base_fv = with_base && table_has(f, 1);
        d.ncols = base_fv ? 1 : 2;
        d.lower.assign(u(d.ncols), kNegInf);
        const auto tfill = regressor_fill(vp, make_effect(k, {{1, tm}}), epn);
        const auto vfill = regressor_fill(vp, make_effect(K::viscous, {}), epn);
        d.shapes.push_back({"", {{"reference_C", tm}}, [tfill, vfill, base_fv](std::size_t r, double* o) {
                              tfill(r, o);
                              if (!base_fv) vfill(r, o + 1);
                            }});
        d.params = [tm, base_fv](const Shape&, const double* th) {
          double ref = tm;
          if (!base_fv && std::abs(th[0]) > 0) ref = std::clamp(tm - th[1] / th[0], -50.0, 200.0);
          return std::map<std::string, double>{{"dfv_dT_Nm_s_per_rad_K", th[0]}, {"reference_C", ref}};
        };
        break;
      }
      case K::position_ripple: {
        // Periods from 1.25 repeats in the travel of the moving samples down to 2 pi / 120
        // (cogging of a 120-slot motor side seen at the joint, or finer gear errors).
        double qlo = std::numeric_limits<double>::infinity(), qhi = -qlo;
        for (std::size_t r = 0; r < qv.size(); r += v.stride)
          if (mv[r]) {
            qlo = std::min(qlo, qv[r]);
            qhi = std::max(qhi, qv[r]);
          }
        const double range = qhi > qlo ? qhi - qlo : 0.0;
        const double min_period = kTwoPi / 120.0;
        if (range < 1.25 * min_period * 2.0) {
          skip(k, fmt("the joint moved over %.3f rad only: no period repeats 1.25 times", range));
          continue;
        }
        d.ncols = 6;
        d.lower.assign(6, kNegInf);
        for (double period : ripple_periods(v, qlo, range, min_period, dense ? 1 : 3))
          d.shapes.push_back({fmt("period_rad=%.5g (%.3g repeats)", period, range / period), {{"period_rad", period}},
                              regressor_fill(vp, make_effect(k, {{0, period}}), epn)});
        d.params = [](const Shape& s, const double* th) {
          auto p = s.fixed;
          const char* names[6] = {"a1_Nm", "b1_Nm", "a2_Nm", "b2_Nm", "a3_Nm", "b3_Nm"};
          for (int i = 0; i < 6; ++i) p[names[i]] = th[i];
          return p;
        };
        if (d.shapes.empty()) {
          skip(k, "no period found");
          continue;
        }
        break;
      }
      case K::inertia:
        d.ncols = 1;
        d.lower = {kNegInf};
        d.shapes.push_back({"", {}, regressor_fill(vp, make_effect(k, {}), epn)});
        d.params = [](const Shape&, const double* th) { return std::map<std::string, double>{{"j_kg_m2", th[0]}}; };
        break;
      case K::torque_constant: {
        if (!current_log) {
          skip(k, "a torque log has no current to scale");
          continue;
        }
        // Only what is converted through Kt scales (docs/lab-effects.md): the predicted current
        // without the sensor offset and without a friction table in amperes (a measured current).
        const double i0 = f.current_offset_A();
        const double ratio = f.kt_effective_Nm_per_A() / f.kt_Nm_per_A();
        d.ncols = 1;
        d.lower = {-0.9};
        d.shapes.push_back({"", {}, [&pred, &tableA, i0, epn](std::size_t r, double* o) {
                              o[0] = pred[r] - i0 - tableA[r] * epn;
                            }});
        d.params = [ratio](const Shape&, const double* th) {
          return std::map<std::string, double>{{"kt_ratio", ratio / (1.0 + th[0])}};
        };
        break;
      }
      case K::current_offset: {
        if (!current_log) {
          skip(k, "a torque log has no current sensor");
          continue;
        }
        const double i0 = f.current_offset_A();
        d.ncols = 1;
        d.lower = {kNegInf};
        d.shapes.push_back({"", {}, regressor_fill(vp, make_effect(k, {}), 1.0)});  // row in amperes
        d.params = [i0](const Shape&, const double* th) { return std::map<std::string, double>{{"i0_A", i0 + th[0]}}; };
        break;
      }
      case K::torque_offset: {
        if (current_log) {
          skip(k, "a current log has no torque sensor (current_offset is its bias)");
          continue;
        }
        const double t0 = f.torque_offset_Nm();
        d.ncols = 1;
        d.lower = {kNegInf};
        d.shapes.push_back({"", {}, regressor_fill(vp, make_effect(k, {}), 1.0)});  // row in Nm
        d.params = [t0](const Shape&, const double* th) { return std::map<std::string, double>{{"tau0_Nm", t0 + th[0]}}; };
        break;
      }
      case K::load_friction:
        d.ncols = 1;
        d.lower = {0.0};
        d.shapes.push_back({"", {}, regressor_fill(vp, make_effect(k, {}), epn)});
        d.params = [](const Shape&, const double* th) { return std::map<std::string, double>{{"mu", th[0]}}; };
        break;
      case K::hysteresis: {
        // Dahl REPLACES the joint's Coulomb term (thesis 001 eq. 3.7-3.8): the fit's target is
        // the residual plus the Coulomb term the model has, C sign(v); the column is the unit
        // Dahl state z (-> sign(v) in steady sliding), its coefficient the Dahl level fc.
        // Shape: the pre-sliding distance x0 = fc / sigma.
        d.ncols = 1;
        d.lower = {0.0};
        d.replaces_coulomb = true;
        const model::JointFriction* fp = &f;
        d.y_add = [vp, fp, epn](std::size_t r) {
          const model::EffectInput in = vp->input(r);
          return coulomb_level_Nm(*fp, in) * model::sign_of(in.dq_rad_s) * epn;
        };
        const double deg = kTwoPi / 360.0;
        for (double x0_deg : dense ? geometric(0.01, 3.0, 30, false)
                                   : std::vector<double>{0.01, 0.03, 0.06, 0.1, 0.15, 0.25, 0.4, 0.6, 1.0, 1.5, 2.5}) {
          auto series = std::make_shared<std::vector<double>>(dahl_series(lg, j, x0_deg * deg, v.stride));
          storage->push_back(series);
          const std::vector<double>* sp = series.get();
          const std::size_t rs = v.stride;
          d.shapes.push_back({fmt("presliding_deg=%g", x0_deg), {{"presliding_rad", x0_deg * deg}},
                              [sp, rs, epn](std::size_t r, double* o) { o[0] = (*sp)[r / rs] * epn; }});
        }
        d.params = [](const Shape& s, const double* th) {
          const double fc = std::max(th[0], 1e-9);
          return std::map<std::string, double>{{"fc_Nm", fc}, {"sigma_Nm_per_rad", fc / s.fixed.at("presliding_rad")}};
        };
        break;
      }
      case K::payload:
      case K::lugre: continue;
    }
    defs.push_back(std::move(d));
  }
  return defs;
}

std::vector<std::vector<double>> load_columns(const model::Model& m, const log::Log& lg, const Prediction& p,
                                              std::size_t stride) {
  if (!p.load_Nm.empty()) return {};
  const int n = m.joints();
  const std::size_t used = (lg.rows + stride - 1) / stride;
  std::vector<std::vector<double>> L(u(n), std::vector<double>(used, 0.0));
  const std::size_t blocks = std::max<std::size_t>(1, std::min<std::size_t>(64, used / 1024));
  lab::parallel_for(blocks, [&](std::size_t b) {
    model::Workspace ws(m);
    model::VecJ q(n), dq(n);
    for (std::size_t k = lab::block_begin(used, blocks, b); k < lab::block_begin(used, blocks, b + 1); ++k) {
      const std::size_t r = k * stride;
      for (int j = 0; j < n; ++j) {
        q[j] = lg.q_rad[u(j)][r];
        dq[j] = lg.dq_rad_s[u(j)][r];
      }
      model::inverse_dynamics(m, ws, q, dq, model::VecJ::Zero(n));
      for (int j = 0; j < n; ++j) L[u(j)][k] = ws.tau[j];
    }
  });
  return L;
}

// Points a view at the load columns: the prediction's (every row) or load_columns' own.
void load_of(JointView& v, const Prediction& p, const std::vector<std::vector<double>>& own, std::size_t stride) {
  v.load = p.load_Nm.empty() ? &own : &p.load_Nm;
  v.load_stride = p.load_Nm.empty() ? stride : 1;
}

std::vector<double> payload_columns(const model::Model& m, const log::Log& lg, std::size_t stride) {
  const int n = m.joints();
  const std::size_t used = (lg.rows + stride - 1) / stride;
  std::vector<double> Y(used * u(n) * 4);
  // Rows in contiguous blocks side by side (independent rows).
  const std::size_t blocks = std::max<std::size_t>(1, std::min<std::size_t>(64, used / 1024));
  lab::parallel_for(blocks, [&](std::size_t b) {
    model::Workspace ws(m);
    model::VecJ q(n), dq(n), ddq(n);
    model::PayloadRegressor R(n, model::kPayloadParams);
    for (std::size_t k = lab::block_begin(used, blocks, b); k < lab::block_begin(used, blocks, b + 1); ++k) {
      const std::size_t r = k * stride;
      for (int j = 0; j < n; ++j) {
        q[j] = lg.q_rad[u(j)][r];
        dq[j] = lg.dq_rad_s[u(j)][r];
        ddq[j] = lg.ddq_rad_s2[u(j)][r];
      }
      model::payload_regressor(m, ws, q, dq, ddq, R);
      for (int j = 0; j < n; ++j)
        for (int c = 0; c < 4; ++c) Y[(k * u(n) + u(j)) * 4 + u(c)] = R(j, c);
    }
  });
  return Y;
}

std::vector<double> lower_bounds(const JointView& v, const std::vector<double>& cand) {
  std::vector<double> lo = base_lower(v.m->friction(v.j), v.base);
  lo.insert(lo.end(), cand.begin(), cand.end());
  return lo;
}

// Per-fold accumulators of [base | shape columns] against the residual, moving rows only.
std::vector<lab::LsAccumulator> fold_accumulators(const JointView& v, int ncols,
                                                  const std::function<void(std::size_t, double*)>* fill,
                                                  bool with_base, const std::function<double(std::size_t)>* y_add,
                                                  bool interleaved) {
  const std::size_t nb = with_base ? v.base.size() : 0;
  const int p = static_cast<int>(nb) + ncols;
  std::vector<lab::LsAccumulator> folds;
  for (int f = 0; f < kFolds; ++f) folds.emplace_back(std::max(p, 1));
  std::vector<double> x(u(std::max(p, 1)), 0.0);
  const auto& mv = v.p->moving[u(v.j)];
  const auto& res = v.p->residual[u(v.j)];
  const std::size_t n = v.lg->rows;
  // Row r is in fold floor(r kFolds / n): fold f starts at the first r with r kFolds >= f n.
  std::size_t fold = 0;
  auto fold_start = [n](std::size_t f) { return (f * n + kFolds - 1) / kFolds; };
  std::size_t next = fold_start(1);
  for (std::size_t r = 0; r < n; r += v.stride) {
    if (!mv[r]) continue;
    while (r >= next) next = fold_start(++fold + 1);
    const std::size_t fd = interleaved ? (r * kInterleavedBlocks / n) % kFolds : fold;
    if (nb > 0) fill_base(v, r, x.data());
    if (fill && ncols > 0) (*fill)(r, x.data() + nb);
    folds[fd].add_row(x, y_add && *y_add ? res[r] + (*y_add)(r) : res[r]);
  }
  return folds;
}

lab::LsAccumulator merged(const std::vector<lab::LsAccumulator>& folds, int except) {
  lab::LsAccumulator acc(folds[0].params());
  for (int f = 0; f < static_cast<int>(folds.size()); ++f)
    if (f != except) acc.merge(folds[u(f)]);
  return acc;
}

// Nested CV over shapes: for each held-out fold the shape is chosen by training RSS.
Evaluated evaluate(const std::vector<std::vector<lab::LsAccumulator>>& per_shape, const std::vector<double>& lower) {
  Evaluated e;
  const int S = static_cast<int>(per_shape.size());
  for (int f = 0; f < kFolds; ++f) {
    double best_train = std::numeric_limits<double>::infinity();
    double held = 0.0;
    for (int s = 0; s < S; ++s) {
      const lab::LsAccumulator train = merged(per_shape[u(s)], f);
      if (train.rows() == 0) continue;
      const lab::LsResult r = lab::solve_bounded(train, lower);
      const double tr = train.rss(r.params);
      if (tr < best_train) {
        best_train = tr;
        held = per_shape[u(s)][u(f)].rows() ? per_shape[u(s)][u(f)].rss(r.params) : 0.0;
      }
    }
    e.ss_after += held;
  }
  double best = std::numeric_limits<double>::infinity();
  for (int s = 0; s < S; ++s) {
    const lab::LsAccumulator all = merged(per_shape[u(s)], -1);
    if (all.rows() == 0) continue;
    lab::LsResult r = lab::solve_bounded(all, lower);
    const double rss = all.rss(r.params);
    if (rss < best) {
      best = rss;
      e.best_shape = s;
      e.theta = r.params;
      e.full = std::move(r);
    }
  }
  return e;
}

double ss_of(const std::vector<lab::LsAccumulator>& folds) {
  double s = 0.0;
  for (const auto& f : folds) s += f.rows() ? f.yty() : 0.0;
  return s;
}

std::size_t rows_of(const std::vector<lab::LsAccumulator>& folds) {
  std::size_t s = 0;
  for (const auto& f : folds) s += f.rows();
  return s;
}

std::size_t max_fold_rows(const std::vector<lab::LsAccumulator>& folds) {
  std::size_t m = 0;
  for (const auto& f : folds) m = std::max(m, f.rows());
  return m;
}

}  // namespace ff::ffmodel::lablib::detail
