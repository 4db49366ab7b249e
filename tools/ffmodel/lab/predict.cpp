#include "tools/ffmodel/lab/predict.hpp"

#include "log/populate.hpp"
#include "model/rnea.hpp"
#include "tools/ffmodel/lab/differentiate.hpp"
#include "tools/ffmodel/lab/parallel.hpp"
#include "tools/ffmodel/lab/stats.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <limits>
#include <span>

namespace ff::ffmodel::lablib {

namespace {
using JU = std::size_t;
inline JU u(int i) { return static_cast<JU>(i); }

// Lines before the first data row of a log file (meta lines and the header), or 0 if unknown.
std::size_t header_lines(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#') continue;
    return n;  // the header
  }
  return 0;
}

struct Range {
  const char* what;
  const char* unit;
  double lo, hi;
};

void check_column(const log::Log& lg, const std::vector<double>& v, const std::string& column, const Range& r) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    const double x = v[i];
    if (std::isfinite(x) && x >= r.lo && x <= r.hi) continue;
    char buf[160];
    std::snprintf(buf, sizeof buf, ": column %s = %.6g is outside the physical range [%g, %g] %s of a %s", column.c_str(),
                  x, r.lo, r.hi, r.unit, r.what);
    invalid_input(row_place(lg, i) + buf + " (a broken sample: fix or drop the row; --skip-bad-rows does not "
                                           "check ranges)");
  }
}

std::string fmt_joint(int j) { return ": joint " + std::to_string(j + 1); }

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

// Drops the hand rows (predict.hpp "ModeExclusion").
ModeExclusion exclude_hand_rows(log::Log& lg, const std::string& path, bool include_teach) {
  ModeExclusion ex;
  ex.has_mode = lg.has_mode();
  ex.rows_read = ex.rows_kept = lg.rows;
  ex.include_teach = include_teach;
  if (ex.has_mode && !include_teach) {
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
      invalid_input(path + ": every row is in mode " + kHandModes[0] +
                    " (a hand acts, its torque is not the model's): nothing to score; --include-teach scores them anyway");
    if (ex.rows_kept != lg.rows) {
      keep_rows(lg, keep, ex.rows_kept);
      lg.meta.erase(kFirstDataLineKey);  // row numbers no longer match the file's lines
    }
  }
  lg.mode.clear();
  lg.mode.shrink_to_fit();
  return ex;
}

}  // namespace

double rest_threshold_rad_s(const model::Model& m, int joint) {
  return std::max(kRestMinRadS, kRestSpeedFraction * m.joint(joint).speed_max_rad_s);
}

double rest_threshold_rad_s(const model::Model& m, const log::Log& lg, int joint) {
  if (!lg.meta.count(kRestThresholdMetaKey)) return rest_threshold_rad_s(m, joint);
  const double v = lg.meta_number(kRestThresholdMetaKey);
  if (!(v > 0.0) || !std::isfinite(v))
    invalid_input(std::string("log meta '") + kRestThresholdMetaKey + "' must be a speed > 0 in rad/s, got '" +
                  lg.meta.at(kRestThresholdMetaKey) + "'");
  return v;
}

double effort_per_Nm(const model::Model& m, int joint, log::EffortKind kind) {
  return kind == log::EffortKind::current_A ? 1.0 / m.friction(joint).kt_effective_Nm_per_A() : 1.0;
}

std::string row_place(const log::Log& lg, std::size_t r) {
  const auto it = lg.meta.find(kFirstDataLineKey);
  if (lg.skipped_rows == 0 && it != lg.meta.end())
    return lg.file + ":" + std::to_string(std::stoull(it->second) + r);
  return lg.file + ": data row " + std::to_string(r + 1) +
         (r < lg.t_s.size() ? " (t = " + std::to_string(lg.t_s[r]) + " s)" : std::string());
}

std::string mode_exclusion_text(const ModeExclusion& e) {
  char buf[256];
  if (!e.has_mode) {
    std::snprintf(buf, sizeof buf, "mode: the log has no mode column: all %zu rows scored (a hand or contact is not excluded)",
                  e.rows_read);
    return buf;
  }
  std::string dropped;
  for (const auto& [mode, rows] : e.excluded) dropped += (dropped.empty() ? "" : ", ") + mode + " " + std::to_string(rows);
  if (dropped.empty()) {
    std::snprintf(buf, sizeof buf, "mode: all %zu rows scored (no %s rows%s)", e.rows_read, kHandModes[0],
                  e.include_teach ? ", --include-teach" : "");
    return buf;
  }
  std::snprintf(buf, sizeof buf, "mode: %zu of %zu rows excluded (%s: a hand acts; --include-teach scores them), %zu scored",
                e.rows_read - e.rows_kept, e.rows_read, dropped.c_str(), e.rows_kept);
  return buf;
}

