#include "tools/ffmodel/lab/rigid_body.hpp"

#include "model/rnea.hpp"

#include "config/splice.hpp"
#include "config/yaml_dom.hpp"
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/config_write.hpp"
#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/lab/convex_fit.hpp"
#include "tools/ffmodel/lab/differentiate.hpp"
#include "tools/ffmodel/lab/least_squares.hpp"
#include "tools/ffmodel/lab/parallel.hpp"
#include "tools/ffmodel/lab/plausibility.hpp"

#include <algorithm>
#include <fstream>
#include <charconv>
#include <cmath>
#include <limits>

namespace ff::ffmodel {
namespace {

using JU = std::size_t;
inline JU u(int i) { return static_cast<JU>(i); }
constexpr int kP = model::kLinkParams;
constexpr std::size_t kRigidMaxRows = 60000;  // rows of the log used by the fit (header; == kDiagnoseMaxRows)
constexpr double kInertiaMinFraction = 0.5;    // inertia j >= -0.5 x the config's smallest M_jj (header)
// The physical fit stops at a duality gap <= this x the equation count: the weighted cost is
// ~ the equation count at the noise floor, so the cost is within 1e-9 of its minimum.
constexpr double kGapPerEquation = 1e-9;

// The config's effective inertia M_jj over the log (at most 1000 rows, evenly spaced, as the
// bounds table's context measures it): per joint {min, mean}.
std::vector<std::pair<double, double>> effective_inertia_range(const model::Model& m, const log::Log& lg) {
  const int n = m.joints();
  std::vector<std::pair<double, double>> r(static_cast<std::size_t>(n), {std::numeric_limits<double>::infinity(), 0.0});
  const std::size_t step = std::max<std::size_t>(1, lg.rows / 1000);
  model::Workspace ws(m);
  model::VecJ q(n);
  std::size_t cnt = 0;
  for (std::size_t row = 0; row < lg.rows; row += step, ++cnt) {
    for (int k = 0; k < n; ++k) q[k] = lg.q_rad[static_cast<std::size_t>(k)][row];
    model::mass_matrix(m, ws, q);
    for (int j = 0; j < n; ++j) {
      auto& e = r[static_cast<std::size_t>(j)];
      e.first = std::min(e.first, ws.M(j, j));
      e.second += ws.M(j, j);
    }
  }
  for (auto& e : r) e.second = cnt ? e.second / static_cast<double>(cnt) : 0.0;
  return r;
}

// Friction columns per joint for a form (after the 10 n link columns).
// Per joint: [form columns (scale: s, fv; coulomb_viscous: fc, fv; keep: none)] [inertia j]
// [offset] (the offset last).
struct JointColumns {
  int form = 0, inertia = -1, offset = -1, count = 0;
};
JointColumns joint_columns(FrictionForm f, bool offsets, bool inertia) {
  JointColumns c;
  c.form = f == FrictionForm::keep ? 0 : 2;
  c.count = c.form;
  if (inertia) c.inertia = c.count++;
  if (offsets) c.offset = c.count++;
  return c;
}

bool amplitude_effect(model::EffectKind k) {
  return k == model::EffectKind::coulomb || k == model::EffectKind::viscous || k == model::EffectKind::velocity_poly ||
         k == model::EffectKind::stribeck;
}

// Amplitude parameters of the scale form (the effect's torque is linear in them, together).
bool is_amplitude_param(const std::string& name) {
  return name == "fc_Nm" || name == "fv_Nm_s_per_rad" || name == "fb_Nm_s2_per_rad2" || name == "ft_Nm_s3_per_rad3" ||
         name == "delta_fs_Nm";
}

double coulomb_level_Nm(const model::JointFriction& f) {
  for (int e = 0; e < f.effect_count(); ++e)
    if (f.effect(e).kind == model::EffectKind::coulomb) return f.effect(e).param("fc_Nm");
  return 0.0;
}
double viscous_level(const model::JointFriction& f) {
  for (int e = 0; e < f.effect_count(); ++e)
    if (f.effect(e).kind == model::EffectKind::viscous) return f.effect(e).param("fv_Nm_s_per_rad");
  return 0.0;
}

// The part of a joint's friction torque that a form re-fits (stateless terms only): scale the
// eq. (9) table and the amplitude effects, coulomb_viscous the coulomb and viscous effects,
// keep nothing. The other effects stay fixed.
double refitted_friction_Nm(const model::JointFriction& f, const model::EffectInput& in, FrictionForm form) {
  if (form == FrictionForm::keep) return 0.0;
  double t = form == FrictionForm::scale ? f.table_torque_Nm(in) : 0.0;
  for (int e = 0; e < f.effect_count(); ++e) {
    const auto k = f.effect(e).kind;
    const bool refit = form == FrictionForm::scale ? amplitude_effect(k)
                                                   : k == model::EffectKind::coulomb || k == model::EffectKind::viscous;
    if (refit) t += model::effect_torque_Nm(f.effect(e), in, 0.0);
  }
  return t;
}

// The joint's friction with the fitted parameters (the same object predict() evaluates).
model::JointFriction fitted_friction(const model::JointFriction& f0, FrictionForm form, const JointFrictionFit& p,
                                     bool current_log) {
  model::JointFriction f = f0;
  std::string err;
  if (form == FrictionForm::scale) {
    model::FrictionTable t = f.table();
    for (auto& s : t.sets) {
      s.fc *= p.scale;
      s.fv *= p.scale;
      s.fb *= p.scale;
      s.ft *= p.scale;
    }
    f.set_table(t);
    bool has_viscous = false;
    for (int e = 0; e < f0.effect_count(); ++e) {
      model::EffectSpec spec = f0.effect(e).to_spec();
      if (!amplitude_effect(f0.effect(e).kind)) continue;
      for (auto& [k, v] : spec.params)
        if (is_amplitude_param(k)) v *= p.scale;
      if (f0.effect(e).kind == model::EffectKind::viscous) {
        spec.params["fv_Nm_s_per_rad"] += p.fv_Nm_s_per_rad;
        has_viscous = true;
      }
      model::Effect ne;
      if (model::Effect::from_spec(spec, &ne, &err)) f.add_effect(ne, &err);
    }
    if (!has_viscous && p.fv_Nm_s_per_rad > 0.0) {
      model::Effect ne;
      if (model::Effect::from_spec({"viscous", {{"fv_Nm_s_per_rad", p.fv_Nm_s_per_rad}}}, &ne, &err)) f.add_effect(ne, &err);
    }
  } else if (form == FrictionForm::coulomb_viscous) {
    model::Effect c, v;
    if (model::Effect::from_spec({"coulomb", {{"fc_Nm", p.fc_Nm}}}, &c, &err)) f.add_effect(c, &err);
    if (model::Effect::from_spec({"viscous", {{"fv_Nm_s_per_rad", p.fv_Nm_s_per_rad}}}, &v, &err)) f.add_effect(v, &err);
  }
  if (p.inertia_kg_m2 != 0.0) {
    double j0 = 0.0;
    for (int e = 0; e < f0.effect_count(); ++e)
      if (f0.effect(e).kind == model::EffectKind::inertia) j0 = f0.effect(e).param("j_kg_m2");
    model::Effect ie;
    if (model::Effect::from_spec({"inertia", {{"j_kg_m2", j0 + p.inertia_kg_m2}}}, &ie, &err)) f.add_effect(ie, &err);
  }
  if (p.offset_Nm != 0.0) {
    model::Effect o;
    if (current_log) {
      const double i0 = f0.current_offset_A() + p.offset_Nm / f0.kt_effective_Nm_per_A();
      if (model::Effect::from_spec({"current_offset", {{"i0_A", i0}}}, &o, &err)) f.add_effect(o, &err);
    } else {
      const double tau0 = f0.torque_offset_Nm() + p.offset_Nm;
      if (model::Effect::from_spec({"torque_offset", {{"tau0_Nm", tau0}}}, &o, &err)) f.add_effect(o, &err);
    }
  }
  return f;
}

// The interval of the fitted offset column (Nm, on top of the config's offset) that keeps the
// joint's offset inside its bound of the bounds table (lab/plausibility.hpp): torque logs
// |tau0| <= kTorqueOffsetMaxPeak x the peak torque, current logs |i0| <= kOffsetMaxRated x the
// rated current.
std::pair<double, double> offset_interval_Nm(const model::Model& m, int j, bool current_log) {
  const auto& f = m.friction(j);
  const auto& jm = m.joint(j);
  const double kt = f.kt_effective_Nm_per_A();
  if (current_log) {
    const double b = lablib::kOffsetMaxRated * jm.rated_current_A;
    return {(-b - f.current_offset_A()) * kt, (b - f.current_offset_A()) * kt};
  }
  const double b = lablib::kTorqueOffsetMaxPeak * jm.kt_joint_Nm_per_A * jm.peak_current_A * (kt / f.kt_Nm_per_A());
  return {-b - f.torque_offset_Nm(), b - f.torque_offset_Nm()};
}

std::string number_text(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, 9);
  return std::string(buf, r.ptr);
}

std::string param_name(int k, int n, FrictionForm form, const JointColumns& jc) {
  if (k < n * kP) return "link" + std::to_string(k / kP + 1) + "." + model::link_param_name(k % kP);
  const int r = k - n * kP, j = r / jc.count, c = r % jc.count;
  const char* nm = c == jc.inertia ? "inertia" : c == jc.offset ? "offset"
                   : form == FrictionForm::scale ? (c == 0 ? "scale" : "fv") : (c == 0 ? "fc" : "fv");
  return "joint" + std::to_string(j + 1) + "." + nm;
}

}  // namespace

