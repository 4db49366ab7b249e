// ffmodel identify --config C --log L --out C2: paper 000 II.D friction identification, and
// with --payload-log the Kt calibration from static holds (kt_calibration.hpp, thesis 001 eq. 6.4).
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"
#include "tools/ffmodel/config_write.hpp"
#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/kt_calibration.hpp"
#include "tools/ffmodel/lab/differentiate.hpp"
#include "tools/ffmodel/lab/plausibility.hpp"
#include "tools/ffmodel/lab/rigid_body.hpp"
#include "tools/ffmodel/output.hpp"

#include <cmath>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numeric>
#include <limits>
#include <stdexcept>

namespace ff::ffmodel {

namespace {
constexpr const char* kHelp =
    "usage: ffmodel identify --config C --log L --out C2 [--in-place] [--history DIR] [--bin-width-K W]\n"
    "                        [--min-samples N] [--diff-window N] [--ddq-filter auto|off|HZ] [--skip-bad-rows]\n"
    "                        [--json]\n"
    "Paper 000 II.D rapid friction identification. Per joint, the friction effort is measured minus the\n"
    "rigid-body prediction (RNEA with the log's q, dq, ddq; other friction effects of the config kept),\n"
    "in the friction table's units (A over deg/s for the shipped robot); eq. (9)\n"
    "    T_f = sign(v) (fc + fv |v| + fb v^2 + ft |v|^3)\n"
    "is fitted by least squares on the moving samples (rest excluded, see compare), one set per\n"
    "temperature bin (Fig. 6 table look-up): bins W kelvin wide (--bin-width-K, default 5) of the log's\n"
    "temp{j}_C, each with at least N moving samples (--min-samples, default 2000); without temperature\n"
    "columns one set at the joint's configured fixed temperature. A bin is used only when its moving\n"
    "samples reach 70 % of the log's top speed in both directions. fc and fv are kept >= 0 (schema).\n"
    "Reported alongside: the thesis 001 eq. (6.5) bounded fit tau_f = fc sign(v) + fv v + J ddq (all >= 0,\n"
    "Nm). Writes C2 with the new sets spliced into C (structure and comments kept) and records a revision\n"
    "(rmse per joint before/after, command, time) in --history DIR (default: C2's directory,\n"
    "ffmodel-history/).\n"
    "\n"
    "Kt calibration from static holds with a known payload (thesis 001 eq. 6.4, the payload's weight in place\n"
    "of the F/T sensor):\n"
    "  ffmodel identify --config C --log L --payload-log L2 --payload-mass M --payload-com X,Y,Z --out C2\n"
    "                   [--friction] [--holds T0:T1,..] [--payload-holds T0:T1,..] [--hold-speed V[,V..]]\n"
    "                   [--hold-min-s S] [--hold-settle-s S] [--pose-tol-deg D] [--kt-min-signal K]\n"
    "                   [--kt-max-rel-se R]\n"
    "Run the same hold program twice in position control: L without, L2 with a known extra payload of M kg\n"
    "whose centre of mass is at X,Y,Z m in the flange frame (inertia does not matter at rest). Both logs\n"
    "must be current logs (i{j}_A); --joints limits the joints calibrated. Holds are found automatically:\n"
    "rows where every joint has |dq| below --hold-speed (rad/s; one value or one per joint; default 0.005),\n"
    "lasting --hold-min-s (default 1.0) after dropping the first --hold-settle-s (default 0.2), with no\n"
    "joint creeping more than the pose tolerance; the current is averaged over each. Or list them: --holds\n"
    "(windows of L) / --payload-holds (of L2) in seconds of t_s. Holds within --pose-tol-deg (default\n"
    "0.5, every joint) are one pose; a pose must be held in both logs. Per joint, the current difference\n"
    "with - without is fitted to the payload's gravity torque dG(q) (RNEA) through the origin, dI = dG/Kt:\n"
    "static friction at rest, the current offset and the arm's own gravity errors cancel in the difference;\n"
    "holds are matched by the joint's approach direction and directions averaged, so approach every pose\n"
    "from both sides. A pose counts for a joint when |dG|/Kt >= K (--kt-min-signal, default 3) times the\n"
    "pose's own current uncertainty. A joint with fewer than 3 such poses is reported not observable, with\n"
    "the reason (e.g. an axis parallel to gravity); fewer than 3 poses held in both logs is an error (2).\n"
    "Printed: Kt per joint (effective, Kt x kt_ratio), its standard error and 95 % interval (Student t,\n"
    "poses - 1 degrees of freedom), the poses used. Written into C2's drive.kt_joint_Nm_per_A (divided by a\n"
    "configured torque_constant kt_ratio) when the relative standard error is <= R (--kt-max-rel-se,\n"
    "default 0.05) and the configured value is outside the 95 % interval. Friction tables in A keep their\n"
    "values. The friction of L is identified (with the new Kt) only with --friction: the approach moves of\n"
    "a hold program are no friction experiment. Use >= 5 poses that tilt the joints, each approached from\n"
    "both sides.\n"
    "\n"
    "Rigid-body identification (tools/ffmodel/lab/rigid_body.hpp):\n"
    "  ffmodel identify --rigid-body --config C --log L [--holdout F | --validate L2] --out C2\n"
    "                   [--friction-form scale|keep|coulomb-viscous] [--no-offset] [--prior-weight W]\n"
    "                   [--com-margin-m M] [--inertia] [--in-place] [--history DIR] [--diff-window N]\n"
    "                   [--ddq-filter auto|off|HZ] [--json]\n"
    "The 10 inertial parameters of every link (m, m c, inertia about the link frame origin, modified-DH\n"
    "frames) and per-joint friction, fitted on the moving rows by least squares on the Newton-Euler\n"
    "regressor (model/inertial_regressor.hpp), reduced to the identifiable base parameters (pivoted QR:\n"
    "rank and the parameters this log cannot see are printed), then fitted physically consistent: a\n"
    "convex fit with each link's pseudo-inertia positive definite (mass > 0, inertia positive definite with\n"
    "the triangle inequalities) and the COM in a box around the link (the segment between the link's\n"
    "frame origin and the next one, widened by M m, default 0.1), regularised towards the config's values\n"
    "(weight W, default 1e-4) so that what the data do not see stays there. Friction: scale (default: the\n"
    "config's friction form, its level scaled, plus a viscous term), keep (fixed), coulomb-viscous (replaces\n"
    "coulomb/viscous effects). A constant sensor offset per joint (current logs: current_offset, torque logs:\n"
    "torque_offset), inside the bounds table's limit; --no-offset drops it. --inertia: a signed inertia term\n"
    "j ddq per joint (the inertia effect) fitted with the links, kept inside the bounds table (the fitted\n"
    "links' smallest M_jj over the log + j >= half that M_jj; j <= 10 x the mean M_jj). Fitted on the first 1-F of the rows\n"
    "(F = --holdout, default 0.3) and scored on the last F, or fitted on all of L and scored on L2\n"
    "(--validate): per-joint rmse (rest excluded, as compare) before/after on the rows not fitted. Links\n"
    "(mass_kg, com_m, inertia_kg_m2) and friction are spliced into C2; every written link is checked.\n";

struct SetFit {
  model::FrictionSet set;
  std::size_t n = 0;
  double rmse_table_units = 0.0;
};

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

double positive_number(const Args& a, const std::string& name, double fallback, bool allow_zero = false) {
  if (!a.has(name)) return fallback;
  const std::vector<double> v = parse_number_list(name, a.get(name));
  if (v.size() != 1 || !(allow_zero ? v[0] >= 0.0 : v[0] > 0.0))
    throw CliError(kExitInvalid, "--" + name + " expects one number " + (allow_zero ? ">= 0" : "> 0") + ", got '" + a.get(name) + "'");
  return v[0];
}

// "T0:T1,T2:T3" (seconds of the log's t_s).
std::vector<std::pair<double, double>> parse_windows(const std::string& option, const std::string& text) {
  std::vector<std::pair<double, double>> w;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t comma = text.find(',', pos);
    const std::string item = text.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    const std::size_t colon = item.find(':');
    if (colon == std::string::npos)
      throw CliError(kExitInvalid, "--" + option + ": window " + std::to_string(w.size() + 1) + " ('" + item +
                                       "') is not T_BEGIN:T_END in seconds");
    const double t0 = parse_number_list(option, item.substr(0, colon)).at(0);
    const double t1 = parse_number_list(option, item.substr(colon + 1)).at(0);
    if (!(t1 > t0))
      throw CliError(kExitInvalid, "--" + option + ": window " + std::to_string(w.size() + 1) + " ('" + item + "') ends before it starts");
    w.emplace_back(t0, t1);
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  return w;
}

// The Kt calibration of identify (options checked, holds found or listed, fit). nullopt without
// --payload-log.
std::optional<KtCalibration> kt_calibration(const Args& a, const model::Model& m, const log::Log& lg,
                                            const LogLoadOptions& lo, const std::vector<int>& joints) {
  static const char* kNeedsPayloadLog[] = {"payload-mass", "payload-com", "holds", "payload-holds", "hold-speed",
                                           "hold-min-s", "hold-settle-s", "pose-tol-deg", "kt-min-signal", "kt-max-rel-se"};
  if (!a.has("payload-log")) {
    for (const char* k : kNeedsPayloadLog)
      if (a.has(k)) throw CliError(kExitInvalid, std::string("--") + k + " belongs to the Kt calibration: it needs --payload-log");
    return std::nullopt;
  }
  const int n = m.joints();
  KtPayload pl;
  if (!a.has("payload-mass") || !a.has("payload-com"))
    throw CliError(kExitInvalid, "--payload-log needs the payload it carries: --payload-mass KG and --payload-com X,Y,Z (m, flange frame)");
  pl.mass_kg = positive_number(a, "payload-mass", 0.0);
  const std::vector<double> com = parse_number_list("payload-com", a.get("payload-com"));
  if (com.size() != 3) throw CliError(kExitInvalid, "--payload-com expects 3 numbers X,Y,Z in m (flange frame), got " + std::to_string(com.size()));
  pl.com_m = Eigen::Vector3d(com[0], com[1], com[2]);
  {
    std::error_code ec;
    if (std::filesystem::weakly_canonical(a.get("payload-log"), ec) == std::filesystem::weakly_canonical(a.get("log"), ec))
      throw CliError(kExitInvalid, "--payload-log names the same file as --log: the holds with the payload must be a second run");
  }
  const log::Log l2 = load_log(a.get("payload-log"), m, lo);
  for (const log::Log* x : {&lg, &l2})
    if (x->effort_kind != log::EffortKind::current_A)
      throw CliError(kExitInvalid, x->file + ":1:1: Kt calibration needs motor-current logs (i{j}_A), this log has tau{j}_Nm");
  lab::StaticHoldOptions ho;
  if (a.has("hold-speed")) {
    ho.speed_threshold_rad_s = parse_number_list("hold-speed", a.get("hold-speed"));
    if (ho.speed_threshold_rad_s.size() == 1) ho.speed_threshold_rad_s.assign(static_cast<std::size_t>(n), ho.speed_threshold_rad_s[0]);
    if (ho.speed_threshold_rad_s.size() != static_cast<std::size_t>(n))
      throw CliError(kExitInvalid, "--hold-speed expects 1 or " + std::to_string(n) + " numbers (rad/s)");
    for (double v : ho.speed_threshold_rad_s)
      if (!(v > 0.0)) throw CliError(kExitInvalid, "--hold-speed values must be > 0 rad/s");
  } else {
    ho.speed_threshold_rad_s.assign(static_cast<std::size_t>(n), lab::kHoldSpeedRadS);
  }
  ho.min_duration_s = positive_number(a, "hold-min-s", ho.min_duration_s);
  ho.settle_s = positive_number(a, "hold-settle-s", ho.settle_s, true);
  KtOptions ko;
  ko.pose_tolerance_rad = positive_number(a, "pose-tol-deg", kKtDefaultPoseTolDeg) * kDegToRad;
  ho.max_drift_rad = ko.pose_tolerance_rad;
  ko.min_signal = positive_number(a, "kt-min-signal", ko.min_signal);
  ko.max_rel_std_error = positive_number(a, "kt-max-rel-se", ko.max_rel_std_error);
  ko.joints0 = joints;
  auto holds = [&](const log::Log& x, const char* option) {
    if (!a.has(option)) return lab::find_static_holds(x, ho);
    lab::StaticHoldScan s;
    for (const auto& [t0, t1] : parse_windows(option, a.get(option))) {
      try {
        s.holds.push_back(lab::static_hold_in_window(x, t0, t1, ho));
      } catch (const std::invalid_argument& e) {
        throw CliError(kExitInvalid, std::string("--") + option + " (" + x.file + "): " + e.what());
      }
    }
    return s;
  };
  return calibrate_kt(m, holds(lg, "holds"), holds(l2, "payload-holds"), pl, ko);
}

Json holds_json(const std::vector<lab::StaticHold>& holds) {
  Json a = Json::array();
  for (const auto& h : holds) {
    Json q = Json::array(), i = Json::array();
    for (std::size_t j = 0; j < h.q_rad.size(); ++j) {
      q.push_back(num(h.q_rad[j] / kDegToRad));
      i.push_back(num(h.effort[j]));
    }
    a.push_back({{"t_begin_s", num(h.t_begin_s)}, {"t_end_s", num(h.t_end_s)}, {"rows", h.end - h.begin},
                 {"source", h.source}, {"q_deg", q}, {"i_A", i}, {"approach", h.approach}});
  }
  return a;
}

Json kt_json(const KtCalibration& c, const std::string& log_without, const std::string& log_with) {
  Json j;
  j["method"] = "static holds without/with a known payload: dI = dG(q) / Kt per joint (thesis 001 eq. 6.4 without F/T sensor)";
  j["payload"] = {{"mass_kg", num(c.payload.mass_kg)}, {"com_m", vector3_json(c.payload.com_m)}};
  j["log_without"] = log_without;
  j["log_with"] = log_with;
  j["holds_without"] = holds_json(c.without);
  j["holds_with"] = holds_json(c.with);
  j["rejected_without"] = c.rejected_without;
  j["rejected_with"] = c.rejected_with;
  Json poses = Json::array();
  for (const auto& p : c.poses) {
    Json q = Json::array();
    for (double x : p.q_with_rad) q.push_back(num(x / kDegToRad));
    poses.push_back({{"pose", p.id}, {"q_deg", q}, {"holds_without", p.without}, {"holds_with", p.with},
                     {"delta_i_A", vec_json(p.y_A)}, {"uncertainty_A", vec_json(p.u_A)}, {"delta_G_Nm", vec_json(p.dG_Nm)},
                     {"x_Nm", vec_json(p.x_Nm)}, {"approach", p.approach}});
  }
  j["poses"] = poses;
  j["unpaired"] = c.unpaired;
  Json js = Json::array();
  for (const auto& r : c.joints) {
    Json o;
    o["joint"] = r.joint0 + 1;
    o["observable"] = r.observable;
    o["kt_config_Nm_per_A"] = num(r.kt_config_Nm_per_A);
    if (r.observable) {
      o["kt_Nm_per_A"] = num(r.kt_Nm_per_A);
      o["std_error_Nm_per_A"] = num(r.std_error_Nm_per_A);
      o["ci95_Nm_per_A"] = num(r.ci95_Nm_per_A);
      o["dof"] = r.dof;
      o["change"] = num(r.kt_Nm_per_A / r.kt_config_Nm_per_A - 1.0);
      o["poses"] = r.poses;
      o["residual_A"] = vec_json(r.residual_A);
      o["rms_residual_A"] = num(r.rms_residual_A);
    }
    o["written"] = r.written;
    if (r.written) o["kt_drive_Nm_per_A"] = num(r.kt_drive_Nm_per_A);
    if (!r.reason.empty()) o["reason"] = r.reason;
    js.push_back(o);
  }
  j["joints"] = js;
  return j;
}

void print_kt(const KtCalibration& c, const std::string& log_without, const std::string& log_with) {
  std::cout << "Kt calibration from static holds (thesis 001 eq. 6.4, a known payload in place of the F/T sensor)\n";
  std::cout << fmt("payload %.4g kg, COM [%.4g, %.4g, %.4g] m (flange); holds: %zu without (%s), %zu with (%s); %zu poses paired\n",
                   c.payload.mass_kg, c.payload.com_m[0], c.payload.com_m[1], c.payload.com_m[2], c.without.size(),
                   log_without.c_str(), c.with.size(), log_with.c_str(), c.poses.size());
  for (const auto& p : c.poses) {
    std::string q;
    for (double x : p.q_with_rad) q += fmt("%s%.2f", q.empty() ? "" : ", ", x / kDegToRad);
    std::cout << fmt("  pose %-3d q [%s] deg, %zu + %zu holds\n", p.id, q.c_str(), p.without.size(), p.with.size());
  }
  for (const auto& s : c.unpaired) std::cout << "  unpaired: " << s << "\n";
  std::cout << "Joint  Kt config  Kt identified  std.err   95 % +-   change    poses\n";
  for (const auto& r : c.joints) {
    std::string poses;
    for (int id : r.poses) poses += (poses.empty() ? "" : ",") + std::to_string(id);
    if (r.observable && std::isfinite(r.std_error_Nm_per_A))
      std::cout << fmt("J%-5d %-10.4g %-14.5g %-9.3g %-9.3g %+7.2f %%  %s", r.joint0 + 1, r.kt_config_Nm_per_A, r.kt_Nm_per_A,
                       r.std_error_Nm_per_A, r.ci95_Nm_per_A, 100.0 * (r.kt_Nm_per_A / r.kt_config_Nm_per_A - 1.0),
                       poses.c_str());
    else
      std::cout << fmt("J%-5d %-10.4g %-14s %-9s %-9s %-9s  %s", r.joint0 + 1, r.kt_config_Nm_per_A, "-", "-", "-", "-",
                       poses.c_str());
    std::cout << (r.written ? fmt("  written: kt_joint_Nm_per_A %.6g", r.kt_drive_Nm_per_A) : "  " + r.reason) << "\n";
  }
}

Json link_json(const model::LinkInertia& l) {
  return {{"mass_kg", num(l.mass_kg)}, {"com_m", vector3_json(l.com_m)}, {"inertia_com_kg_m2", matrix_json(l.inertia_com_kg_m2)}};
}

Json check_json(const PhysicalCheck& c) {
  return {{"ok", c.ok()}, {"mass_positive", c.mass_positive}, {"inertia_positive_definite", c.inertia_positive_definite},
          {"triangle_inequalities", c.triangle_inequalities}, {"com_in_box", c.com_in_box},
          {"principal_kg_m2", vector3_json(c.principal_kg_m2)}, {"why", c.why()}};
}

int identify_rigid_body_command(int argc, char** argv, int first) {
  const Args a = parse_args(argc, argv, first,
                            {"config", "log", "out", "history", "diff-window", "ddq-filter", "holdout", "validate", "friction-form",
                             "prior-weight", "com-margin-m", "weight-exponent"},
                            {"rigid-body", "json", "in-place", "skip-bad-rows", "no-offset", "inertia"});
  const auto t0 = std::chrono::steady_clock::now();
  const std::string config = a.get("config"), out = a.get("out");
  {
    std::error_code ec;
    if (!a.flag("in-place") && std::filesystem::weakly_canonical(config, ec) == std::filesystem::weakly_canonical(out, ec))
      throw CliError(kExitRefused, "refusing to overwrite the input config " + config + " (pass --in-place to allow it)");
  }
  if (a.has("holdout") && a.has("validate"))
    throw CliError(kExitInvalid, "--holdout and --validate are two ways to choose the scored rows: give one");
  RigidBodyOptions o;
  if (a.has("friction-form") && !parse_friction_form(a.get("friction-form"), &o.friction))
    throw CliError(kExitInvalid, "--friction-form expects scale, keep or coulomb-viscous, got '" + a.get("friction-form") + "'");
  o.offsets = !a.flag("no-offset");
  o.prior_weight = positive_number(a, "prior-weight", o.prior_weight, true);
  o.com_margin_m = positive_number(a, "com-margin-m", o.com_margin_m, true);
  o.weight_exponent = positive_number(a, "weight-exponent", o.weight_exponent, true);
  o.inertia = a.flag("inertia");
  const LoadedRobot r = load_robot(config);
  const model::Model& m = r.model;
  const int n = m.joints();
  const LogLoadOptions lo = LogLoadOptions::from_args(a);
  const FitValidationLogs logs = fit_validation_logs(a, m, lo);
  const log::Log& fit_log = logs.fit;
  const log::Log& val_log = logs.validation;
  const std::string& split = logs.described;
  const RigidBodyFit fit = identify_rigid_body(m, fit_log, o);
  const std::string text = write_rigid_body(r.text, config, m, fit);
  write_config(config, out, a.flag("in-place"), text);
  // Score what was written: the re-loaded C2 on the rows not fitted (compare's rmse).
  const LoadedRobot written = load_robot(out);
  std::vector<PhysicalCheck> checks;
  bool all_ok = true;
  for (int i = 0; i < n; ++i) {
    checks.push_back(check_physical(written.model.link_without_payload(i), fit.boxes[static_cast<std::size_t>(i)]));
    all_ok &= checks.back().ok();
  }
  const Prediction pb = predict(m, val_log), pa = predict(written.model, val_log);
  model::Model ls_model = fit.fitted;  // unconstrained links, the fitted friction (reference only)
  for (int i = 0; i < n; ++i) ls_model.set_link(i, fit.links_ls[static_cast<std::size_t>(i)]);
  const Prediction pl = predict(ls_model, val_log);
  const Prediction pf = predict(fit.fitted, val_log);
  std::vector<double> rb, ra, rl, rf;
  for (int j = 0; j < n; ++j) {
    rb.push_back(score_joint(val_log, pb, j).moving.rmse);
    ra.push_back(score_joint(val_log, pa, j).moving.rmse);
    rl.push_back(score_joint(val_log, pl, j).moving.rmse);
    rf.push_back(score_joint(val_log, pf, j).moving.rmse);
  }
  const double sb = std::accumulate(rb.begin(), rb.end(), 0.0), sa = std::accumulate(ra.begin(), ra.end(), 0.0);
  // --inertia on a raw-difference ddq (--ddq-filter off): a negative j is the errors-in-variables
  // bias of the noisy ddq (docs/lab-effects.md "Acceleration from a log"), not a finding; the
  // bounds table's row says so (lab/plausibility.hpp, PlausibilityContext::ddq_raw_difference).
  std::vector<std::string> warnings;
  if (o.inertia)
    for (int jn = 0; jn < n; ++jn) {
      lablib::PlausibilityContext pc;
      pc.ddq_raw_difference = lab::ddq_derived_unfiltered(fit_log, jn);
      pc.inertia_min_kg_m2 = pc.inertia_mean_kg_m2 = std::numeric_limits<double>::infinity();  // the fit's own bounds
      const double jv = fit.friction[static_cast<std::size_t>(jn)].inertia_kg_m2;
      const lablib::Plausibility bound = lablib::judge("inertia", {{"j_kg_m2", jv}}, pc);
      if (!bound.ok)
        warnings.push_back(fmt("J%d: the fitted inertia j %+.4g kg m^2 breaks the bound \"%s\" (rerun with --ddq-filter auto)",
                               jn + 1, jv, bound.bound.c_str()));
    }
  for (const auto& w : warnings) std::cerr << "warning: " << w << "\n";
  const std::string unit(log::effort_unit(val_log.effort_kind));
  const std::string rev = record_revision(history_dir(a, out), command_line(argc, argv), config, out,
                                          fit_log.file, unit, rb, ra);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  Json j;
  j["method"] = "rigid body: Newton-Euler regressor, base parameters by pivoted QR, convex physical fit (pseudo-inertia LMIs, barrier method) with prior";
  j["split"] = split;
  j["ddq_fit"] = lab::ddq_description(logs.fit);
  j["ddq_validation"] = lab::ddq_description(logs.validation);
  j["friction_form"] = friction_form_name(fit.form);
  j["offsets"] = fit.offsets;
  j["equations"] = fit.equations;
  j["parameters"] = fit.params;
  j["rank"] = fit.rank;
  Json nid = Json::array();
  for (const auto& p : fit.parameters)
    if (!p.identifiable) nid.push_back({{"parameter", p.name}, {"combination", p.combination.empty() ? "no effect on any joint" : p.combination}});
  j["not_identifiable"] = nid;
  j["newton_steps"] = fit.iterations;
  j["converged"] = fit.converged;
  j["duality_gap"] = num(fit.duality_gap);
  Json links = Json::array();
  for (int i = 0; i < n; ++i) {
    const auto iu = static_cast<std::size_t>(i);
    links.push_back({{"link", i + 1}, {"config", link_json(m.link_without_payload(i))}, {"fitted", link_json(fit.links[iu])},
                     {"check", check_json(checks[iu])}, {"box_lo_m", vector3_json(fit.boxes[iu].lo)},
                     {"box_hi_m", vector3_json(fit.boxes[iu].hi)}, {"unconstrained_check", check_json(fit.checks_ls[iu])}});
  }
  j["links"] = links;
  j["physically_consistent"] = all_ok;
  Json js = Json::array();
  for (int jn = 0; jn < n; ++jn) {
    const auto ju = static_cast<std::size_t>(jn);
    const auto& f = fit.friction[ju];
    Json fr;
    if (fit.form == FrictionForm::scale) fr = {{"scale", num(f.scale)}, {"fv_Nm_s_per_rad", num(f.fv_Nm_s_per_rad)}};
    if (fit.form == FrictionForm::coulomb_viscous) fr = {{"fc_Nm", num(f.fc_Nm)}, {"fv_Nm_s_per_rad", num(f.fv_Nm_s_per_rad)}};
    if (fit.offsets) fr["offset_Nm"] = num(f.offset_Nm);
    if (o.inertia) {
      fr["inertia_j_kg_m2"] = num(f.inertia_kg_m2);
      fr["effective_inertia_min_kg_m2"] = num(fit.inertia_min_kg_m2[ju]);
    }
    js.push_back({{"joint", jn + 1}, {"fit_rows", fit.rows_per_joint[ju]}, {"weight", num(fit.weight[ju])},
                  {"rmse_fit_before", num(fit.rmse_fit_before_Nm[ju])}, {"rmse_fit_unconstrained", num(fit.rmse_fit_ls_Nm[ju])},
                  {"rmse_fit_after", num(fit.rmse_fit_after_Nm[ju])}, {"rmse_before", num(rb[ju])},
                  {"rmse_after", num(ra[ju])}, {"rmse_unconstrained", num(rl[ju])}, {"rmse_fitted_model", num(rf[ju])}, {"friction", fr}});
  }
  j["joints"] = js;
  j["warnings"] = warnings;
  j["rmse_sum_before"] = num(sb);
  j["rmse_sum_after"] = num(sa);
  j["rmse_sum_ratio"] = num(sa / sb);
  j["effort_unit"] = unit;
  j["out"] = out;
  j["revision_file"] = rev;
  j["seconds"] = num(seconds);
  if (a.flag("json")) {
    print_json(j);
    return kExitOk;
  }
  std::cout << "Rigid-body identification (" << split << ")\n";
  std::cout << "ddq (fitted rows): " << lab::ddq_description(fit_log) << "\n";
  std::cout << fmt("regressor: %zu equations x %d parameters (10 per link + friction '%s'%s), rank %d\n", fit.equations,
                   fit.params, friction_form_name(fit.form), fit.offsets ? " + offsets" : "", fit.rank);
  std::cout << "not identifiable from this log (kept at the config's values by the prior):\n";
  for (const auto& p : fit.parameters)
    if (!p.identifiable) std::cout << "  " << p.name << ": " << (p.combination.empty() ? "no effect on any joint" : p.combination) << "\n";
  std::cout << fmt("physical fit: %d Newton steps, duality gap %.2g%s\n", fit.iterations, fit.duality_gap,
                   fit.converged ? "" : " (NOT converged: the step cap came first)");
  std::cout << "Link  mass_kg (config -> fitted)   COM_m fitted                     principal I_kg_m2 fitted        consistent\n";
  for (int i = 0; i < n; ++i) {
    const auto iu = static_cast<std::size_t>(i);
    const auto& l = fit.links[iu];
    const auto& c = checks[iu];
    std::cout << fmt("L%-4d %-9.4g -> %-14.5g [%8.4f %8.4f %8.4f]  [%.3g %.3g %.3g]  %s\n", i + 1,
                     m.link_without_payload(i).mass_kg, l.mass_kg, l.com_m[0], l.com_m[1], l.com_m[2], c.principal_kg_m2[0],
                     c.principal_kg_m2[1], c.principal_kg_m2[2], c.ok() ? "yes" : ("NO: " + c.why()).c_str());
  }
  std::cout << "Joint  friction                                   | validation rmse before -> after [" << unit << "]\n";
  for (int jn = 0; jn < n; ++jn) {
    const auto ju = static_cast<std::size_t>(jn);
    const auto& f = fit.friction[ju];
    std::string fr = fit.form == FrictionForm::scale ? fmt("scale %.4g, fv %+.4g", f.scale, f.fv_Nm_s_per_rad)
                     : fit.form == FrictionForm::coulomb_viscous ? fmt("fc %.4g, fv %.4g", f.fc_Nm, f.fv_Nm_s_per_rad)
                                                                  : std::string("kept");
    if (fit.offsets) fr += fmt(", offset %+.4g Nm", f.offset_Nm);
    if (fit.inertia) fr += fmt(", j %+.4g kg m^2", f.inertia_kg_m2);
    std::cout << fmt("J%-5d %-42s | %.4g -> %.4g   (unconstrained LS %.4g)\n", jn + 1, fr.c_str(), rb[ju], ra[ju], rl[ju]);
  }
  std::cout << fmt("sum %.4g -> %.4g (%.3f x); every link physically consistent: %s; %.2f s\n", sb, sa, sa / sb,
                   all_ok ? "yes" : "NO", seconds);
  std::cout << "written " << out << "; revision " << rev << "\n";
  return kExitOk;
}
}  // namespace

int cmd_identify(int argc, char** argv, int first) {
  for (int k = first; k < argc; ++k)
    if (std::string(argv[k]) == "--rigid-body") return identify_rigid_body_command(argc, argv, first);
  const Args a = parse_args(argc, argv, first,
                            {"config", "log", "out", "history", "bin-width-K", "min-samples", "diff-window", "ddq-filter", "joints",
                             "payload-log", "payload-mass", "payload-com", "holds", "payload-holds", "hold-speed",
                             "hold-min-s", "hold-settle-s", "pose-tol-deg", "kt-min-signal", "kt-max-rel-se"},
                            {"json", "in-place", "skip-bad-rows", "friction", "include-teach"});
  if (a.help) {
    std::cout << kHelp;
    return kExitOk;
  }
  const std::string config = a.get("config"), out = a.get("out");
  {
    std::error_code ec;
    if (!a.flag("in-place") && std::filesystem::weakly_canonical(config, ec) == std::filesystem::weakly_canonical(out, ec))
      throw CliError(kExitRefused, "refusing to overwrite the input config " + config + " (pass --in-place to allow it)");
  }
  const LoadedRobot r = load_robot(config);
  const model::Model& m0 = r.model;
  const int n = m0.joints();
  const LogLoadOptions lo = LogLoadOptions::from_args(a);
  const log::Log lg = load_log(a.get("log"), m0, lo);
  const std::vector<int> joints = parse_joints(a.get_or("joints", "all"), n);
  const double width = a.has("bin-width-K") ? parse_number_list("bin-width-K", a.get("bin-width-K")).at(0) : 5.0;
  if (!(width > 0)) throw CliError(kExitInvalid, "--bin-width-K must be > 0");
  const int min_samples = a.get_int("min-samples", 2000, 10, 100000000);

  ConfigEdit edit;
  edit.joints.resize(static_cast<std::size_t>(n));
  // Kt first (thesis 001 eq. 6.4 with a payload): the friction below is fitted with the new Kt.
  const std::optional<KtCalibration> kt = kt_calibration(a, m0, lg, lo, joints);
  // A hold program's approach moves are no friction experiment: with --payload-log only on request.
  const bool friction_wanted = !kt || a.flag("friction");
  model::Model m = m0;
  if (kt) {
    model::RobotDescription d = r.description;
    bool changed = false;
    for (const auto& kj : kt->joints)
      if (kj.written) {
        d.joints[static_cast<std::size_t>(kj.joint0)].kt_joint_Nm_per_A = kj.kt_drive_Nm_per_A;
        JointEdit je;
        je.kt_joint_Nm_per_A = kj.kt_drive_Nm_per_A;
        edit.joints[static_cast<std::size_t>(kj.joint0)] = je;
        changed = true;
      }
    if (changed) {
      std::string err;
      auto rebuilt = model::Model::build(d, &err);
      if (!rebuilt) throw CliError(kExitRuntime, "the model with the calibrated Kt does not build: " + err);
      m = std::move(*rebuilt);
    }
  }
  const Prediction p0 = predict(m0, lg);
  const Prediction p = kt ? predict(m, lg) : p0;

  model::Model fitted = m;
  Json jj = Json::array();
  for (int j : friction_wanted ? joints : std::vector<int>{}) {
    const auto ju = static_cast<std::size_t>(j);
    const auto& f = m.friction(j);
    const double to_Nm = f.table_effort_to_Nm();
    const double vscale = f.rad_s_to_table_velocity();
    const double epn = effort_per_Nm(m, j, lg.effort_kind);
    // Friction torque of the table alone as the config predicts it, per row.
    auto table_Nm = [&](std::size_t row) {
      const model::FrictionSet s = f.table_at(p.temp_C[ju][row]);
      const double vt = lg.dq_rad_s[ju][row] * vscale, av = std::abs(vt);
      return model::sign_of(vt) * (s.fc + s.fv * av + s.fb * av * av + s.ft * av * av * av) * to_Nm;
    };
    // Temperature bins.
    std::vector<double> lo_edges;
    double tmin = std::numeric_limits<double>::infinity(), tmax = -tmin;
    for (std::size_t row = 0; row < lg.rows; ++row)
      if (p.moving[ju][row]) {
        tmin = std::min(tmin, p.temp_C[ju][row]);
        tmax = std::max(tmax, p.temp_C[ju][row]);
      }
    const bool binned = lg.has_temp() && std::isfinite(tmin);
    const int nbins = binned ? std::max(1, static_cast<int>(std::floor(tmax / width) - std::floor(tmin / width)) + 1) : 1;
    const double base_T = binned ? std::floor(tmin / width) * width : 0.0;
    std::vector<lab::LsAccumulator> acc(static_cast<std::size_t>(nbins), lab::LsAccumulator(4));
    std::vector<double> tsum(static_cast<std::size_t>(nbins), 0.0);
    std::vector<double> vpos(static_cast<std::size_t>(nbins), 0.0), vneg(static_cast<std::size_t>(nbins), 0.0);
    double vall = 0.0;
    lab::LsAccumulator thesis(3);
    for (std::size_t row = 0; row < lg.rows; ++row) {
      if (!p.moving[ju][row]) continue;
      const double y_Nm = p.residual[ju][row] / epn + table_Nm(row);
      const double y = y_Nm / to_Nm;
      const double vt = lg.dq_rad_s[ju][row] * vscale, sg = model::sign_of(vt);
      const double x[4] = {sg, vt, sg * vt * vt, vt * vt * vt};
      const int b = binned ? std::clamp(static_cast<int>(std::floor((p.temp_C[ju][row] - base_T) / width)), 0, nbins - 1) : 0;
      acc[static_cast<std::size_t>(b)].add_row(x, y);
      tsum[static_cast<std::size_t>(b)] += p.temp_C[ju][row];
      const double v = lg.dq_rad_s[ju][row];
      vpos[static_cast<std::size_t>(b)] = std::max(vpos[static_cast<std::size_t>(b)], v);
      vneg[static_cast<std::size_t>(b)] = std::max(vneg[static_cast<std::size_t>(b)], -v);
      vall = std::max(vall, std::abs(v));
      const double xt[3] = {sg, lg.dq_rad_s[ju][row], lg.ddq_rad_s2[ju][row]};
      thesis.add_row(xt, y_Nm);
    }
    std::vector<SetFit> sets;
    std::vector<std::string> skipped_bins;
    const double inf = std::numeric_limits<double>::infinity();
    const double lower[4] = {0.0, 0.0, -inf, -inf};
    for (int b = 0; b < nbins; ++b) {
      const auto& A = acc[static_cast<std::size_t>(b)];
      if (A.rows() < static_cast<std::size_t>(min_samples)) continue;
      // eq. (9) needs the whole speed range in each bin (the paper measured every speed at each
      // temperature): a bin that saw only part of it would extrapolate.
      if (std::min(vpos[static_cast<std::size_t>(b)], vneg[static_cast<std::size_t>(b)]) < 0.7 * vall) {
        skipped_bins.push_back(fmt("bin %.0f-%.0f C: speeds up to +%.3f/-%.3f rad/s of %.3f", base_T + b * width,
                                   base_T + (b + 1) * width, vpos[static_cast<std::size_t>(b)],
                                   vneg[static_cast<std::size_t>(b)], vall));
        continue;
      }
      const lab::LsResult res = lab::solve_bounded(A, lower);
      SetFit s;
      s.n = A.rows();
      s.set.temperature_C = binned ? tsum[static_cast<std::size_t>(b)] / static_cast<double>(A.rows()) : m.joint(j).fixed_temperature_C;
      s.set.fc = res.params[0];
      s.set.fv = res.params[1];
      s.set.fb = res.params[2];
      s.set.ft = res.params[3];
      s.rmse_table_units = std::sqrt(A.rss(res.params) / static_cast<double>(A.rows()));
      sets.push_back(s);
    }
    Json o;
    o["joint"] = j + 1;
    o["effort_unit"] = f.table().effort_unit == model::EffortUnit::current_A ? "A" : "Nm";
    o["velocity_unit"] = f.table().velocity_unit == model::VelocityUnit::deg_s ? "deg_s" : "rad_s";
    Json js = Json::array();
    for (const auto& s : sets)
      js.push_back({{"temperature_C", num(s.set.temperature_C)}, {"fc", num(s.set.fc)}, {"fv", num(s.set.fv)},
                    {"fb", num(s.set.fb)}, {"ft", num(s.set.ft)}, {"n", s.n}, {"rmse", num(s.rmse_table_units)}});
    o["sets"] = js;
    o["skipped_bins"] = skipped_bins;
    if (thesis.rows() >= 3) {
      const lab::LsResult t = lab::solve_nonneg(thesis);
      o["thesis_6_5"] = {{"fc_Nm", num(t.params[0])}, {"fv_Nm_s_per_rad", num(t.params[1])}, {"j_kg_m2", num(t.params[2])},
                         {"n", thesis.rows()}};
    }
    if (sets.empty()) {
      o["note"] = fmt("no temperature bin with >= %d moving samples over the whole speed range: table kept", min_samples);
    } else {
      model::FrictionTable t = f.table();
      t.sets.clear();
      for (const auto& s : sets) t.sets.push_back(s.set);
      model::JointFriction nf = f;
      nf.set_table(t);
      fitted.set_friction(j, nf);
      JointEdit je = edit.joints[ju].value_or(JointEdit{});
      je.sets = t.sets;
      je.replace_sets = true;
      edit.joints[ju] = je;
    }
    jj.push_back(o);
  }
  const std::string text = apply_config_edit(r.text, config, edit);
  write_config(config, out, a.flag("in-place"), text);
  const Prediction after = predict(fitted, lg);
  std::vector<double> rb, ra;
  for (int j = 0; j < n; ++j) {
    rb.push_back(score_joint(lg, p0, j).moving.rmse);
    ra.push_back(score_joint(lg, after, j).moving.rmse);
  }
  const std::string unit(log::effort_unit(lg.effort_kind));
  const std::string rev = record_revision(history_dir(a, out), command_line(argc, argv), config, out, lg.file, unit, rb, ra);
  for (auto& o : jj) {
    const auto ju = static_cast<std::size_t>(o["joint"].get<int>() - 1);
    o["rmse_before"] = num(rb[ju]);
    o["rmse_after"] = num(ra[ju]);
  }
  Json j;
  j["effort_unit"] = unit;
  j["joints"] = jj;
  j["out"] = out;
  j["revision_file"] = rev;
  if (!friction_wanted) j["friction"] = "not identified (--payload-log without --friction)";
  if (kt) {
    j["kt_calibration"] = kt_json(*kt, lg.file, a.get("payload-log"));
    Json rmse = Json::array();
    for (int jn = 0; jn < n; ++jn)
      rmse.push_back({{"joint", jn + 1}, {"rmse_before", num(rb[static_cast<std::size_t>(jn)])},
                      {"rmse_after", num(ra[static_cast<std::size_t>(jn)])}});
    j["kt_calibration"]["rmse_log"] = rmse;
  } else {
    j["kt_calibration"] = "not requested (--payload-log)";
  }
  if (a.flag("json")) {
    print_json(j);
    return kExitOk;
  }
  if (kt) print_kt(*kt, lg.file, a.get("payload-log"));
  if (!friction_wanted) {
    std::cout << "friction: not identified (add --friction to fit it from --log too); written " << out << "; revision "
              << rev << "\n";
    return kExitOk;
  }
  std::cout << "Friction identification (paper 000 Table IV layout, eq. 9 in the table's units)\n";
  std::cout << "Joint  T_C      fc           fv           fb           ft           n       | rmse before -> after [" << unit << "]\n";
  for (const auto& o : jj) {
    bool firstrow = true;
    for (const auto& s : o["sets"]) {
      std::cout << fmt("J%-5d %-7.1f  %-11.5g  %-11.5g  %-11.5g  %-11.5g  %-7zu", o["joint"].get<int>(),
                       s["temperature_C"].get<double>(), s["fc"].get<double>(), s["fv"].get<double>(), s["fb"].get<double>(),
                       s["ft"].get<double>(), s["n"].get<std::size_t>());
      if (firstrow) std::cout << fmt(" | %.4g -> %.4g", o["rmse_before"].get<double>(), o["rmse_after"].get<double>());
      std::cout << "\n";
      firstrow = false;
    }
    if (o.contains("note")) std::cout << fmt("J%-5d ", o["joint"].get<int>()) << o["note"].get<std::string>() << "\n";
    if (o.contains("thesis_6_5"))
      std::cout << fmt("       thesis eq. 6.5 (>= 0): fc %.4g Nm, fv %.4g Nm s/rad, J %.4g kg m^2\n",
                       o["thesis_6_5"]["fc_Nm"].get<double>(), o["thesis_6_5"]["fv_Nm_s_per_rad"].get<double>(),
                       o["thesis_6_5"]["j_kg_m2"].get<double>());
  }
  std::cout << "units: " << (jj.empty() ? "" : jj[0]["effort_unit"].get<std::string>()) << " over "
            << (jj.empty() ? "" : jj[0]["velocity_unit"].get<std::string>()) << "; written " << out << "; revision " << rev
            << "\n";
  return kExitOk;
}

}  // namespace ff::ffmodel
