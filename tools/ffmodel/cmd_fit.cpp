// ffmodel fit --config C --log L [--validate L2 | --holdout F] --out C2: the lab's loop in one
// command (tools/ffmodel/lab/fit.hpp).
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"
#include "tools/ffmodel/config_write.hpp"
#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/lab/fit.hpp"
#include "tools/ffmodel/lab/rigid_body.hpp"
#include "tools/ffmodel/output.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>

namespace ff::ffmodel {

namespace {
constexpr const char* kHelp =
    "usage: ffmodel fit --config C --log L [--validate L2 | --holdout F] --out C2 [--in-place] [--history DIR]\n"
    "                   [--max-rounds N] [--rated-payload-kg M] [--no-rigid-body] [--diff-window N]\n"
    "                   [--ddq-filter auto|off|HZ] [--rigid-first] [--rigid-inertia] [--skip-bad-rows]\n"
    "                   [--include-teach] [--json]\n"
    "The model lab's loop in one command. Fits on the first 1-F of L's rows (F = --holdout, default 0.3) and\n"
    "decides on the last F, or fits on all of L and decides on L2 (--validate). Each round: diagnose the\n"
    "training rows; per joint, add the first claimed candidate (held-out explained >= 0.03, not at the noise\n"
    "floor, inside the physical bounds; see diagnose) whose fit lowers that joint's validation rmse; the\n"
    "arm-level payload (or, when a joint refutes it, the payload without that joint plus that joint's Kt or\n"
    "offset) is kept instead when it lowers the validation error more than the joint-level changes together.\n"
    "Beside a joint's candidates, a joint that has effects gets refit_friction: its existing friction re-fitted\n"
    "as a whole (table fc, the effects' linear terms, a Stribeck term's velocity and exponent; fv, fb, ft kept),\n"
    "proposed when it explains >= 0.03 of the held-out residual and stays inside the bounds.\n"
    "A change that raises the validation rmse of any joint it changes, or lowers none, is reverted and listed\n"
    "with the reason. When no vocabulary effect is left and a joint is above its noise floor, the rigid-body\n"
    "identification (identify --rigid-body defaults) is tried once on the same terms (--no-rigid-body: not);\n"
    "--rigid-first tries it also before the first vocabulary effect, --rigid-inertia fits it with identify's\n"
    "--inertia (a signed inertia term per joint).\n"
    "Stops when every moving joint is at its noise floor, when no change lowers the validation error, or\n"
    "after N rounds (--max-rounds, default 8). Prints the revision table (round, effect, joint, params,\n"
    "train and validation rmse per joint before -> after), writes C2 by splicing the kept changes into C\n"
    "(as add does) and records one revision, the table included, in --history DIR (report shows it).\n"
    "Exit codes: 0 ok (also when nothing was added: C2 is then C's text), 1 runtime failure, 2 invalid\n"
    "input, 3 refused (--out equal to --config without --in-place).\n";

}  // namespace

int cmd_fit(int argc, char** argv, int first) {
  const Args a = parse_args(argc, argv, first,
                            {"config", "log", "validate", "holdout", "out", "history", "max-rounds", "rated-payload-kg",
                             "diff-window", "ddq-filter"},
                            {"json", "in-place", "skip-bad-rows", "include-teach", "no-rigid-body", "rigid-inertia", "rigid-first"});
  if (a.help) {
    std::cout << kHelp;
    return kExitOk;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const std::string config = a.get("config"), out = a.get("out");
  (void)a.get("log");
  if (a.has("holdout") && a.has("validate"))
    throw CliError(kExitInvalid, "--holdout and --validate are two ways to choose the validation rows: give one");
  {
    std::error_code ec;
    if (!a.flag("in-place") && std::filesystem::weakly_canonical(config, ec) == std::filesystem::weakly_canonical(out, ec))
      throw CliError(kExitRefused, "refusing to overwrite the input config " + config +
                                       " (--out names the same file; pass --in-place to allow it)");
  }
  lablib::FitOptions fo;
  fo.max_rounds = a.get_int("max-rounds", fo.max_rounds, 1, 100);
  fo.rigid_body = !a.flag("no-rigid-body");
  fo.rigid.inertia = a.flag("rigid-inertia");
  fo.rigid_first = a.flag("rigid-first");
  if (a.has("rated-payload-kg")) {
    const auto v = parse_number_list("rated-payload-kg", a.get("rated-payload-kg"));
    if (v.size() != 1 || !(v[0] > 0.0)) throw CliError(kExitInvalid, "--rated-payload-kg takes one positive number");
    fo.rated_payload_kg = v[0];
  }
  const LoadedRobot r = load_robot(config);
  const model::Model& m = r.model;
  const int n = m.joints();
  const LogLoadOptions lo = LogLoadOptions::from_args(a);
  const FitValidationLogs logs = fit_validation_logs(a, m, lo);
  const log::Log& train = logs.fit;
  const log::Log& val = logs.validation;
  const std::string& split = logs.described;
  const double t_split = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (stderr_is_tty()) std::cerr << "fitting on " << train.rows << " rows, validating on " << val.rows << " rows...\n";
  const lablib::FitResult res = unwrap(lablib::fit_model(m, train, val, fo));

  const double t_fit = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // Splice the kept changes one after the other (each add's values go where add would put them).
  std::string text = r.text;
  for (const auto& s : res.steps) {
    if (s.add) {
      const AddResult& ar = *s.add;
      ConfigEdit edit;
      edit.joints.resize(static_cast<std::size_t>(n));
      for (int j : ar.joints0) {
        const auto ju = static_cast<std::size_t>(j);
        JointEdit je;
        if (!s.before.friction(j).table().sets.empty()) je.sets = ar.new_sets[ju];
        je.effect_params = ar.new_effect_params[ju];
        je.add_effect = ar.added_spec[ju];
        edit.joints[ju] = je;
      }
      edit.payload = ar.payload;
      text = apply_config_edit(text, config, edit);
    }
    if (s.rigid) text = write_rigid_body(text, config, s.before, *s.rigid);
  }
  write_config(config, out, a.flag("in-place"), text);
  // What was written is what was validated: the re-loaded C2 on the validation rows.
  const LoadedRobot written = load_robot(out);
  const Prediction pw = predict(written.model, val);
  std::vector<double> rw;
  for (int j = 0; j < n; ++j) {
    const JointScore s = score_joint(val, pw, j);
    rw.push_back(s.moving.n > 0 ? s.moving.rmse : std::nan(""));
    const double e = res.val_after[static_cast<std::size_t>(j)];
    if (std::isfinite(e) && !(std::abs(rw.back() - e) <= 1e-6 * std::max(1.0, std::abs(e))))
      throw CliError(kExitRuntime, fmt("internal error: the written %s scores %.6g on joint %d, the fitted model %.6g",
                                       out.c_str(), rw.back(), j + 1, e));
  }
  const std::string unit(log::effort_unit(train.effort_kind));
  const Json table = lablib::fit_revisions_json(res);
  const std::string rev = record_revision(history_dir(a, out), command_line(argc, argv), config, out, train.file, unit,
                                          res.val_before, rw, &table);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  int kept = 0;
  for (const auto& v : res.revisions) kept += v.accepted ? 1 : 0;
  Json j;
  j["split"] = split;
  j["effort_unit"] = unit;
  j["rounds"] = res.rounds;
  j["stop_reason"] = res.stop_reason;
  j["kept"] = kept;
  j["revisions"] = table;
  Json per = Json::array();
  for (int k = 0; k < n; ++k) {
    const auto ku = static_cast<std::size_t>(k);
    per.push_back({{"joint", k + 1}, {"noise_train", num(res.noise_train[ku])}, {"train_before", num(res.train_before[ku])},
                   {"train_after", num(res.train_after[ku])}, {"val_before", num(res.val_before[ku])},
                   {"val_after", num(rw[ku])}});
  }
  j["joints"] = per;
  j["out"] = out;
  j["revision_file"] = rev;
  j["seconds"] = num(seconds);
  if (a.flag("json")) {
    print_json(j);
    return kExitOk;
  }
  std::cout << "fit (" << split << ")\n" << lablib::fit_revisions_text(table, unit);
  std::cout << "Joint  noise      train rmse before -> after   validation rmse before -> after [" << unit << "]\n";
  for (int k = 0; k < n; ++k) {
    const auto ku = static_cast<std::size_t>(k);
    std::cout << fmt("J%-5d %-10.4g %10.4g -> %-10.4g        %10.4g -> %-10.4g\n", k + 1, res.noise_train[ku],
                     res.train_before[ku], res.train_after[ku], res.val_before[ku], rw[ku]);
  }
  std::cout << fmt("%d change(s) kept in %d round(s): %s; %.2f s (read and split %.2f, fit %.2f, write and check %.2f)\n",
                   kept, res.rounds, res.stop_reason.c_str(), seconds, t_split, t_fit - t_split, seconds - t_fit);
  std::cout << "written " << out << "; revision " << rev << "\n";
  return kExitOk;
}

}  // namespace ff::ffmodel