bool parse_friction_form(const std::string& text, FrictionForm* out) {
  if (text == "keep") *out = FrictionForm::keep;
  else if (text == "scale") *out = FrictionForm::scale;
  else if (text == "coulomb-viscous") *out = FrictionForm::coulomb_viscous;
  else return false;
  return true;
}

const char* friction_form_name(FrictionForm f) noexcept {
  switch (f) {
    case FrictionForm::keep: return "keep";
    case FrictionForm::scale: return "scale";
    default: return "coulomb-viscous";
  }
}

LinkBox link_box(const model::Model& m, int i, double margin) {
  const Eigen::Vector3d next = i + 1 < m.joints() ? m.joint(i + 1).parent_p : m.last_T_flange().translation();
  LinkBox b;
  b.lo = next.cwiseMin(Eigen::Vector3d::Zero()).array() - margin;
  b.hi = next.cwiseMax(Eigen::Vector3d::Zero()).array() + margin;
  return b;
}

std::string PhysicalCheck::why() const {
  std::string s;
  auto add = [&s](const char* t) { s += (s.empty() ? "" : "; ") + std::string(t); };
  if (!mass_positive) add("mass <= 0");
  if (!inertia_positive_definite) add("inertia about the COM not positive definite");
  if (!triangle_inequalities) add("principal moments break a triangle inequality");
  if (!com_in_box) add("COM outside the link's box");
  return s;
}