Result<log::Log> read_log(const std::string& path, const model::Model& m, const LogLoadOptions& options,
                          ModeExclusion* excluded) {
  return guarded([&]() -> log::Log {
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
      invalid_input(e.what());
    }
    if (lg.joints != m.joints())
      invalid_input(path + ":1:1: the log has " + std::to_string(lg.joints) + " joints, the config (" + m.name() +
                    ") has " + std::to_string(m.joints()));
    if (options.diff_window < 1) invalid_input("--diff-window must be >= 1");
    if (const std::size_t h = header_lines(path); h > 0) lg.meta[kFirstDataLineKey] = std::to_string(h + 1);
    // Physical ranges (predict.hpp): one sample of 1e305 would otherwise dominate every fit.
    const bool current = lg.effort_kind == log::EffortKind::current_A;
    for (int j = 0; j < lg.joints; ++j) {
      const std::string n = std::to_string(j + 1);
      check_column(lg, lg.q_rad[u(j)], "q" + n + "_rad", {"joint angle", "rad", -kMaxAbsQRad, kMaxAbsQRad});
      check_column(lg, lg.dq_rad_s[u(j)], "dq" + n + "_rad_s", {"joint speed", "rad/s", -kMaxAbsDqRadS, kMaxAbsDqRadS});
      check_column(lg, lg.effort[u(j)], current ? "i" + n + "_A" : "tau" + n + "_Nm",
                   {current ? "motor current" : "joint torque", current ? "A" : "Nm", -kMaxAbsEffort, kMaxAbsEffort});
      if (lg.has_ddq())
        check_column(lg, lg.ddq_rad_s2[u(j)], "ddq" + n + "_rad_s2",
                     {"joint acceleration", "rad/s^2", -kMaxAbsDdqRadS2, kMaxAbsDdqRadS2});
      if (lg.has_temp())
        check_column(lg, lg.temp_C[u(j)], "temp" + n + "_C", {"joint temperature", "C", kMinTempC, kMaxTempC});
    }
    if (options.derive_ddq) lab::ensure_ddq(lg, options.ddq_filter());
    const ModeExclusion ex = exclude_hand_rows(lg, path, options.include_teach);
    if (excluded) *excluded = ex;
    return lg;
  });
}

namespace {
// Friction and the prediction of joint ju (step 2 of predict; tau_rb_Nm and load_Nm filled).
void friction_pass(const model::Model& m, const log::Log& lg, Prediction& p, std::size_t ju, bool need_load) {
  const std::size_t rows = lg.rows;
  const int j = static_cast<int>(ju);
  const auto& f = m.friction(j);
  auto& fr = p.friction_Nm[ju] = log::populated_vector<double>(rows);
  auto& ta = p.table_A_Nm[ju] = log::populated_vector<double>(rows);
  const bool table_A = f.table().effort_unit == model::EffortUnit::current_A;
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
    ta[r] = table_A ? f.table_torque_Nm(in) : 0.0;
    tc[r] = in.temp_C;
    const double pred = lg.effort_kind == log::EffortKind::current_A ? f.current_from_torque_A(tau_rb[r] + tf)
                                                                       : f.measured_torque_Nm(tau_rb[r] + tf);
    pr[r] = pred;
    rs[r] = lg.effort[ju][r] - pred;
    const bool mv = std::abs(in.dq_rad_s) >= thr;
    mvv[r] = mv ? 1 : 0;
    if (!mv) ++excluded;
  }
  p.excluded_at_rest[ju] = excluded;
}

