// ffmodel diagnose --config C --log L [--joints 1,4,6] [--diff-window N] [--skip-bad-rows] [--json]
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"
#include "tools/ffmodel/engine.hpp"

#include <iostream>

namespace ff::ffmodel {

namespace {
constexpr const char* kHelp =
    "usage: ffmodel diagnose --config C --log L [--joints 1,4,6] [--diff-window N] [--skip-bad-rows] [--json]\n"
    "Per joint: status at_noise_floor (rest-excluded rmse <= 1.3 x the noise estimated from the log AND\n"
    "the residual is white at 99.9 %) or model_incomplete, and the candidates: every vocabulary effect the\n"
    "joint's model lacks (coulomb/viscous/velocity_poly only when the friction table has no such term),\n"
    "plus the arm-level payload, ranked by the fraction of the residual's sum of squares each explains on\n"
    "HELD-OUT data: 5 contiguous time blocks, each scored with a fit on the other 4; the joint's existing\n"
    "linear friction parameters are re-fitted with every candidate, and 'explained' is what the candidate\n"
    "adds on top of that re-fit. Shape parameters (coulomb smoothing b, stribeck vs and exponent, ripple\n"
    "period, Dahl sigma/fc) are chosen by a grid search inside the training folds; linear parameters by\n"
    "least squares (bounded where the catalogue requires >= 0). Samples at rest are excluded (see compare).\n"
    "A candidate is claimed when explained >= 0.03 and the joint is not at the noise floor.\n"
    "ambiguous: claimed candidates with near-equal held-out scores (within 10 %) or near-collinear\n"
    "parameters (|correlation| > 0.95), also against the existing friction parameters.\n";
}

int cmd_diagnose(int argc, char** argv, int first) {
  const Args a = parse_args(argc, argv, first, {"config", "log", "joints", "diff-window"}, {"json", "skip-bad-rows", "include-teach"});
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
  const auto d = diagnose(r.model, lg, p, joints);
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
    int shown = 0;
    for (const auto& c : o["candidates"]) {
      if (shown++ >= 5) break;
      std::string params;
      for (auto it = c["params"].begin(); it != c["params"].end(); ++it)
        params += " " + it.key() + "=" + (it.value().is_number() ? fmt("%.4g", it.value().get<double>()) : "null");
      std::cout << fmt("  %s %-20s explained %6.3f  rmse_after %.4g%s\n", c["claimed"].get<bool>() ? "*" : " ",
                       c["effect"].get<std::string>().c_str(), dv(c["explained"]), dv(c["rmse_after"]), params.c_str());
      if (c["claimed"].get<bool>()) std::cout << "      why: " << c["why"].get<std::string>() << "\n";
    }
    for (const auto& am : o["ambiguous"]) {
      std::string names;
      for (const auto& e : am["effects"]) names += (names.empty() ? "" : " / ") + e.get<std::string>();
      std::cout << "  ambiguous: " << names << ": " << am["reason"].get<std::string>() << "\n";
    }
  }
  std::cout << "(* = claimed: held-out explained >= 0.03 and not at the noise floor)\n";
  return kExitOk;
}

}  // namespace ff::ffmodel
