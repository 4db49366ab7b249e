// ffmodel diagnose --config C --log L [--joints 1,4,6] [--diff-window N] [--skip-bad-rows] [--json]
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"
#include "tools/ffmodel/engine.hpp"

#include <cmath>
#include <iostream>

namespace ff::ffmodel {

namespace {
constexpr const char* kHelp =
    "usage: ffmodel diagnose --config C --log L [--joints 1,4,6] [--rated-payload-kg M] [--diff-window N]\n"
    "                        [--ddq-filter auto|off|HZ] [--skip-bad-rows] [--json]\n"
    "Per joint: status at_noise_floor (rest-excluded rmse <= 1.3 x the noise estimated from the log AND\n"
    "the residual is white at 99.9 %) or model_incomplete, and the candidates: every vocabulary effect the\n"
    "joint's model lacks (coulomb/viscous/velocity_poly only when the friction table has no such term),\n"
    "plus the arm-level payload, ranked by the fraction of the residual's sum of squares each explains on\n"
    "HELD-OUT data: 5 contiguous time blocks, each scored with a fit on the other 4; the joint's existing\n"
    "linear friction parameters are re-fitted with every candidate, and 'explained' is what the candidate\n"
    "adds on top of that re-fit. Shape parameters (coulomb smoothing b, stribeck vs and exponent, ripple\n"
    "period, Dahl sigma/fc) are chosen by a grid search inside the training folds; linear parameters by\n"
    "least squares (bounded where the catalogue requires >= 0). Samples at rest are excluded (see compare).\n"
    "A candidate is claimed when explained >= 0.03, the joint is not at the noise floor and its fit is inside the\n"
    "physical bounds (docs/lab-effects.md: payload mass <= 3 x the rated payload (--rated-payload-kg, else 15 %\n"
    "of the arm's link mass), COM within 0.5 m of the flange, effective inertia positive over the log, Stribeck\n"
    "extra <= 3 fc, load_friction mu <= 0.5, Kt ratio in [0.5, 2], ...); outside them it is listed as rejected\n"
    "with the bound. hysteresis is scored as REPLACING the joint's Coulomb term; torque_constant scales only what\n"
    "is converted through Kt (a friction table in A stays). The payload is one fit over every moving joint,\n"
    "claimed only when it explains each joint it loads (refuted otherwise). position_ripple: period searched\n"
    "continuously from 1.25 repeats in the travel, claimed only when it beats a smooth (quadratic) function of the\n"
    "angle. Joints with fewer than 200 moving rows per held-out block are not scored (not_scored).\n"
    "ambiguous: claimed candidates with near-equal held-out scores (within 10 %) or near-collinear\n"
    "parameters (|correlation| > 0.95), also against the existing friction parameters.\n";
}

int cmd_diagnose(int argc, char** argv, int first) {
  const Args a = parse_args(argc, argv, first, {"config", "log", "joints", "diff-window", "ddq-filter", "rated-payload-kg"},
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
  if (stderr_is_tty()) std::cerr << "predicting and fitting candidates on " << lg.rows << " rows...\n";
  const Prediction p = predict(r.model, lg);
  DiagnoseOptions dopt;
  if (a.has("rated-payload-kg")) {
    const auto v = parse_number_list("rated-payload-kg", a.get("rated-payload-kg"));
    if (v.size() != 1 || !(v[0] > 0.0) || !std::isfinite(v[0]))
      throw CliError(kExitInvalid, "--rated-payload-kg takes one positive number");
    dopt.rated_payload_kg = v[0];
  }
  const auto d = diagnose(r.model, lg, p, joints, dopt);
  Json j = diagnose_json(lg, d);
  j["mode_exclusion"] = mode_exclusion_json(ex);
  if (a.flag("json")) {
    print_json(j);
    return kExitOk;
  }
  const std::string unit = j["effort_unit"];
  std::cout << mode_exclusion_text(ex) << "\n";
  for (const auto& o : j["joints"]) {
    auto dv = [](const Json& x) { return x.is_number() ? x.get<double>() : std::nan(""); };
    std::cout << fmt("joint %d: %s (rmse %.4g %s, noise %.4g, ratio %.2f, white %s, %zu at rest excluded)\n",
                     o["joint"].get<int>(), o["status"].get<std::string>().c_str(), dv(o["rmse"]), unit.c_str(),
                     dv(o["noise"]), dv(o["rmse_over_noise"]), o["whiteness"]["white"].get<bool>() ? "yes" : "no",
                     o["excluded_at_rest"].get<std::size_t>());
    if (o.contains("not_scored")) std::cout << "  not scored: " << o["not_scored"].get<std::string>() << "\n";
    int shown = 0;
    for (const auto& c : o["candidates"]) {
      if (shown++ >= 6) break;
      std::string params;
      for (auto it = c["params"].begin(); it != c["params"].end(); ++it)
        params += " " + it.key() + "=" + (it.value().is_number() ? fmt("%.4g", it.value().get<double>()) : "null");
      const char* mark = c["claimed"].get<bool>() ? "*" : (c["rejected"].get<bool>() ? "x" : " ");
      std::cout << fmt("  %s %-20s explained %6.3f  rmse_after %.4g%s\n", mark, c["effect"].get<std::string>().c_str(),
                       dv(c["explained"]), dv(c["rmse_after"]), params.c_str());
      if (c["claimed"].get<bool>()) std::cout << "      why: " << c["why"].get<std::string>() << "\n";
      if (!c["meaning"].get<std::string>().empty() && (c["claimed"].get<bool>() || c["rejected"].get<bool>()))
        std::cout << "      means: " << c["meaning"].get<std::string>() << "\n";
      if (!c["bound"].get<std::string>().empty() && (c["rejected"].get<bool>() || c["explained"].get<double>() >= kClaimExplained))
        std::cout << "      " << c["bound"].get<std::string>() << "\n";
    }
    for (const auto& am : o["ambiguous"]) {
      std::string names;
      for (const auto& e : am["effects"]) names += (names.empty() ? "" : " / ") + e.get<std::string>();
      std::cout << "  ambiguous: " << names << ": " << am["reason"].get<std::string>() << "\n";
    }
  }
  if (j["payload"]["tried"].get<bool>())
    std::cout << "payload (arm level, " << fmt("rated %.3g kg%s", j["rated_payload_kg"].get<double>(),
                                             j["rated_payload_estimated"].get<bool>() ? " estimated as 15 % of the arm's mass; --rated-payload-kg to set" : "")
              << "): " << j["payload"]["reason"].get<std::string>() << "\n";
  std::cout << "(* = claimed: held-out explained >= 0.03, not at the noise floor, inside the physical bounds;\n"
               "   x = rejected: its best fit breaks a physical bound)\n";
  return kExitOk;
}

}  // namespace ff::ffmodel