// Joints moving only in short bursts treated as at rest, the hold mask, the non-finite check.
void finish_prediction(const log::Log& lg, Prediction& p, bool hold) {
  const int n = p.joints;
  const std::size_t rows = lg.rows;
  // A joint that moves only in a few short bursts (a held joint slipping) gives no usable
  // friction data: below kMinMovingSamples (or 2 % of the rows) it is treated as at rest.
  const std::size_t min_moving = std::max<std::size_t>(kMinMovingSamples, lg.rows / 50);
  for (int j = 0; j < n; ++j) {
    if (lg.rows - p.excluded_at_rest[u(j)] >= min_moving) continue;
    std::fill(p.moving[u(j)].begin(), p.moving[u(j)].end(), std::uint8_t{0});
    p.excluded_at_rest[u(j)] = lg.rows;
  }
  if (hold) p.hold = lab::hold_mask(lg);
  // Non-finite results (a config or log value the dynamics cannot carry): the first such row.
  for (int j = 0; j < n; ++j)
    for (std::size_t r = 0; r < rows; ++r)
      if (!std::isfinite(p.residual[u(j)][r]))
        invalid_input(row_place(lg, r) + fmt_joint(j) + ": the prediction is not finite (rigid body " +
                      std::to_string(p.tau_rb_Nm[u(j)][r]) + " Nm, friction " + std::to_string(p.friction_Nm[u(j)][r]) +
                      " Nm): a value of the log or the config is out of range");
}

}  // namespace

Result<Prediction> predict(const model::Model& m, const log::Log& lg) {
  return guarded([&]() -> Prediction {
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
  for (auto* g : {&p.friction_Nm, &p.table_A_Nm, &p.predicted, &p.residual, &p.temp_C}) g->resize(u(n));
  p.moving.resize(u(n));
  p.rest_threshold_rad_s.resize(u(n));
  p.excluded_at_rest.assign(u(n), 0);
  for (int j = 0; j < n; ++j) p.rest_threshold_rad_s[u(j)] = rest_threshold_rad_s(m, lg, j);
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
  lab::parallel_for(u(n), [&](std::size_t ju) { friction_pass(m, lg, p, ju, need_load); });
  finish_prediction(lg, p, true);
  return p;
  });
}

Result<bool> update_prediction_friction(const model::Model& m, const log::Log& lg, Prediction& p,
                                       const std::vector<int>& joints0) {
  bool need_load = false;
  for (int j = 0; j < m.joints(); ++j) need_load |= m.friction(j).has_effect(model::EffectKind::load_friction);
  if (p.rows != lg.rows || p.joints != m.joints()) return LabError{LabError::Kind::runtime, "internal: prediction of another log"};
  if (need_load && p.load_Nm.empty()) {
    Result<Prediction> full = predict(m, lg);
    if (!full.ok()) return full.error();
    p = std::move(full).value();
    return true;
  }
  return guarded([&]() -> bool {
    lab::parallel_for(joints0.size(), [&](std::size_t k) { friction_pass(m, lg, p, u(joints0[k]), need_load); });
    finish_prediction(lg, p, false);
    return true;
  });
}

Result<std::vector<double>> predict_joint_effort(const model::Model& m, const log::Log& lg, const Prediction& base, int j) {
  const bool need_load = m.friction(j).has_effect(model::EffectKind::load_friction);
  if (need_load && base.load_Nm.empty()) {
    Result<Prediction> full = predict(m, lg);
    if (!full.ok()) return full.error();
    return std::move(full).value().predicted[u(j)];
  }
  return guarded([&]() -> std::vector<double> {
    // A prediction holding joint j only: its rigid-body torque (and load) from base.
    Prediction p;
    p.joints = base.joints;
    p.rows = base.rows;
    p.kind = base.kind;
    const auto n = u(base.joints);
    for (auto* g : {&p.tau_rb_Nm, &p.friction_Nm, &p.table_A_Nm, &p.predicted, &p.residual, &p.temp_C}) g->resize(n);
    if (need_load) {
      p.load_Nm.resize(n);
      p.load_Nm[u(j)] = base.load_Nm[u(j)];
    }
    p.moving.resize(n);
    p.rest_threshold_rad_s = base.rest_threshold_rad_s;
    p.excluded_at_rest = base.excluded_at_rest;
    p.tau_rb_Nm[u(j)] = base.tau_rb_Nm[u(j)];
    friction_pass(m, lg, p, u(j), need_load);
    for (std::size_t r = 0; r < lg.rows; ++r)
      if (!std::isfinite(p.residual[u(j)][r]))
        invalid_input(row_place(lg, r) + fmt_joint(j) + ": the prediction is not finite (rigid body " +
                      std::to_string(p.tau_rb_Nm[u(j)][r]) + " Nm, friction " + std::to_string(p.friction_Nm[u(j)][r]) +
                      " Nm): a value of the log or the config is out of range");
    return std::move(p.predicted[u(j)]);
  });
}
}  // namespace ff::ffmodel::lablib