PhysicalCheck check_physical(const model::LinkInertia& l, const LinkBox& box) {
  PhysicalCheck c;
  c.mass_positive = l.mass_kg > 0.0 && std::isfinite(l.mass_kg);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(l.inertia_com_kg_m2);
  c.principal_kg_m2 = es.eigenvalues();
  const auto& e = c.principal_kg_m2;
  c.inertia_positive_definite = e.allFinite() && e[0] > 0.0;
  // Each principal moment at most the sum of the other two (e ascending: the largest is the test).
  c.triangle_inequalities = e.allFinite() && e[2] < e[0] + e[1];
  c.com_in_box = box.contains(l.com_m);
  return c;
}

bool log_file_has_ddq(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty() && line[0] != '#') return line.find("ddq1") != std::string::npos;
  return false;
}

log::Log slice_log(const log::Log& lg, std::size_t begin, std::size_t end, bool keep_ddq, const lab::DdqFilter& ddq) {
  log::Log s;
  s.file = lg.file;
  s.joints = lg.joints;
  s.effort_kind = lg.effort_kind;
  s.rows = end - begin;
  auto cut = [&](const std::vector<double>& v) {
    return std::vector<double>(v.begin() + static_cast<std::ptrdiff_t>(begin), v.begin() + static_cast<std::ptrdiff_t>(end));
  };
  auto cut_all = [&](const std::vector<std::vector<double>>& g, std::vector<std::vector<double>>& out) {
    out.clear();
    for (const auto& c : g) out.push_back(cut(c));
  };
  s.t_s = cut(lg.t_s);
  cut_all(lg.q_rad, s.q_rad);
  cut_all(lg.dq_rad_s, s.dq_rad_s);
  cut_all(lg.effort, s.effort);
  cut_all(lg.temp_C, s.temp_C);
  if (keep_ddq) cut_all(lg.ddq_rad_s2, s.ddq_rad_s2);
  else lab::ensure_ddq(s, ddq);
  return s;
}

std::string splice_links(const std::string& text, const std::string& file, const std::vector<model::LinkInertia>& links) {
  auto dom = config::parse_yaml(text, file);
  if (!dom.root) throw CliError(kExitRuntime, file + ": cannot re-parse the config while editing it");
  const config::Node& root = *dom.root;
  std::vector<config::ScalarEdit> edits;
  auto set = [&](const std::string& path, double v) {
    const config::Node* n = config::find_path(root, path);
    if (!n || !n->is_scalar() || n->style != config::ScalarStyle::plain)
      throw CliError(kExitRuntime, file + ": '" + path + "' is missing or not a plain number; cannot write " + number_text(v));
    config::ScalarEdit e = config::number_edit(*n, v);
    e.new_text = number_text(v);
    edits.push_back(e);
  };
  for (std::size_t i = 0; i < links.size(); ++i) {
    const std::string lp = "joints[" + std::to_string(i) + "].link.";
    const auto& l = links[i];
    set(lp + "mass_kg", l.mass_kg);
    for (int k = 0; k < 3; ++k) set(lp + "com_m[" + std::to_string(k) + "]", l.com_m[k]);
    const auto& I = l.inertia_com_kg_m2;
    const std::pair<const char*, double> ii[] = {{"xx", I(0, 0)}, {"yy", I(1, 1)}, {"zz", I(2, 2)},
                                                 {"xy", I(0, 1)}, {"xz", I(0, 2)}, {"yz", I(1, 2)}};
    for (const auto& [k, v] : ii) set(lp + "inertia_kg_m2." + k, v);
  }
  if (!config::edits_valid(text, edits)) throw CliError(kExitRuntime, file + ": overlapping edits");
  return config::splice_scalars(text, edits);
}

