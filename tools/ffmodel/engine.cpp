#include "tools/ffmodel/engine.hpp"

#include "log/populate.hpp"
#include "model/rnea.hpp"
#include "tools/ffmodel/lab/differentiate.hpp"
#include "tools/ffmodel/lab/parallel.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numeric>

namespace ff::ffmodel {

namespace {
constexpr double kTwoPi = 6.28318530717958647692;
constexpr double kNegInf = -std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
using JU = std::size_t;
inline JU u(int i) { return static_cast<JU>(i); }
}  // namespace

double rest_threshold_rad_s(const model::Model& m, int joint) {
  return std::max(kRestMinRadS, kRestSpeedFraction * m.joint(joint).speed_max_rad_s);
}

double effort_per_Nm(const model::Model& m, int joint, log::EffortKind kind) {
  return kind == log::EffortKind::current_A ? 1.0 / m.friction(joint).kt_effective_Nm_per_A() : 1.0;
}

LogLoadOptions LogLoadOptions::from_args(const Args& a) {
  LogLoadOptions o;
  o.diff_window = a.get_int("diff-window", 15, 1, 100000);
  o.skip_bad_rows = a.flag("skip-bad-rows");
  o.include_teach = a.flag("include-teach");
  return o;
}

namespace {
// Keeps the rows with keep[r] != 0 in every column of the log.
void keep_rows(log::Log& lg, const std::vector<std::uint8_t>& keep, std::size_t kept) {
  auto filter = [&](auto& v) {
    if (v.empty()) return;
    std::remove_reference_t<decltype(v)> out;
    out.reserve(kept);
    for (std::size_t r = 0; r < v.size(); ++r)
      if (keep[r]) out.push_back(v[r]);
    v.swap(out);
  };
  auto filter_group = [&](auto& g) {
    for (auto& v : g) filter(v);
  };
  filter(lg.t_s);
  filter_group(lg.q_rad);
  filter_group(lg.dq_rad_s);
  filter_group(lg.effort);
  filter_group(lg.ddq_rad_s2);
  filter_group(lg.temp_C);
  filter_group(lg.tau_cmd_Nm);
  filter_group(lg.tau_ext_Nm);
  filter(lg.mode);
  filter(lg.seq);
  lg.rows = kept;
}
}  // namespace

Json mode_exclusion_json(const ModeExclusion& e) {
  Json ex = Json::object();
  for (const auto& [mode, rows] : e.excluded) ex[mode] = rows;
  Json why = Json::array();
  for (const char* mname : kHandModes) why.push_back(std::string(mname) + ": a hand acts (its torque is not the model's)");
  return {{"mode_column", e.has_mode}, {"rows_read", e.rows_read}, {"rows_scored", e.rows_kept},
          {"excluded", ex}, {"include_teach", e.include_teach}, {"why", e.has_mode ? why : Json::array()}};
}

std::string mode_exclusion_text(const ModeExclusion& e) {
  if (!e.has_mode) return fmt("mode: the log has no mode column: all %zu rows scored (a hand or contact is not excluded)", e.rows_read);
  std::string dropped;
  for (const auto& [mode, rows] : e.excluded) dropped += fmt("%s%s %zu", dropped.empty() ? "" : ", ", mode.c_str(), rows);
  if (dropped.empty())
    return fmt("mode: all %zu rows scored (no %s rows%s)", e.rows_read, kHandModes[0],
               e.include_teach ? ", --include-teach" : "");
  return fmt("mode: %zu of %zu rows excluded (%s: a hand acts; --include-teach scores them), %zu scored",
             e.rows_read - e.rows_kept, e.rows_read, dropped.c_str(), e.rows_kept);
}

log::Log load_log(const std::string& path, const model::Model& m, const LogLoadOptions& options, ModeExclusion* excluded) {
  log::ReadOptions ro;
  ro.skip_bad_rows = options.skip_bad_rows;
  ro.load_tau_cmd = false;
  ro.load_tau_ext = false;
  ro.load_mode = true;
  ro.load_seq = false;
  ro.threads = lab::worker_count();
  log::Log lg;
  try {
    lg = log::read_log_v1(path, ro);
  } catch (const log::LogError& e) {
    throw CliError(kExitInvalid, e.what());
  }
  if (lg.joints != m.joints())
    throw CliError(kExitInvalid, path + ":1:1: the log has " + std::to_string(lg.joints) + " joints, the config (" +
                                     m.name() + ") has " + std::to_string(m.joints()));
  if (options.diff_window < 1) throw CliError(kExitInvalid, "--diff-window must be >= 1");
  lab::ensure_ddq(lg, options.diff_window);
  ModeExclusion ex;
  ex.has_mode = lg.has_mode();
  ex.rows_read = ex.rows_kept = lg.rows;
  ex.include_teach = options.include_teach;
  if (ex.has_mode && !options.include_teach) {
    std::vector<std::uint8_t> drop_name(lg.mode_names.size(), 0);
    for (std::size_t k = 0; k < lg.mode_names.size(); ++k)
      for (const char* mname : kHandModes)
        if (lg.mode_names[k] == mname) drop_name[k] = 1;
    std::vector<std::uint8_t> keep(lg.rows, 1);
    for (std::size_t r = 0; r < lg.rows; ++r)
      if (drop_name[lg.mode[r]]) {
        keep[r] = 0;
        --ex.rows_kept;
        ++ex.excluded[lg.mode_names[lg.mode[r]]];
      }
    if (ex.rows_kept == 0)
      throw CliError(kExitInvalid, path + ": every row is in mode " + kHandModes[0] +
                                       " (a hand acts, its torque is not the model's): nothing to score; --include-teach "
                                       "scores them anyway");
    if (ex.rows_kept != lg.rows) keep_rows(lg, keep, ex.rows_kept);
  }
  lg.mode.clear();
  lg.mode.shrink_to_fit();
  if (excluded) *excluded = ex;
  return lg;
}

Prediction predict(const model::Model& m, const log::Log& lg) {
  const int n = m.joints();
  const std::size_t rows = lg.rows;
  Prediction p;
  p.joints = n;
  p.rows = rows;
  p.kind = lg.effort_kind;
  bool need_load = false;
  for (int j = 0; j < n; ++j) need_load |= m.friction(j).has_effect(model::EffectKind::load_friction);
  p.tau_rb_Nm.resize(u(n));
  if (need_load) p.load_Nm.resize(u(n));
  for (auto* g : {&p.friction_Nm, &p.predicted, &p.residual, &p.temp_C}) g->resize(u(n));
  p.moving.resize(u(n));
  p.rest_threshold_rad_s.resize(u(n));
  p.excluded_at_rest.assign(u(n), 0);
  for (int j = 0; j < n; ++j) p.rest_threshold_rad_s[u(j)] = rest_threshold_rad_s(m, j);
  lab::parallel_for(u(n), [&](std::size_t ju) {
    p.tau_rb_Nm[ju] = log::populated_vector<double>(rows);
    if (need_load) p.load_Nm[ju] = log::populated_vector<double>(rows);
  });
  // 1. Rigid body, rows in contiguous blocks (independent rows, one workspace per block).
  //    Load of the load_friction effect: C dq + G, as model::PlantSim defines it (the gear's
  //    static and velocity load; the inertial part is not included). Only when a joint has the
  //    effect (diagnose and add compute it for the rows they use otherwise).
  const std::size_t blocks = std::max<std::size_t>(1, std::min<std::size_t>(64, rows / 4096));
  lab::parallel_for(blocks, [&](std::size_t b) {
    model::Workspace ws(m);
    model::VecJ q(n), dq(n), ddq(n);
    for (std::size_t r = lab::block_begin(rows, blocks, b); r < lab::block_begin(rows, blocks, b + 1); ++r) {
      for (int j = 0; j < n; ++j) {
        q[j] = lg.q_rad[u(j)][r];
        dq[j] = lg.dq_rad_s[u(j)][r];
        ddq[j] = lg.ddq_rad_s2[u(j)][r];
      }
      if (need_load) {
        model::inverse_dynamics(m, ws, q, dq, model::VecJ::Zero(n));
        for (int j = 0; j < n; ++j) p.load_Nm[u(j)][r] = ws.tau[j];
      }
      model::inverse_dynamics(m, ws, q, dq, ddq);
      for (int j = 0; j < n; ++j) p.tau_rb_Nm[u(j)][r] = ws.tau[j];
    }
  });
  // 2. Friction and the prediction, one joint at a time (stateful effects are advanced along
  //    the time stamps, so rows in order).
  lab::parallel_for(u(n), [&](std::size_t ju) {
    const int j = static_cast<int>(ju);
    const auto& f = m.friction(j);
    auto& fr = p.friction_Nm[ju] = log::populated_vector<double>(rows);
    auto& pr = p.predicted[ju] = log::populated_vector<double>(rows);
    auto& rs = p.residual[ju] = log::populated_vector<double>(rows);
    auto& tc = p.temp_C[ju] = log::populated_vector<double>(rows);
    auto& mvv = p.moving[ju] = log::populated_vector<std::uint8_t>(rows);
    const auto& tau_rb = p.tau_rb_Nm[ju];
    std::array<double, model::kMaxEffectsPerJoint> states{};
    std::span<double> st(states.data(), u(f.effect_count()));
    const double thr = p.rest_threshold_rad_s[ju];
    std::size_t excluded = 0;
    for (std::size_t r = 0; r < rows; ++r) {
      const double dt = r == 0 ? 0.0 : lg.t_s[r] - lg.t_s[r - 1];
      model::EffectInput in;
      in.q_rad = lg.q_rad[ju][r];
      in.dq_rad_s = lg.dq_rad_s[ju][r];
      in.ddq_rad_s2 = lg.ddq_rad_s2[ju][r];
      in.temp_C = lg.has_temp() ? lg.temp_C[ju][r] : m.joint(j).fixed_temperature_C;
      in.load_Nm = need_load ? p.load_Nm[ju][r] : 0.0;
      if (dt > 0.0) f.advance_states(in, st, dt);
      const double tf = f.torque_Nm(in, st);
      fr[r] = tf;
      tc[r] = in.temp_C;
      const double pred = lg.effort_kind == log::EffortKind::current_A ? f.current_from_torque_A(tau_rb[r] + tf)
                                                                         : tau_rb[r] + tf;
      pr[r] = pred;
      rs[r] = lg.effort[ju][r] - pred;
      const bool mv = std::abs(in.dq_rad_s) >= thr;
      mvv[r] = mv ? 1 : 0;
      if (!mv) ++excluded;
    }
    p.excluded_at_rest[ju] = excluded;
  });
  // A joint that moves only in a few short bursts (a held joint slipping) gives no usable
  // friction data: below kMinMovingSamples (or 2 % of the rows) it is treated as at rest.
  const std::size_t min_moving = std::max<std::size_t>(kMinMovingSamples, lg.rows / 50);
  for (int j = 0; j < n; ++j) {
    if (lg.rows - p.excluded_at_rest[u(j)] >= min_moving) continue;
    std::fill(p.moving[u(j)].begin(), p.moving[u(j)].end(), std::uint8_t{0});
    p.excluded_at_rest[u(j)] = lg.rows;
  }
  p.hold = lab::hold_mask(lg);
  return p;
}

// ---- compare ----------------------------------------------------------------------------
JointScore score_joint(const log::Log& lg, const Prediction& p, int j) {
  JointScore s;
  s.joint = j + 1;
  s.moving = lab::fit_stats(lg.effort[u(j)], p.predicted[u(j)], p.moving[u(j)]);
  s.all = lab::fit_stats(lg.effort[u(j)], p.predicted[u(j)]);
  s.noise = lab::estimate_noise(lg.effort[u(j)], p.hold);
  lab::WhitenessOptions wo;
  wo.decimation = lab::decimation_for(lg);
  wo.z = kWhitenessZ;
  s.whiteness = lab::whiteness_test(p.residual[u(j)], wo, p.hold, p.moving[u(j)]);
  s.excluded_at_rest = p.excluded_at_rest[u(j)];
  return s;
}

namespace {

Json bins_json(const std::vector<lab::Bin>& bins) {
  Json a = Json::array();
  for (const auto& b : bins)
    a.push_back({{"lo", num(b.lo)}, {"hi", num(b.hi)}, {"count", b.count}, {"mean_residual", num(b.mean_residual)},
                 {"rmse", num(b.rmse)}, {"mean_measured", num(b.mean_measured)}});
  return a;
}

Json whiteness_json(const lab::Whiteness& w) {
  return {{"white", w.white}, {"fraction_outside", num(w.fraction_outside)}, {"max_abs_acf", num(w.max_abs_acf)},
          {"lags", w.lags}, {"band", num(w.band)}, {"n", w.n}, {"decimation", w.decimation}};
}

}  // namespace

Json compare_json(const model::Model& m, const log::Log& lg, const Prediction& p, const std::vector<int>& joints0) {
  (void)m;
  const std::string unit(log::effort_unit(lg.effort_kind));
  Json out;
  out["effort_unit"] = unit;
  out["log"] = lg.file;
  out["rows"] = lg.rows;
  out["skipped_rows"] = lg.skipped_rows;
  out["ddq_source"] = "log or central difference";
  // The figures of each joint (independent: computed side by side), then the JSON in order.
  struct Figures {
    JointScore s;
    std::vector<lab::Bin> vb, pb, ab, tb, temp;
    std::vector<lab::Segment> segments;
  };
  std::vector<Figures> fig(joints0.size());
  lab::SegmentOptions so;
  so.count = 2;
  so.effort_unit = unit;
  so.window = std::max<std::size_t>(50, lg.rows / 40);
  lab::parallel_for(joints0.size(), [&](std::size_t k) {
    const int j = joints0[k];
    Figures& g = fig[k];
    g.s = score_joint(lg, p, j);
    const auto& mv = p.moving[u(j)];
    const auto& res = p.residual[u(j)];
    const auto& meas = lg.effort[u(j)];
    g.vb = lab::bin_residual(lg.dq_rad_s[u(j)], res, meas, 8, lab::BinSpacing::equal_width, mv);
    g.pb = lab::bin_residual(lg.q_rad[u(j)], res, meas, 8, lab::BinSpacing::equal_width, mv);
    g.ab = lab::bin_residual(lg.ddq_rad_s2[u(j)], res, meas, 8, lab::BinSpacing::equal_width, mv);
    g.tb = lab::bin_residual(lg.t_s, res, meas, 10, lab::BinSpacing::equal_width, mv);
    if (lg.has_temp()) g.temp = lab::bin_residual(lg.temp_C[u(j)], res, meas, 6, lab::BinSpacing::equal_width, mv);
    g.segments = lab::worst_segments(lg.t_s, lg.dq_rad_s[u(j)], meas, p.predicted[u(j)], so, mv);
  });
  Json joints = Json::array();
  for (std::size_t k = 0; k < joints0.size(); ++k) {
    const int j = joints0[k];
    const Figures& g = fig[k];
    const JointScore& s = g.s;
    Json o;
    o["joint"] = j + 1;
    const bool moved = s.moving.n > 0;  // a joint that never moved has no scores (null), not 0
    o["rmse"] = num(moved ? s.moving.rmse : kNaN);
    o["nrmse"] = num(moved ? s.moving.nrmse : kNaN);
    o["r2"] = num(moved ? s.moving.r2 : kNaN);
    o["max_abs"] = num(moved ? s.moving.max_abs : kNaN);
    o["mean_residual"] = num(moved ? s.moving.mean_residual : kNaN);
    o["n"] = s.moving.n;
    o["rmse_all"] = num(s.all.rmse);
    o["excluded_at_rest"] = s.excluded_at_rest;
    o["rest_threshold_rad_s"] = num(p.rest_threshold_rad_s[u(j)]);
    o["noise"] = num(s.noise.sigma);
    o["rmse_over_noise"] = num(moved && s.noise.sigma > 0 ? s.moving.rmse / s.noise.sigma : kNaN);
    o["whiteness"] = whiteness_json(s.whiteness);
    Json bins;
    bins["velocity_rad_s"] = bins_json(g.vb);
    bins["position_rad"] = bins_json(g.pb);
    if (lg.has_temp()) bins["temperature_C"] = bins_json(g.temp);
    bins["acceleration_rad_s2"] = bins_json(g.ab);
    bins["time_s"] = bins_json(g.tb);
    o["bins"] = bins;
    Json worst = Json::array();
    const std::string jn = "joint " + std::to_string(j + 1) + ", ";
    for (std::size_t b : lab::worst_bins(g.vb, 2)) worst.push_back(jn + lab::describe_bin(g.vb[b], "dq", "rad/s", unit));
    for (std::size_t b : lab::worst_bins(g.pb, 1)) worst.push_back(jn + lab::describe_bin(g.pb[b], "q", "rad", unit));
    for (const auto& seg : g.segments) worst.push_back(jn + seg.description);
    o["worst"] = worst;
    joints.push_back(o);
  }
  out["joints"] = joints;
  return out;
}

// ---- candidate machinery ----------------------------------------------------------------
namespace {

// Columns of the existing linear friction parameters of one joint (re-fitted jointly with
// every candidate, and by add): table fc, fv, fb, ft (those non-zero in some set), and the
// linear parameters of the joint's torque effects. Values in Nm per unit parameter (table
// parameters in table units), times effort_per_Nm at use.
struct BaseColumn {
  enum Kind { table_fc, table_fv, table_fb, table_ft, effect_linear } kind;
  int effect_index = -1;  // effect_linear
  int k = 0;              // index into linear_part
  std::string effect;     // vocabulary name it belongs to
  std::string name;
};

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
    if (kind == model::EffectKind::current_offset || kind == model::EffectKind::torque_constant) continue;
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

struct JointView {
  const model::Model* m = nullptr;
  const log::Log* lg = nullptr;
  const Prediction* p = nullptr;
  int j = 0;
  double epn = 1.0;  // effort per Nm
  std::vector<BaseColumn> base;
  const std::vector<double>* payload_Y = nullptr;  // [(row / stride) * joints * 4 + j * 4 + k]
  std::size_t stride = 1;                           // rows used: every stride-th
  const std::vector<std::vector<double>>* load = nullptr;  // C dq + G [joint][row / load_stride]
  std::size_t load_stride = 1;
};

void fill_base(const JointView& v, std::size_t r, double* out) {
  const auto& f = v.m->friction(v.j);
  const double dq = v.lg->dq_rad_s[u(v.j)][r];
  const double vt = dq * f.rad_s_to_table_velocity();
  const double sc = f.table_effort_to_Nm() * v.epn;
  const double sg = model::sign_of(dq);
  model::EffectInput in;
  in.q_rad = v.lg->q_rad[u(v.j)][r];
  in.dq_rad_s = dq;
  in.ddq_rad_s2 = v.lg->ddq_rad_s2[u(v.j)][r];
  in.temp_C = v.p->temp_C[u(v.j)][r];
  in.load_Nm = (*v.load)[u(v.j)][r / v.load_stride];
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

// One shape of a candidate: fills its columns for a row.
struct Shape {
  std::string label;
  std::map<std::string, double> fixed;  // shape parameters, catalogue names
  std::function<void(std::size_t, double*)> fill;
};
struct CandidateDef {
  model::EffectKind kind;
  int ncols = 0;
  std::vector<double> lower;  // per candidate column
  std::vector<Shape> shapes;
  // Catalogue parameters from the shape and the fitted column coefficients.
  std::function<std::map<std::string, double>(const Shape&, const double*)> params;
};

// The Dahl state (fc = 1) along the log, at every stride-th row, [row / stride] (long logs in
// diagnose: the state is advanced over stride samples at once with the velocity of the row,
// exact for constant velocity, an approximation otherwise).
std::vector<double> dahl_series(const log::Log& lg, int j, double s_per_rad, std::size_t stride) {
  model::Effect e;
  e.kind = model::EffectKind::hysteresis;
  e.p[0] = s_per_rad;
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

// Candidate definitions for a joint. `skipped` collects the effects not tried and why.
std::vector<CandidateDef> candidate_defs(const JointView& v, std::vector<std::string>* skipped,
                                         std::vector<std::shared_ptr<std::vector<double>>>* storage,
                                         std::optional<model::EffectKind> only = std::nullopt, bool dense = false,
                                         bool with_base = false) {
  using K = model::EffectKind;
  const auto& f = v.m->friction(v.j);
  const log::Log& lg = *v.lg;
  const int j = v.j;
  const double epn = v.epn;
  const bool current_log = lg.effort_kind == log::EffortKind::current_A;
  std::vector<CandidateDef> defs;
  auto skip = [&](K k, const std::string& why) {
    if (skipped) skipped->push_back(std::string(model::effect_info(k).name) + ": " + why);
  };
  auto wanted = [&](K k) { return !only || *only == k; };
  const auto& dqv = lg.dq_rad_s[u(j)];
  const auto& qv = lg.q_rad[u(j)];
  const auto& ddqv = lg.ddq_rad_s2[u(j)];
  const auto& tv = v.p->temp_C[u(j)];
  const auto& rb = (*v.load)[u(j)];
  const std::size_t ls = v.load_stride;
  const auto& pred = v.p->predicted[u(j)];
  for (const auto& info : model::effect_catalog()) {
    const K k = info.kind;
    if (info.truth_only || !wanted(k)) continue;
    if (info.scope == model::EffectScope::joint && f.has_effect(k)) continue;  // the model has it
    CandidateDef d;
    d.kind = k;
    switch (k) {
      case K::coulomb: {
        if (table_has(f, 0)) continue;  // the table's fc is the Coulomb term
        d.ncols = 1;
        d.lower = {0.0};
        for (double b : dense ? geometric(2.0, 200.0, 16, true) : std::vector<double>{0.0, 5.0, 10.0, 20.0, 50.0, 100.0})
          d.shapes.push_back({"b_s_per_rad=" + fmt("%g", b), {{"b_s_per_rad", b}, {"v_offset_rad_s", 0.0}},
                              [&dqv, b, epn](std::size_t r, double* o) {
                                o[0] = (b > 0 ? std::tanh(0.5 * b * dqv[r]) : model::sign_of(dqv[r])) * epn;
                              }});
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
        d.shapes.push_back({"", {}, [&dqv, epn](std::size_t r, double* o) { o[0] = dqv[r] * epn; }});
        d.params = [](const Shape&, const double* th) { return std::map<std::string, double>{{"fv_Nm_s_per_rad", th[0]}}; };
        break;
      case K::velocity_poly:
        if (table_has(f, 2)) continue;
        d.ncols = 2;
        d.lower = {kNegInf, kNegInf};
        d.shapes.push_back({"", {}, [&dqv, epn](std::size_t r, double* o) {
                              const double x = dqv[r];
                              o[0] = x * std::abs(x) * epn;
                              o[1] = x * x * x * epn;
                            }});
        d.params = [](const Shape&, const double* th) {
          return std::map<std::string, double>{{"fb_Nm_s2_per_rad2", th[0]}, {"ft_Nm_s3_per_rad3", th[1]}};
        };
        break;
      case K::stribeck:
        d.ncols = 1;
        d.lower = {0.0};
        for (double ex : dense ? std::vector<double>{0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5} : std::vector<double>{1.0, 2.0})
          for (double vs : dense ? geometric(0.015, 1.0, 24, false)
                                 : std::vector<double>{0.02, 0.035, 0.05, 0.07, 0.1, 0.15, 0.22, 0.33, 0.5, 0.75}) {
            // Exponent 1: pow(a, 1) is a (glibc's pow is within 0.52 ulp of the exact result, and a
            // is a double: nothing else is that close), so the call is skipped.
            if (ex == 1.0)
              d.shapes.push_back({fmt("vs_rad_s=%g,exponent=%g", vs, ex), {{"vs_rad_s", vs}, {"exponent", ex}},
                                  [&dqv, vs, epn](std::size_t r, double* o) {
                                    const double x = dqv[r];
                                    o[0] = model::sign_of(x) * std::exp(-(std::abs(x) / vs)) * epn;
                                  }});
            else
              d.shapes.push_back({fmt("vs_rad_s=%g,exponent=%g", vs, ex), {{"vs_rad_s", vs}, {"exponent", ex}},
                                  [&dqv, vs, ex, epn](std::size_t r, double* o) {
                                    const double x = dqv[r];
                                    o[0] = model::sign_of(x) * std::exp(-std::pow(std::abs(x) / vs, ex)) * epn;
                                  }});
          }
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
        d.shapes.push_back({"", {{"reference_C", tm}}, [&dqv, &tv, tm, epn, base_fv](std::size_t r, double* o) {
                              o[0] = (tv[r] - tm) * dqv[r] * epn;
                              if (!base_fv) o[1] = dqv[r] * epn;
                            }});
        d.params = [tm, base_fv](const Shape&, const double* th) {
          double ref = tm;
          if (!base_fv && std::abs(th[0]) > 0) ref = std::clamp(tm - th[1] / th[0], -50.0, 200.0);
          return std::map<std::string, double>{{"dfv_dT_Nm_s_per_rad_K", th[0]}, {"reference_C", ref}};
        };
        break;
      }
      case K::position_ripple: {
        // Only periods that repeat at least twice inside the logged range of moving samples:
        // over a shorter range a slow sine/cosine series fits any smooth error (an offset, a
        // gravity error) and "periodic in angle" cannot be told from it.
        double qlo = std::numeric_limits<double>::infinity(), qhi = -qlo;
        const auto& mv = v.p->moving[u(j)];
        for (std::size_t r = 0; r < qv.size(); ++r)
          if (mv[r]) {
            qlo = std::min(qlo, qv[r]);
            qhi = std::max(qhi, qv[r]);
          }
        const double range = qhi > qlo ? qhi - qlo : 0.0;
        d.ncols = 6;
        d.lower.assign(6, kNegInf);
        for (int per : {2, 3, 4, 6, 8, 10, 12, 16, 20, 24, 30, 36, 40, 50, 60, 72, 90, 100, 120}) {
          const double period = kTwoPi / per;
          if (range < 2.0 * period) continue;
          d.shapes.push_back({fmt("period_rad=2pi/%d", per), {{"period_rad", period}},
                              [&qv, period, epn](std::size_t r, double* o) {
                                const double x = kTwoPi * qv[r] / period;
                                // Harmonics 2 and 3 from sin x, cos x by the double- and
                                // triple-angle identities (a few ulp from sin(2x) etc., far
                                // below the log's 9 digits; one sincos per row instead of three).
                                const double s1 = std::sin(x), c1 = std::cos(x);
                                const double s2 = 2.0 * s1 * c1, c2 = (c1 - s1) * (c1 + s1);
                                const double s3 = s2 * c1 + c2 * s1, c3 = c2 * c1 - s2 * s1;
                                o[0] = s1 * epn;
                                o[1] = c1 * epn;
                                o[2] = s2 * epn;
                                o[3] = c2 * epn;
                                o[4] = s3 * epn;
                                o[5] = c3 * epn;
                              }});
        }
        d.params = [](const Shape& s, const double* th) {
          auto p = s.fixed;
          const char* names[6] = {"a1_Nm", "b1_Nm", "a2_Nm", "b2_Nm", "a3_Nm", "b3_Nm"};
          for (int i = 0; i < 6; ++i) p[names[i]] = th[i];
          return p;
        };
        if (d.shapes.empty()) {
          skip(k, fmt("the joint moved over %.3f rad only: no grid period repeats twice", range));
          continue;
        }
        break;
      }
      case K::inertia:
        d.ncols = 1;
        d.lower = {kNegInf};
        d.shapes.push_back({"", {}, [&ddqv, epn](std::size_t r, double* o) { o[0] = ddqv[r] * epn; }});
        d.params = [](const Shape&, const double* th) { return std::map<std::string, double>{{"j_kg_m2", th[0]}}; };
        break;
      case K::payload: {
        if (!v.payload_Y) {
          skip(k, "payload regressor not computed");
          continue;
        }
        const std::vector<double>* Y = v.payload_Y;
        const std::size_t stride = u(v.m->joints()) * 4;
        const std::size_t rs = v.stride;
        d.ncols = 4;
        d.lower = {0.0, kNegInf, kNegInf, kNegInf};
        d.shapes.push_back({"", {}, [Y, stride, rs, j, epn](std::size_t r, double* o) {
                              for (int c = 0; c < 4; ++c) o[c] = (*Y)[(r / rs) * stride + u(j) * 4 + u(c)] * epn;
                            }});
        d.params = [](const Shape&, const double* th) {
          const double mkg = th[0];
          const double inv = mkg > 1e-9 ? 1.0 / mkg : 0.0;
          return std::map<std::string, double>{
              {"mass_kg", mkg}, {"cx_m", th[1] * inv}, {"cy_m", th[2] * inv}, {"cz_m", th[3] * inv}};
        };
        break;
      }
      case K::torque_constant: {
        if (!current_log) {
          skip(k, "a torque log has no current to scale");
          continue;
        }
        const double i0 = f.current_offset_A();
        const double ratio = f.kt_effective_Nm_per_A() / f.kt_Nm_per_A();
        d.ncols = 1;
        d.lower = {-0.9};
        d.shapes.push_back({"", {}, [&pred, i0](std::size_t r, double* o) { o[0] = pred[r] - i0; }});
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
        d.shapes.push_back({"", {}, [](std::size_t, double* o) { o[0] = 1.0; }});
        d.params = [i0](const Shape&, const double* th) { return std::map<std::string, double>{{"i0_A", i0 + th[0]}}; };
        break;
      }
      case K::load_friction:
        d.ncols = 1;
        d.lower = {0.0};
        d.shapes.push_back({"", {}, [&dqv, &rb, ls, epn](std::size_t r, double* o) {
                              o[0] = std::abs(rb[r / ls]) * model::sign_of(dqv[r]) * epn;
                            }});
        d.params = [](const Shape&, const double* th) { return std::map<std::string, double>{{"mu", th[0]}}; };
        break;
      case K::hysteresis:
        d.ncols = 1;
        d.lower = {0.0};
        for (double s : dense ? geometric(10.0, 5000.0, 28, false)
                              : std::vector<double>{20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0}) {
          auto series = std::make_shared<std::vector<double>>(dahl_series(lg, j, s, v.stride));
          storage->push_back(series);
          const std::vector<double>* sp = series.get();
          const std::size_t rs = v.stride;
          d.shapes.push_back({fmt("sigma_over_fc_per_rad=%g", s), {{"sigma_over_fc_per_rad", s}},
                              [sp, rs, epn](std::size_t r, double* o) { o[0] = (*sp)[r / rs] * epn; }});
        }
        d.params = [](const Shape& s, const double* th) {
          const double fc = std::max(th[0], 1e-9);
          return std::map<std::string, double>{{"fc_Nm", fc},
                                               {"sigma_Nm_per_rad", s.fixed.at("sigma_over_fc_per_rad") * fc}};
        };
        break;
      case K::lugre: continue;
    }
    defs.push_back(std::move(d));
  }
  return defs;
}

// C dq + G at the rows used (every stride-th, [row / stride]). Empty when the prediction has
// it (every row): see load_of.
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

std::vector<double> payload_columns(const model::Model& m, const log::Log& lg, std::size_t stride = 1) {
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

struct Evaluated {
  double ss_after = 0.0;      // held-out, nested shape selection
  int best_shape = 0;         // on the full data
  Eigen::VectorXd theta;      // full-data fit at best_shape, [base | candidate]
  lab::LsResult full;
};

std::vector<double> lower_bounds(const JointView& v, const std::vector<double>& cand) {
  std::vector<double> lo = base_lower(v.m->friction(v.j), v.base);
  lo.insert(lo.end(), cand.begin(), cand.end());
  return lo;
}

// Per-fold accumulators of [base | shape columns] against the residual, moving rows only.
std::vector<lab::LsAccumulator> fold_accumulators(const JointView& v, int ncols,
                                                  const std::function<void(std::size_t, double*)>* fill,
                                                  bool with_base = true) {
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
    if (nb > 0) fill_base(v, r, x.data());
    if (fill && ncols > 0) (*fill)(r, x.data() + nb);
    folds[fold].add_row(x, res[r]);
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

}  // namespace

// ---- diagnose ---------------------------------------------------------------------------
std::vector<JointDiagnosis> diagnose(const model::Model& m, const log::Log& lg, const Prediction& p,
                                     const std::vector<int>& joints0) {
  // Long logs: the candidate search uses every stride-th row (at most kDiagnoseMaxRows rows;
  // neighbouring samples of a 1 kHz log carry nearly the same information). The folds stay
  // contiguous time blocks; the scores (rmse, noise, whiteness) use every row.
  const std::size_t stride = std::max<std::size_t>(1, (lg.rows + kDiagnoseMaxRows - 1) / kDiagnoseMaxRows);
  const std::vector<double> Y = payload_columns(m, lg, stride);
  const auto load = load_columns(m, lg, p, stride);
  // Work of one joint; the steps below run side by side over joints, then over the joints'
  // candidates (the bulk), then over joints again; every result goes to its own slot.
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
  };
  std::vector<std::unique_ptr<JointWork>> work(joints0.size());
  lab::parallel_for(joints0.size(), [&](std::size_t slot) {
    auto w = std::make_unique<JointWork>();
    const int j = joints0[slot];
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
    v.payload_Y = &Y;
    v.stride = stride;
    load_of(v, p, load, stride);
    w->defs = candidate_defs(v, &d.skipped, &w->storage);
    // Candidates are scored ALONE on the residual (the existing friction is not re-fitted in
    // the cross-validation: with contiguous time blocks of a speed-stepped experiment a
    // re-fitted eq. (9) polynomial extrapolates to the held-out speeds, and every candidate
    // would then "explain" that extrapolation error). add re-fits them jointly.
    const auto res_folds = fold_accumulators(v, 1, nullptr, false);
    w->ss_before = ss_of(res_folds);
    w->n_moving = rows_of(res_folds);
    w->kept.resize(w->defs.size());
    work[slot] = std::move(w);
  });
  // Every (joint, candidate), the ones with more regressor work first (balance).
  std::vector<std::pair<std::size_t, std::size_t>> tasks;
  for (std::size_t k = 0; k < work.size(); ++k)
    for (std::size_t i = 0; i < work[k]->defs.size(); ++i) tasks.emplace_back(k, i);
  auto cost = [&](const std::pair<std::size_t, std::size_t>& t) {
    const CandidateDef& def = work[t.first]->defs[t.second];
    return def.shapes.size() * u(def.ncols + 2) * u(def.ncols + 2);
  };
  std::stable_sort(tasks.begin(), tasks.end(), [&](const auto& a, const auto& b) { return cost(a) > cost(b); });
  lab::parallel_for(tasks.size(), [&](std::size_t t) {
    JointWork& w = *work[tasks[t].first];
    const CandidateDef& def = w.defs[tasks[t].second];
    std::vector<std::vector<lab::LsAccumulator>> per_shape;
    for (const auto& s : def.shapes) per_shape.push_back(fold_accumulators(w.v, def.ncols, &s.fill, false));
    Evaluated e = evaluate(per_shape, def.lower);
    const double ss_before = w.ss_before;
    const double ss_base = ss_before;
    CandidateFit c;
    c.effect = std::string(model::effect_info(def.kind).name);
    c.joint0 = w.v.j;
    c.explained = ss_before > 0 ? (ss_base - e.ss_after) / ss_before : 0.0;
    c.rmse_after = w.n_moving ? std::sqrt(e.ss_after / static_cast<double>(w.n_moving)) : 0.0;
    if (e.theta.size() > 0) {
      const Shape& sh = def.shapes[u(e.best_shape)];
      c.params = def.params(sh, e.theta.data());
      c.shape = sh.label;
    }
    c.why = std::string(model::effect_info(def.kind).physics);
    c.claimed = !w.d.at_noise_floor && c.explained >= kClaimExplained;
    w.kept[tasks[t].second] = {c, &def, e.best_shape, std::move(e.full)};
  });
  // The ambiguity checks of every joint (a claimed candidate against the existing friction;
  // pairs of claimed candidates) as one task list too; their findings are collected in the
  // order the checks are listed, per joint.
  struct Check {
    std::size_t joint = 0;
    std::size_t a = 0;
    std::size_t b = 0;   // == a: candidate a against the existing friction
    std::optional<Ambiguity> found;
  };
  std::vector<Check> checks;
  for (std::size_t k = 0; k < work.size(); ++k) {
    std::vector<Kept>& kept = work[k]->kept;
    std::sort(kept.begin(), kept.end(), [](const Kept& a, const Kept& b) { return a.fit.explained > b.fit.explained; });
    // Ambiguity 1: a claimed candidate's parameter nearly collinear with an existing friction
    // parameter (the data cannot tell the new effect from re-scaled existing friction).
    for (std::size_t a = 0; a < kept.size(); ++a)
      if (kept[a].fit.claimed && !work[k]->v.base.empty()) checks.push_back({k, a, a, std::nullopt});
    // Ambiguity 2: two claimed candidates with near-equal held-out scores (within 10 % of the
    // better one) or whose joint fit has near-collinear parameters.
    for (std::size_t a = 0; a < kept.size(); ++a) {
      if (!kept[a].fit.claimed) continue;
      for (std::size_t b = a + 1; b < kept.size(); ++b) {
        if (!kept[b].fit.claimed) continue;
        if (kept[b].fit.explained < 0.5 * kept[a].fit.explained) continue;
        checks.push_back({k, a, b, std::nullopt});
      }
    }
  }
  std::vector<std::size_t> order(checks.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  auto check_cost = [&](std::size_t i) {
    const Check& c = checks[i];
    const auto& kept = work[c.joint]->kept;
    const std::size_t cols = work[c.joint]->v.base.size() + u(kept[c.a].def->ncols) + (c.b != c.a ? u(kept[c.b].def->ncols) : 0);
    return (cols + 1) * (cols + 1);
  };
  std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) { return check_cost(x) > check_cost(y); });
  lab::parallel_for(order.size(), [&](std::size_t oi) {
    Check& c = checks[order[oi]];
    const JointWork& w = *work[c.joint];
    const JointView& v = w.v;
    const std::vector<Kept>& kept = w.kept;
    const std::size_t nb = v.base.size();
    if (c.a == c.b) {
      const Kept& k = kept[c.a];
      const auto folds = fold_accumulators(v, k.def->ncols, &k.def->shapes[u(k.shape)].fill, true);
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
    // Joint fit [base | A | B] at their best shapes.
    const CandidateDef& da = *kept[c.a].def;
    const CandidateDef& db = *kept[c.b].def;
    const Shape& sa = da.shapes[u(kept[c.a].shape)];
    const Shape& sb = db.shapes[u(kept[c.b].shape)];
    const int nab = da.ncols + db.ncols;
    std::function<void(std::size_t, double*)> both = [&](std::size_t r, double* o) {
      sa.fill(r, o);
      sb.fill(r, o + da.ncols);
    };
    const auto folds = fold_accumulators(v, nab, &both);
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
  std::vector<JointDiagnosis> out(joints0.size());
  for (std::size_t k = 0; k < work.size(); ++k) {
    JointDiagnosis& d = work[k]->d;
    for (auto& c : checks)
      if (c.joint == k && c.found) d.ambiguous.push_back(std::move(*c.found));
    for (auto& kp : work[k]->kept) d.candidates.push_back(std::move(kp.fit));
    out[k] = std::move(d);
  }
  return out;
}

Json diagnose_json(const log::Log& lg, const std::vector<JointDiagnosis>& ds) {
  Json out;
  out["effort_unit"] = std::string(log::effort_unit(lg.effort_kind));
  out["log"] = lg.file;
  out["rows"] = lg.rows;
  out["claim_threshold_explained"] = kClaimExplained;
  out["noise_floor_factor"] = kNoiseFloorFactor;
  out["folds"] = kFolds;
  Json joints = Json::array();
  for (const auto& d : ds) {
    Json o;
    o["joint"] = d.joint0 + 1;
    o["status"] = d.at_noise_floor ? "at_noise_floor" : "model_incomplete";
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
                       {"params", params}, {"why", c.why}, {"claimed", c.claimed}, {"shape", c.shape}});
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

std::vector<int> parse_joints(const std::string& text, int joints) {
  std::vector<int> out;
  if (text == "all") {
    for (int j = 0; j < joints; ++j) out.push_back(j);
    return out;
  }
  for (double x : parse_number_list("joints", text)) {
    const int j = static_cast<int>(x);
    if (static_cast<double>(j) != x || j < 1 || j > joints)
      throw CliError(kExitInvalid, fmt("joint %g: expected 1..%d", x, joints));
    if (std::find(out.begin(), out.end(), j - 1) == out.end()) out.push_back(j - 1);
  }
  return out;
}

}  // namespace ff::ffmodel

// ---- add --------------------------------------------------------------------------------
namespace ff::ffmodel {

namespace {

double moving_rmse(const log::Log& lg, const Prediction& p, int j) {
  return lab::fit_stats(lg.effort[u(j)], p.predicted[u(j)], p.moving[u(j)]).rmse;
}

// Applies fitted base deltas to joint j's friction (table sets and linear effect params).
void apply_base(model::JointFriction& f, const std::vector<BaseColumn>& base, const double* delta,
                std::vector<model::FrictionSet>& sets_out, std::vector<model::EffectSpec>& effects_out) {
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
  sets_out = t.sets;
  for (std::size_t c = 0; c < base.size(); ++c) {
    const auto& b = base[c];
    if (b.kind != BaseColumn::effect_linear) continue;
    model::Effect e = f.effect(b.effect_index);
    const auto lp = model::linear_part(e.kind);
    e.p[u(lp.index[u(b.k)])] += delta[c];
    std::string err;
    f.add_effect(e, &err);  // replaces the parameters
  }
  effects_out.clear();
  for (int e = 0; e < f.effect_count(); ++e) effects_out.push_back(f.effect(e).to_spec());
}

}  // namespace

AddResult add_effect(const model::Model& m, const log::Log& lg, const std::string& effect,
                     const std::vector<int>& joints0) {
  const model::EffectInfo* info = model::find_effect(effect);
  if (!info) {
    std::string names;
    for (const auto& e : model::effect_catalog())
      if (!e.truth_only) names += (names.empty() ? "" : ", ") + std::string(e.name);
    throw CliError(kExitInvalid, "unknown effect '" + effect + "' (one of: " + names + ")");
  }
  if (info->truth_only) throw CliError(kExitInvalid, "effect '" + effect + "' exists only in plant truth files");
  if (joints0.empty()) throw CliError(kExitInvalid, "no joints given");
  const Prediction p = predict(m, lg);
  AddResult res;
  res.effect = effect;
  res.joints0 = joints0;
  res.fitted = m;
  const int n = m.joints();
  res.new_sets.resize(u(n));
  res.new_effect_params.resize(u(n));
  res.added_spec.resize(u(n));
  for (int j : joints0) res.rmse_before.push_back(moving_rmse(lg, p, j));
  std::vector<double> Y;
  if (info->kind == model::EffectKind::payload) Y = payload_columns(m, lg);
  const auto load = load_columns(m, lg, p, 1);

  std::vector<JointView> views;
  for (int j : joints0) {
    JointView v;
    v.m = &m;
    v.lg = &lg;
    v.p = &p;
    v.j = j;
    v.epn = effort_per_Nm(m, j, lg.effort_kind);
    v.base = base_columns(m.friction(j));
    v.payload_Y = Y.empty() ? nullptr : &Y;
    load_of(v, p, load, 1);
    views.push_back(v);
  }
  std::vector<std::shared_ptr<std::vector<double>>> storage;
  if (info->scope == model::EffectScope::joint) {
    for (auto& v : views) {
      if (m.friction(v.j).has_effect(info->kind))
        throw CliError(kExitInvalid, fmt("joint %d already has effect '%s'", v.j + 1, effect.c_str()));
      std::vector<std::string> skipped;
      const auto defs = candidate_defs(v, &skipped, &storage, info->kind, true, true);
      if (defs.empty())
        throw CliError(kExitInvalid, fmt("effect '%s' cannot be added to joint %d: %s", effect.c_str(), v.j + 1,
                                         skipped.empty() ? "the model already has this term (friction table)"
                                                         : skipped[0].c_str()));
      const CandidateDef& def = defs[0];
      const std::size_t nb = v.base.size();
      const auto lower = lower_bounds(v, def.lower);
      double best = std::numeric_limits<double>::infinity();
      lab::LsResult best_r;
      int best_s = 0;
      for (std::size_t s = 0; s < def.shapes.size(); ++s) {
        const auto acc = merged(fold_accumulators(v, def.ncols, &def.shapes[s].fill), -1);
        if (acc.rows() == 0) throw CliError(kExitInvalid, fmt("joint %d: no moving samples in the log", v.j + 1));
        lab::LsResult r = lab::solve_bounded(acc, lower);
        const double rss = acc.rss(r.params);
        if (rss < best) {
          best = rss;
          best_r = std::move(r);
          best_s = static_cast<int>(s);
        }
      }
      auto params = def.params(def.shapes[u(best_s)], best_r.params.data() + nb);
      model::JointFriction f = res.fitted.friction(v.j);
      apply_base(f, v.base, best_r.params.data(), res.new_sets[u(v.j)], res.new_effect_params[u(v.j)]);
      model::EffectSpec spec;
      spec.effect = effect;
      spec.params = params;
      model::Effect e;
      std::string err;
      if (!model::Effect::from_spec(spec, &e, &err)) {
        // Clamp into the catalogue's ranges (a bound the fit reached).
        for (std::size_t i = 0; i < info->params.size(); ++i) {
          auto it = spec.params.find(std::string(info->params[i].name));
          if (it != spec.params.end())
            it->second = std::clamp(it->second, info->params[i].min, info->params[i].max);
        }
        if (!model::Effect::from_spec(spec, &e, &err)) throw CliError(kExitRuntime, "fitted " + effect + ": " + err);
      }
      if (!f.add_effect(e, &err)) throw CliError(kExitRuntime, err);
      res.fitted.set_friction(v.j, f);
      res.added_spec[u(v.j)] = spec;
      if (views.size() == 1) res.params = spec.params;
      else
        for (const auto& [k, val] : spec.params) res.params["joint" + std::to_string(v.j + 1) + "." + k] = val;
    }
  } else {
    // Arm level (payload): one fit over the stacked rows of every joint, each joint with its
    // own re-fitted friction columns (block diagonal) and the shared payload parameters.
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
      const auto defs = candidate_defs(v, nullptr, &storage, info->kind);
      const auto& fill = defs.at(0).shapes.at(0).fill;
      for (std::size_t r = 0; r < lg.rows; ++r) {
        if (!p.moving[u(v.j)][r]) continue;
        std::fill(x.begin(), x.end(), 0.0);
        fill_base(v, r, bx.data());
        for (std::size_t c = 0; c < v.base.size(); ++c) x[offset[vi] + c] = bx[c];
        fill(r, x.data() + nb_total);
        acc.add_row(x, p.residual[u(v.j)][r], weight[vi]);
      }
    }
    std::vector<double> lower(u(p_all), kNegInf);
    for (std::size_t vi = 0; vi < views.size(); ++vi) {
      const auto bl = base_lower(m.friction(views[vi].j), views[vi].base);
      std::copy(bl.begin(), bl.end(), lower.begin() + static_cast<std::ptrdiff_t>(offset[vi]));
    }
    lower[nb_total] = 0.0;
    const lab::LsResult r = lab::solve_bounded(acc, lower);
    const double mkg = r.params[static_cast<Eigen::Index>(nb_total)];
    Eigen::Vector3d first = r.params.segment<3>(static_cast<Eigen::Index>(nb_total) + 1);
    for (std::size_t vi = 0; vi < views.size(); ++vi) {
      const auto& v = views[vi];
      model::JointFriction f = res.fitted.friction(v.j);
      apply_base(f, v.base, r.params.data() + offset[vi], res.new_sets[u(v.j)], res.new_effect_params[u(v.j)]);
      res.fitted.set_friction(v.j, f);
    }
    model::PayloadDescription pl = m.payload();
    const double m_tot = pl.mass_kg + mkg;
    if (m_tot > 1e-9) pl.com_m = (pl.mass_kg * pl.com_m + first) / m_tot;
    pl.mass_kg = m_tot;
    res.fitted.set_payload(pl);
    res.payload = pl;
    const double inv = mkg > 1e-9 ? 1.0 / mkg : 0.0;
    res.params = {{"mass_kg", mkg}, {"cx_m", first[0] * inv}, {"cy_m", first[1] * inv}, {"cz_m", first[2] * inv}};
  }
  const Prediction after = predict(res.fitted, lg);
  for (int j : joints0) res.rmse_after.push_back(moving_rmse(lg, after, j));
  return res;
}

}  // namespace ff::ffmodel
