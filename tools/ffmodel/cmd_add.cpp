// ffmodel add --config C --log L --effect NAME (--joint J | --joints all|LIST) --out C2 [--in-place] [--json]
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"
#include "tools/ffmodel/config_write.hpp"
#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/output.hpp"

#include <filesystem>

#include <iostream>

namespace ff::ffmodel {

namespace {
constexpr const char* kHelp =
    "usage: ffmodel add --config C --log L --effect NAME (--joint J | --joints all|1,4,6) --out C2\n"
    "                   [--in-place] [--history DIR] [--diff-window N] [--ddq-filter auto|off|HZ]\n"
    "                   [--skip-bad-rows] [--json]\n"
    "Adds one effect (joint-level: to each joint given, fitted per joint; arm-level payload: --joints all,\n"
    "one fit over every joint given) and fits its parameters TOGETHER with the joint's existing linear\n"
    "friction parameters (table fc, fv, fb, ft and linear effect parameters, re-fitted jointly; shape\n"
    "parameters by grid search), on the moving samples (rest excluded, see compare). Writes C2 by splicing\n"
    "the values into C's text (structure and comments kept; the effect goes under\n"
    "joints[J-1].friction.effects, a payload into the top-level payload). Prints rmse before/after.\n"
    "--out equal to --config is refused (exit 3) unless --in-place; the input is never overwritten\n"
    "otherwise. A revision (rmse per joint, command, time) is recorded in --history DIR (default: the\n"
    "directory of C2, ffmodel-history/).\n";
}

int cmd_add(int argc, char** argv, int first) {
  const Args a = parse_args(argc, argv, first,
                            {"config", "log", "effect", "joint", "joints", "out", "history", "diff-window", "ddq-filter"},
                            {"json", "in-place", "skip-bad-rows", "include-teach"});
  if (a.help) {
    std::cout << kHelp;
    return kExitOk;
  }
  const std::string config = a.get("config");
  const std::string out = a.get("out");
  if (a.has("joint") == a.has("joints")) throw CliError(kExitInvalid, "give exactly one of --joint J or --joints LIST|all");
  const LoadedRobot r = load_robot(config);
  const int n = r.model.joints();
  const std::vector<int> joints = parse_joints(a.has("joint") ? a.get("joint") : a.get("joints"), n);
  if (a.has("joint") && joints.size() != 1) throw CliError(kExitInvalid, "--joint takes one joint; use --joints for a list");
  const model::EffectInfo* info = model::find_effect(a.get("effect"));
  if (info && info->scope == model::EffectScope::arm && a.has("joint"))
    throw CliError(kExitInvalid, "'" + a.get("effect") + "' is an arm-level effect: use --joints all");
  {  // refuse early, before the work
    std::error_code ec;
    if (!a.flag("in-place") && std::filesystem::weakly_canonical(config, ec) == std::filesystem::weakly_canonical(out, ec))
      throw CliError(kExitRefused, "refusing to overwrite the input config " + config +
                                       " (--out names the same file; pass --in-place to allow it)");
  }
  const LogLoadOptions lo = LogLoadOptions::from_args(a);
  ModeExclusion ex;
  const log::Log lg = load_log(a.get("log"), r.model, lo, &ex);
  if (stderr_is_tty()) std::cerr << "fitting " << a.get("effect") << " on " << lg.rows << " rows...\n";
  const AddResult res = add_effect(r.model, lg, a.get("effect"), joints);

  ConfigEdit edit;
  edit.joints.resize(static_cast<std::size_t>(n));
  for (int j : joints) {
    JointEdit je;
    const auto ju = static_cast<std::size_t>(j);
    if (!r.model.friction(j).table().sets.empty()) je.sets = res.new_sets[ju];
    je.effect_params = res.new_effect_params[ju];
    je.add_effect = res.added_spec[ju];
    edit.joints[ju] = je;
  }
  edit.payload = res.payload;
  const std::string text = apply_config_edit(r.text, config, edit);
  write_config(config, out, a.flag("in-place"), text);

  // All joints before/after for the history.
  const Prediction before = predict(r.model, lg), after = predict(res.fitted, lg);
  std::vector<double> rb, ra;
  for (int j = 0; j < n; ++j) {
    rb.push_back(score_joint(lg, before, j).moving.rmse);
    ra.push_back(score_joint(lg, after, j).moving.rmse);
  }
  const std::string unit(log::effort_unit(lg.effort_kind));
  const std::string rev =
      record_revision(history_dir(a, out), command_line(argc, argv), config, out, lg.file, unit, rb, ra);

  Json j;
  j["effort_unit"] = unit;
  Json js = Json::array();
  for (int x : joints) js.push_back(x + 1);
  j["joints"] = js;
  j["effect"] = res.effect;
  Json params;
  for (const auto& [k, v] : res.params) params[k] = num(v);
  j["params"] = params;
  Json per = Json::array();
  for (std::size_t k = 0; k < joints.size(); ++k)
    per.push_back({{"joint", joints[k] + 1}, {"rmse_before", num(res.rmse_before[k])}, {"rmse_after", num(res.rmse_after[k])}});
  j["per_joint"] = per;
  if (joints.size() == 1) {
    j["joint"] = joints[0] + 1;
    j["rmse_before"] = num(res.rmse_before[0]);
    j["rmse_after"] = num(res.rmse_after[0]);
  }
  j["out"] = out;
  j["revision_file"] = rev;
  j["mode_exclusion"] = mode_exclusion_json(ex);
  if (a.flag("json")) {
    print_json(j);
    return kExitOk;
  }
  std::cout << mode_exclusion_text(ex) << "\n";
  std::cout << "added " << res.effect << " -> " << out << "\n  params:";
  for (const auto& [k, v] : res.params) std::cout << " " << k << "=" << fmt("%.6g", v);
  std::cout << "\n";
  for (std::size_t k = 0; k < joints.size(); ++k)
    std::cout << fmt("  joint %d: rmse %.4g -> %.4g %s\n", joints[k] + 1, res.rmse_before[k], res.rmse_after[k], unit.c_str());
  std::cout << "  revision: " << rev << "\n";
  return kExitOk;
}

}  // namespace ff::ffmodel