RigidBodyFit identify_rigid_body(const model::Model& m, const log::Log& lg, const RigidBodyOptions& o) {
  const int n = m.joints();
  const bool current_log = lg.effort_kind == log::EffortKind::current_A;
  RigidBodyFit fit;
  fit.form = o.friction;
  fit.offsets = o.offsets;
  fit.inertia = o.inertia;
  const JointColumns jc = joint_columns(o.friction, fit.offsets, o.inertia);
  const int nf = jc.count;
  const int p = n * kP + n * nf;
  fit.params = p;
  // The friction forms the config allows. Effects a form does not re-fit stay as they are.
  for (int j = 0; j < n; ++j) {
    const auto& f = m.friction(j);
    for (int e = 0; e < f.effect_count(); ++e) {
      const auto k = f.effect(e).kind;
      // Dahl / LuGre are the joint's Coulomb term (docs/lab-effects.md): no second one on top.
      if (o.friction == FrictionForm::coulomb_viscous && (k == model::EffectKind::hysteresis || k == model::EffectKind::lugre))
        throw CliError(kExitInvalid, "joint " + std::to_string(j + 1) + ": --friction coulomb-viscous would add a Coulomb term to "
                                     "the joint's " + std::string(model::effect_info(k).name) +
                                     ", which is its Coulomb term (use --friction keep or scale)");
    }
    if (o.friction == FrictionForm::coulomb_viscous && !f.table().sets.empty())
      throw CliError(kExitInvalid, "joint " + std::to_string(j + 1) + ": --friction coulomb-viscous does not rewrite an eq. (9) "
                                   "table (use --friction scale or keep)");
  }
  const Prediction pr = predict(m, lg);
  // 1. One streamed QR per joint.
  std::vector<lab::LsAccumulator> acc(u(n), lab::LsAccumulator(p));
  fit.rows_per_joint.assign(u(n), 0);
  {
    const std::size_t blocks = std::max<std::size_t>(1, std::min<std::size_t>(16, lg.rows / 2048));
    // A long log: every stride-th row (at most kRigidMaxRows rows; neighbouring samples carry
    // nearly the same information, and the streamed QR costs p^2 per joint-row).
    const std::size_t stride = std::max<std::size_t>(1, (lg.rows + kRigidMaxRows - 1) / kRigidMaxRows);
    std::vector<std::vector<lab::LsAccumulator>> part(blocks, acc);
    lab::parallel_for(blocks, [&](std::size_t b) {
      model::Workspace ws(m);
      model::VecJ q(n), dq(n), ddq(n);
      model::InertialRegressor Y;
      std::vector<double> x(u(p));
      for (std::size_t r = lab::block_begin(lg.rows, blocks, b); r < lab::block_begin(lg.rows, blocks, b + 1); ++r) {
        if (r % stride != 0) continue;
        bool any = false;
        for (int j = 0; j < n; ++j) any |= pr.moving[u(j)][r] != 0;
        if (!any) continue;
        for (int j = 0; j < n; ++j) {
          q[j] = lg.q_rad[u(j)][r];
          dq[j] = lg.dq_rad_s[u(j)][r];
          ddq[j] = lg.ddq_rad_s2[u(j)][r];
        }
        model::inertial_regressor(m, ws, q, dq, ddq, Y);
        for (int j = 0; j < n; ++j) {
          if (!pr.moving[u(j)][r]) continue;
          const auto& f = m.friction(j);
          model::EffectInput in;
          in.q_rad = q[j];
          in.dq_rad_s = dq[j];
          in.ddq_rad_s2 = ddq[j];
          in.temp_C = pr.temp_C[u(j)][r];
          // The part of the friction the form re-fits; the rest stays fixed (in y).
          const double refit = refitted_friction_Nm(f, in, o.friction);
          const double fixed = pr.friction_Nm[u(j)][r] - refit;
          double y = lg.effort[u(j)][r];
          // The torque the motor delivers (inverse of current_from_torque_A / measured_torque_Nm).
          y = current_log ? (y - f.current_offset_A()) * f.kt_effective_Nm_per_A() : y - f.torque_offset_Nm();
          y -= m.joint(j).armature_kg_m2 * ddq[j];  // known, configured (model/inertial_regressor.hpp)
          std::fill(x.begin(), x.end(), 0.0);
          for (int k = 0; k < n * kP; ++k) x[u(k)] = Y(j, k);
          double* fx = &x[u(n * kP + j * nf)];
          const double v = lg.dq_rad_s[u(j)][r];
          y -= fixed;
          if (o.friction == FrictionForm::scale) {
            fx[0] = refit;
            fx[1] = v;
          } else if (o.friction == FrictionForm::coulomb_viscous) {
            fx[0] = model::sign_of(v);
            fx[1] = v;
          }
          if (jc.inertia >= 0) fx[jc.inertia] = ddq[j];
          if (fit.offsets) fx[nf - 1] = 1.0;
          part[b][u(j)].add_row(x, y);
        }
      }
    });
    for (const auto& pb : part)
      for (int j = 0; j < n; ++j) acc[u(j)].merge(pb[u(j)]);
  }
  for (int j = 0; j < n; ++j) {
    fit.rows_per_joint[u(j)] = acc[u(j)].rows();
    fit.equations += acc[u(j)].rows();
  }
  if (fit.equations < static_cast<std::size_t>(3 * p))
    throw CliError(kExitInvalid, lg.file + ": " + std::to_string(fit.equations) + " moving joint-rows for " + std::to_string(p) +
                                     " parameters: too few to identify the rigid body (move every joint)");
  const std::vector<std::pair<double, double>> inertia_range =
      jc.inertia >= 0 ? effective_inertia_range(m, lg) : std::vector<std::pair<double, double>>();
  std::vector<double> inertia_mean(u(n), 0.0);
  for (std::size_t j = 0; j < inertia_range.size(); ++j) inertia_mean[j] = inertia_range[j].second;
  // The prior beta0 and its scales.
  Eigen::VectorXd beta0 = Eigen::VectorXd::Zero(p), scale = Eigen::VectorXd::Ones(p);
  fit.boxes.resize(u(n));
  for (int i = 0; i < n; ++i) {
    fit.boxes[u(i)] = link_box(m, i, o.com_margin_m);
    beta0.segment<kP>(i * kP) = model::link_params(m.link(i));
    const double mref = std::max(m.link(i).mass_kg, 0.1);
    const double L = std::max(0.5 * (fit.boxes[u(i)].hi - fit.boxes[u(i)].lo).norm(), 0.05);
    scale[i * kP] = mref;
    for (int k = 1; k < 4; ++k) scale[i * kP + k] = mref * L;
    for (int k = 4; k < kP; ++k) scale[i * kP + k] = mref * L * L;
  }
  for (int j = 0; j < n; ++j) {
    const int c = n * kP + j * nf;
    if (o.friction == FrictionForm::scale) {
      beta0[c] = 1.0;
      scale[c] = 1.0;
      beta0[c + 1] = 0.0;
      scale[c + 1] = 0.1;
    } else if (o.friction == FrictionForm::coulomb_viscous) {
      beta0[c] = coulomb_level_Nm(m.friction(j));
      scale[c] = std::max(beta0[c], 0.1);
      beta0[c + 1] = viscous_level(m.friction(j));
      scale[c + 1] = 0.1;
    }
    if (jc.inertia >= 0) scale[c + jc.inertia] = std::max(inertia_mean[u(j)], 1e-4);
    if (fit.offsets) scale[c + nf - 1] = 1.0;
  }
  auto per_joint_rmse = [&](const Eigen::VectorXd& beta) {
    std::vector<double> r(u(n), 0.0);
    for (int j = 0; j < n; ++j)
      if (acc[u(j)].rows() > 0) r[u(j)] = std::sqrt(acc[u(j)].rss(beta) / static_cast<double>(acc[u(j)].rows()));
    return r;
  };
  fit.rmse_fit_before_Nm = per_joint_rmse(beta0);
  // Weights: 1/sigma_j^2 from an unweighted minimum-norm fit.
  {
    lab::LsAccumulator all(p);
    for (const auto& a : acc) all.merge(a);
    const lab::LsResult r0 = lab::solve(all);
    const std::vector<double> s = per_joint_rmse(r0.params);
    fit.weight.assign(u(n), 0.0);
    for (int j = 0; j < n; ++j) fit.weight[u(j)] = acc[u(j)].rows() > 0 ? std::pow(std::max(s[u(j)], 1e-6), -o.weight_exponent) : 0.0;
  }
  // The weighted factor: stack sqrt(w_j) [R_j z_j; 0 rho_j] and re-triangularise.
  Eigen::MatrixXd Rw(p, p);
  Eigen::VectorXd zw(p);
  double rho2 = 0.0;
  {
    Eigen::MatrixXd stack(n * (p + 1), p + 1);
    stack.setZero();
    for (int j = 0; j < n; ++j) {
      const double sw = std::sqrt(fit.weight[u(j)]);
      stack.block(j * (p + 1), 0, p, p) = sw * acc[u(j)].r_factor();
      stack.block(j * (p + 1), p, p, 1) = sw * acc[u(j)].qty();
      stack(j * (p + 1) + p, p) = sw * std::sqrt(std::max(acc[u(j)].rss_floor(), 0.0));
    }
    const Eigen::HouseholderQR<Eigen::MatrixXd> qr(stack);
    const Eigen::MatrixXd T = qr.matrixQR().topRows(p + 1).triangularView<Eigen::Upper>();
    Rw = T.topLeftCorner(p, p);
    zw = T.topRightCorner(p, 1);
    rho2 = T(p, p) * T(p, p);
  }
  // 2. Base parameters: pivoted QR of the column-scaled factor.
  Eigen::VectorXd colnorm = Rw.colwise().norm().transpose();
  Eigen::VectorXd D(p);
  for (int k = 0; k < p; ++k) D[k] = colnorm[k] > 0.0 ? 1.0 / colnorm[k] : 1.0;
  const Eigen::MatrixXd Rs = Rw * D.asDiagonal();
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> cq(Rs.rows(), Rs.cols());
  cq.setThreshold(o.rank_tol);
  cq.compute(Rs);
  const int rank = static_cast<int>(cq.rank());
  fit.rank = rank;
  const auto perm = cq.colsPermutation().indices();
  std::vector<int> indep(perm.data(), perm.data() + rank), dep(perm.data() + rank, perm.data() + p);
  fit.parameters.resize(u(p));
  for (int k = 0; k < p; ++k) fit.parameters[u(k)].name = param_name(k, n, o.friction, jc);
  Eigen::VectorXd beta_ls = beta0;
  {
    const Eigen::MatrixXd Rqr = cq.matrixQR().topRows(rank).triangularView<Eigen::Upper>();
    const Eigen::MatrixXd R11 = Rqr.leftCols(rank), R12 = Rqr.rightCols(p - rank);
    const Eigen::MatrixXd K = R11.triangularView<Eigen::Upper>().solve(R12);  // Xs_dep = Xs_ind K
    for (int d = 0; d < p - rank; ++d) {
      ParameterInfo& pi = fit.parameters[u(dep[u(d)])];
      pi.identifiable = false;
      const int dc = dep[u(d)];
      if (colnorm[dc] == 0.0) continue;  // no effect on any joint
      std::vector<std::pair<double, int>> terms;
      for (int i = 0; i < rank; ++i) {
        const double c = D[indep[u(i)]] * K(i, d) / D[dc];
        if (std::abs(K(i, d)) > 1e-6) terms.emplace_back(c, indep[u(i)]);
      }
      std::sort(terms.begin(), terms.end(), [](auto& a, auto& b) { return std::abs(a.first) > std::abs(b.first); });
      std::string s;
      for (std::size_t t = 0; t < std::min<std::size_t>(terms.size(), 4); ++t)
        s += fmt("%s%+.4g %s", t ? " " : "", terms[t].first, fit.parameters[u(terms[t].second)].name.c_str());
      if (terms.size() > 4) s += fmt(" (+%zu more)", terms.size() - 4);
      pi.combination = s.empty() ? "" : "acts as " + s;
    }
    // Unconstrained base LS: dependent parameters held at the prior, the independent ones solved.
    Eigen::MatrixXd A(p, rank);
    for (int i = 0; i < rank; ++i) A.col(i) = Rw.col(indep[u(i)]);
    Eigen::VectorXd rhs = zw;
    for (int d : dep) rhs -= Rw.col(d) * beta0[d];
    const Eigen::VectorXd bi = A.colPivHouseholderQr().solve(rhs);
    for (int i = 0; i < rank; ++i) beta_ls[indep[u(i)]] = bi[i];
    fit.base_map = Eigen::MatrixXd::Zero(rank, p);
    for (int i = 0; i < rank; ++i) {
      fit.base_map(i, indep[u(i)]) = 1.0;
      for (int d = 0; d < p - rank; ++d) fit.base_map(i, dep[u(d)]) = D[indep[u(i)]] * K(i, d) / D[dep[u(d)]];
    }
    fit.base_ls = fit.base_map * beta_ls;
    const double dof = std::max(1.0, static_cast<double>(fit.equations) - rank);
    const double s2 = ((Rw * beta_ls - zw).squaredNorm() + rho2) / dof;
    const Eigen::MatrixXd Rinv = R11.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd::Identity(rank, rank));
    fit.base_std_error.resize(rank);
    for (int i = 0; i < rank; ++i) fit.base_std_error[i] = D[indep[u(i)]] * std::sqrt(s2 * Rinv.row(i).squaredNorm());
  }
  fit.rmse_fit_ls_Nm = per_joint_rmse(beta_ls);
  for (int i = 0; i < n; ++i) {
    fit.links_ls.push_back(model::link_inertia(beta_ls.segment<kP>(i * kP)));
    fit.checks_ls.push_back(check_physical(fit.links_ls.back(), fit.boxes[u(i)]));
  }
  // 3. Physical fit: the convex problem of lab/convex_fit.hpp in beta itself (Wensing, Kim &
  //    Slotine 2017): per link the pseudo-inertia LMIs with the thickness floor r_min
  //    (min_thickness_m) and the COM box as lo m <= m c <= hi m; friction amplitudes >= 0;
  //    offsets and inertia terms inside their intervals. The cost is the weighted data term
  //    plus the prior: only the base parameters (the identifiable subspace) are fixed by the
  //    data; the prior lambda |(beta - beta0) ./ scale|^2 (lambda = prior_weight x sum_j n_j,
  //    small beside the weighted data term ~ sum_j n_j) fixes the directions the log does not
  //    see at the config's values, and makes the problem strictly convex: one optimum, whatever
  //    the start. Stopped at a duality gap <= kGapPerEquation x the equation count.
  double nsum = 0.0;
  for (int j = 0; j < n; ++j) nsum += static_cast<double>(acc[u(j)].rows());
  ConvexProblem cp;
  cp.R = Rw;
  cp.z = zw;
  cp.rho2 = rho2;
  cp.lambda = o.prior_weight * nsum;
  cp.x0 = beta0;
  cp.scale = scale;
  for (int i = 0; i < n; ++i) {
    ConvexLink l;
    l.first = i * kP;
    l.min_thickness_m = o.min_thickness_m;
    l.com_box = true;
    l.com_lo_m = fit.boxes[u(i)].lo;
    l.com_hi_m = fit.boxes[u(i)].hi;
    cp.links.push_back(l);
  }
  // Bounds of the friction columns: amplitudes (scale s, fv; fc, fv) >= 0, offsets inside the
  // bounds table's interval (offset_interval_Nm), inertia terms in [lo, hi] (header).
  for (int j = 0; j < n; ++j) {
    const int c = n * kP + j * nf;
    if (o.friction != FrictionForm::keep) {
      cp.bounds.push_back({c, 0.0, std::numeric_limits<double>::infinity()});
      cp.bounds.push_back({c + 1, 0.0, std::numeric_limits<double>::infinity()});
    }
    if (fit.offsets) {
      const auto [lo, hi] = offset_interval_Nm(m, j, current_log);
      cp.bounds.push_back({c + nf - 1, lo, hi});
    }
    if (jc.inertia >= 0)
      cp.bounds.push_back({c + jc.inertia, -kInertiaMinFraction * inertia_range[u(j)].first,
                           lablib::kInertiaMaxFactor * inertia_range[u(j)].second});
  }
  ConvexOptions co;
  co.gap_tol = kGapPerEquation * static_cast<double>(fit.equations);
  co.max_newton = o.max_iterations;
  fit.cost_start = convex_cost(cp, beta0);
  ConvexResult cr = solve_convex(cp, feasible_start(cp, beta0), co);
  fit.iterations = cr.newton_steps;
  Eigen::VectorXd beta = cr.x;
  // The links as the dynamics use them (payload merged) less the payload.
  auto link_of_beta = [&](const Eigen::VectorXd& b, int i) {
    model::LinkParams pi = b.segment<kP>(i * kP);
    if (i == n - 1) pi -= model::link_params(m.link(i)) - model::link_params(m.link_without_payload(i));
    return model::link_inertia(pi);
  };
  // The inertia bound holds for the config's M_jj; the fitted links' M_jj can be smaller: where
  // j < -kInertiaMinFraction x their smallest M_jj, the lower bound moves there and the fit runs
  // again from its result (at most 3 times).
  for (int pass = 0; jc.inertia >= 0 && pass < 3; ++pass) {
    model::Model mf = m;
    for (int i = 0; i < n; ++i) mf.set_link(i, link_of_beta(beta, i));
    const auto r = effective_inertia_range(mf, lg);
    bool tightened = false;
    for (auto& bd : cp.bounds) {
      const int rel = bd.index - n * kP;
      if (rel < 0 || rel % nf != jc.inertia) continue;
      const double lo = -kInertiaMinFraction * r[u(rel / nf)].first;
      if (beta[bd.index] >= lo) continue;
      bd.lo = lo;
      tightened = true;
    }
    if (!tightened) break;
    cr = solve_convex(cp, feasible_start(cp, beta), co);
    fit.iterations += cr.newton_steps;
    beta = cr.x;
  }
  fit.cost_end = cr.cost;
  fit.converged = cr.converged;
  fit.duality_gap = cr.gap;
  fit.rmse_fit_after_Nm = per_joint_rmse(beta);
  fit.fitted = m;
  for (int i = 0; i < n; ++i) {
    model::LinkInertia l = link_of_beta(beta, i);
    fit.links.push_back(l);
    fit.checks.push_back(check_physical(l, fit.boxes[u(i)]));
    fit.fitted.set_link(i, l);
  }
  fit.friction.resize(u(n));
  for (int j = 0; j < n; ++j) {
    const int c = n * kP + j * nf;
    JointFrictionFit& f = fit.friction[u(j)];
    if (o.friction == FrictionForm::scale) {
      f.scale = beta[c];
      f.fv_Nm_s_per_rad = beta[c + 1];
    } else if (o.friction == FrictionForm::coulomb_viscous) {
      f.fc_Nm = beta[c];
      f.fv_Nm_s_per_rad = beta[c + 1];
    }
    if (fit.offsets) f.offset_Nm = beta[c + nf - 1];
    if (jc.inertia >= 0) f.inertia_kg_m2 = beta[c + jc.inertia];
    fit.fitted.set_friction(j, fitted_friction(m.friction(j), o.friction, f, current_log));
  }
  // The bounds table's inertia bound on the fitted model: M_jj (fitted links) + j > 0 over the log.
  if (jc.inertia >= 0) {
    const auto r = effective_inertia_range(fit.fitted, lg);
    for (int j = 0; j < n; ++j) {
      double jt = 0.0;
      const auto& f = fit.fitted.friction(j);
      for (int e = 0; e < f.effect_count(); ++e)
        if (f.effect(e).kind == model::EffectKind::inertia) jt = f.effect(e).param("j_kg_m2");
      fit.inertia_min_kg_m2.push_back(r[u(j)].first + jt);
    }
  }
  return fit;
}

