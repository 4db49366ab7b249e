// ffmodel compare --config C --log L [--validate L2] [--truth T [--truth-offset-s D]] [--diff-window N]
//                 [--skip-bad-rows] [--include-teach] [--json]
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"
#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/lab/external_score.hpp"

#include <iostream>

namespace ff::ffmodel {

namespace {
constexpr const char* kHelp =
    "usage: ffmodel compare --config C --log L [--validate L2] [--joints 1,4,6] [--diff-window N]\n"
    "                       [--ddq-filter auto|off|HZ] [--truth T [--truth-offset-s D]] [--skip-bad-rows]\n"
    "                       [--include-teach] [--json]\n"
    "Error of the model on a log (residual = measured - predicted, in the log's effort unit: A for\n"
    "i{j}_A logs, Nm for tau{j}_Nm logs). Prediction = RNEA(q, dq, ddq) + friction (table + effects),\n"
    "converted with Kt (kt_ratio, i0) for current logs. ddq: the log's column, else a central\n"
    "difference over +-N samples (--diff-window N, default 15) of dq low-passed zero-phase at 5 x each\n"
    "joint's motion bandwidth (--ddq-filter auto, the default; off: the raw dq; HZ: a fixed cut-off;\n"
    "every command that reads a log takes it; docs/lab-effects.md \"Acceleration from a log\").\n"
    "Samples with |dq| < max(0.01 rad/s, 1 % of the joint's speed limit) are excluded from the\n"
    "scores (friction is indeterminate at rest) and counted (excluded_at_rest); rmse_all uses all.\n"
    "Per joint: rmse, nrmse (rmse / std of measured), r2, max_abs, noise (estimated from the log:\n"
    "robust second difference), whiteness (ACF lags 1..25 inside the 99.9 % band), bins (residual by\n"
    "velocity, position, temperature if logged, acceleration, time), worst (described regions).\n"
    "--validate L2: the same figures on a second log, side by side (identification vs validation).\n"
    "Rows where a hand acts are not scored: the log's mode column says teach (the operator's torque is\n"
    "the residual there); they are counted in mode_exclusion. --include-teach scores them too.\n"
    "External torque estimate: when L has tau_ext_est{j}_Nm columns (the daemon's recorder), they are\n"
    "scored against the truth tau_ext{j}_Nm of T (ffsim's truth log) or, without --truth, of L itself:\n"
    "per joint rmse and max_abs [Nm] and, with tau_ext_band{j}_Nm columns, within_band (share of rows\n"
    "with |estimate - truth| <= band). T's time = L's time + D; without --truth-offset-s, D is the offset\n"
    "that best matches the two logs' positions q (reported with the q residual). JSON: external_torque.\n"
    "An estimate with no truth (a recorder log without --truth) is said to be not scored.\n";
}

int cmd_compare(int argc, char** argv, int first) {
  const Args a = parse_args(argc, argv, first, {"config", "log", "validate", "diff-window", "ddq-filter", "joints", "truth", "truth-offset-s"},
                            {"json", "skip-bad-rows", "include-teach"});
  if (a.help) {
    std::cout << kHelp;
    return kExitOk;
  }
  const LoadedRobot r = load_robot(a.get("config"));
  const LogLoadOptions lo = LogLoadOptions::from_args(a);
  ModeExclusion ex;
  const log::Log lg = load_log(a.get("log"), r.model, lo, &ex);
  const std::vector<int> joints = parse_joints(a.get_or("joints", "all"), r.model.joints());
  if (stderr_is_tty()) std::cerr << "predicting " << lg.rows << " rows...\n";
  const Prediction p = predict(r.model, lg);
  Json j = compare_json(r.model, lg, p, joints);
  j["diff_window"] = lo.diff_window;
  j["ddq_source"] = lab::ddq_description(lg);
  j["mode_exclusion"] = mode_exclusion_json(ex);
  if (a.has("validate")) {
    ModeExclusion exv;
    const log::Log lv = load_log(a.get("validate"), r.model, lo, &exv);
    const Prediction pv = predict(r.model, lv);
    const Json jv = compare_json(r.model, lv, pv, joints);
    for (std::size_t k = 0; k < joints.size(); ++k) {
      const Json& v = jv["joints"][k];
      j["joints"][k]["validation"] = {{"rmse", v["rmse"]}, {"nrmse", v["nrmse"]}, {"r2", v["r2"]},
                                      {"max_abs", v["max_abs"]}, {"noise", v["noise"]}, {"n", v["n"]},
                                      {"white", v["whiteness"]["white"]}};
    }
    j["validate_log"] = lv.file;
    j["validate_mode_exclusion"] = mode_exclusion_json(exv);
  }
  // External torque estimate vs truth (tools/ffmodel/lab/external_score.hpp).
  std::optional<double> offset;
  if (a.has("truth-offset-s")) {
    const auto v = parse_number_list("truth-offset-s", a.get("truth-offset-s"));
    if (v.size() != 1) throw CliError(kExitInvalid, "--truth-offset-s takes one number (seconds)");
    offset = v[0];
  }
  if (offset && !a.has("truth")) throw CliError(kExitInvalid, "--truth-offset-s needs --truth");
  std::optional<lablib::ExternalTorqueScore> ext;
  std::string ext_not_scored;  // an estimate with no truth: said, not an error (a recorder log)
  if (!a.has("truth") && lablib::has_external_torque_estimate(a.get("log")) &&
      !lablib::has_external_torque_truth(a.get("log"))) {
    ext_not_scored = "the log has tau_ext_est{j}_Nm but no truth (tau_ext{j}_Nm): --truth T scores it against ffsim's truth log";
  } else {
    try {
      ext = lablib::score_external_torque(a.get("log"), r.model.joints(), a.get_or("truth", ""), offset,
                                          lo.skip_bad_rows);
    } catch (const std::runtime_error& e) {
      throw CliError(kExitInvalid, e.what());
    }
  }
  if (a.has("truth") && !ext)
    throw CliError(kExitInvalid, a.get("log") + ": --truth given but no tau_ext_est{j}_Nm columns to score");
  if (!ext_not_scored.empty()) j["external_torque"] = {{"scored", false}, {"reason", ext_not_scored}};
  if (ext) {
    Json x = {{"scored", true}, {"truth", ext->truth_source}, {"rows", ext->rows}, {"has_band", ext->has_band}};
    if (ext->truth_source != "same log") {
      x["offset_s"] = ext->offset_s;
      x["offset_found"] = ext->offset_found;
      x["q_rms_rad"] = ext->q_rms_rad;
    }
    Json js = Json::array();
    for (int jj : joints) {
      const auto u = static_cast<std::size_t>(jj);
      Json o = {{"joint", jj + 1}, {"rmse_Nm", ext->rmse_Nm[u]}, {"max_abs_Nm", ext->max_abs_Nm[u]}};
      if (ext->has_band) o["within_band"] = ext->within_band[u];
      js.push_back(o);
    }
    x["joints"] = js;
    j["external_torque"] = x;
  }
  if (a.flag("json")) {
    print_json(j);
    return kExitOk;
  }
  const std::string unit = j["effort_unit"];
  std::cout << r.model.name() << " on " << lg.file << ": " << lg.rows << " rows, effort in " << unit
            << ", diff window " << lo.diff_window << (lg.skipped_rows ? fmt(", %zu bad rows skipped", lg.skipped_rows) : "")
            << "\n";
  std::cout << "ddq: " << lab::ddq_description(lg) << "\n";
  std::cout << mode_exclusion_text(ex) << "\n";
  std::cout << "joint  rmse        nrmse   r2       max_abs     noise       rmse/noise  white  at_rest"
            << (a.has("validate") ? "  | val_rmse    val_nrmse" : "") << "\n";
  for (const auto& o : j["joints"]) {
    auto d = [](const Json& x) { return x.is_number() ? x.get<double>() : std::nan(""); };
    if (o["n"].get<std::size_t>() == 0) {
      std::cout << fmt("J%-5d -           (never moved: all %zu rows at rest, nothing to score)\n", o["joint"].get<int>(),
                       o["excluded_at_rest"].get<std::size_t>());
      continue;
    }
    std::cout << fmt("J%-5d %-10.4g  %-6.3f  %-7.4f  %-10.4g  %-10.4g  %-10.3g  %-5s  %zu", o["joint"].get<int>(),
                     d(o["rmse"]), d(o["nrmse"]), d(o["r2"]), d(o["max_abs"]), d(o["noise"]), d(o["rmse_over_noise"]),
                     o["whiteness"]["white"].get<bool>() ? "yes" : "no", o["excluded_at_rest"].get<std::size_t>());
    if (o.contains("validation"))
      std::cout << fmt("  | %-10.4g  %-6.3f", d(o["validation"]["rmse"]), d(o["validation"]["nrmse"]));
    std::cout << "\n";
  }
  std::cout << "worst:\n";
  for (const auto& o : j["joints"])
    for (const auto& w : o["worst"]) std::cout << "  " << w.get<std::string>() << "\n";
  if (!ext_not_scored.empty()) std::cout << "external torque estimate: not scored, " << ext_not_scored << "\n";
  if (ext) {
    std::cout << "external torque estimate (tau_ext_est) vs truth (" << ext->truth_source;
    if (ext->truth_source != "same log")
      std::cout << fmt(", offset %.4f s %s, q residual %.3g rad", ext->offset_s, ext->offset_found ? "found" : "given",
                       ext->q_rms_rad);
    std::cout << fmt("), %zu rows:\n", ext->rows);
    std::cout << "joint  rmse_Nm     max_abs_Nm" << (ext->has_band ? "  within_band" : "") << "\n";
    for (int jj : joints) {
      const auto u = static_cast<std::size_t>(jj);
      std::cout << fmt("J%-5d %-10.4g  %-10.4g", jj + 1, ext->rmse_Nm[u], ext->max_abs_Nm[u]);
      if (ext->has_band) std::cout << fmt("  %.2f %%", 100.0 * ext->within_band[u]);
      std::cout << "\n";
    }
  }
  return kExitOk;
}

}  // namespace ff::ffmodel