std::string write_rigid_body(const std::string& text_in, const std::string& file, const model::Model& m,
                             const RigidBodyFit& fit) {
  std::string text = splice_links(text_in, file, fit.links);
  const int n = m.joints();
  // Friction: numbers of existing entries in place, then new effects one pass each (one
  // added effect per joint and pass).
  std::vector<std::vector<model::EffectSpec>> to_add(u(n));
  ConfigEdit edit;
  edit.joints.resize(u(n));
  for (int j = 0; j < n; ++j) {
    const auto& f0 = m.friction(j);
    const auto& ff = fit.fitted.friction(j);
    JointEdit je;
    bool any = false;
    if (fit.form == FrictionForm::scale && !f0.table().sets.empty()) {
      je.sets = ff.table().sets;
      any = true;
    }
    if (fit.form != FrictionForm::keep || fit.offsets || fit.inertia) {
      for (int e = 0; e < ff.effect_count(); ++e) {
        const model::Effect& ef = ff.effect(e);
        if (fit.form == FrictionForm::keep && ef.kind != model::EffectKind::current_offset &&
            ef.kind != model::EffectKind::torque_offset && ef.kind != model::EffectKind::inertia)
          continue;
        if (f0.has_effect(ef.kind)) {
          // Only the parameters that changed (the coulomb form's smoothing goes to 0 in coulomb-viscous).
          model::EffectSpec spec = ef.to_spec();
          je.effect_params.push_back(spec);
          any = true;
        } else {
          to_add[u(j)].push_back(ef.to_spec());
        }
      }
    }
    if (any) edit.joints[u(j)] = je;
  }
  text = apply_config_edit(text, file, edit);
  for (std::size_t pass = 0;; ++pass) {
    ConfigEdit add;
    add.joints.resize(u(n));
    bool any = false;
    for (int j = 0; j < n; ++j)
      if (pass < to_add[u(j)].size()) {
        JointEdit je;
        je.add_effect = to_add[u(j)][pass];
        add.joints[u(j)] = je;
        any = true;
      }
    if (!any) break;
    text = apply_config_edit(text, file, add);
  }
  return text;
}

}  // namespace ff::ffmodel
