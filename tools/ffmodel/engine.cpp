#include "tools/ffmodel/engine.hpp"

#include <algorithm>

namespace ff::ffmodel {

int exit_code(const LabError& e) {
  return e.kind == LabError::Kind::invalid_input ? kExitInvalid : kExitRuntime;
}

lablib::LogLoadOptions lablib::LogLoadOptions::from_args(const Args& a) {
  LogLoadOptions o;
  o.diff_window = a.get_int("diff-window", 15, 1, 100000);
  o.skip_bad_rows = a.flag("skip-bad-rows");
  o.include_teach = a.flag("include-teach");
  return o;
}

log::Log load_log(const std::string& path, const model::Model& m, const LogLoadOptions& options, ModeExclusion* excluded) {
  return unwrap(lablib::read_log(path, m, options, excluded));
}

Json mode_exclusion_json(const ModeExclusion& e) {
  Json ex = Json::object();
  for (const auto& [mode, rows] : e.excluded) ex[mode] = rows;
  Json why = Json::array();
  for (const char* mname : lablib::kHandModes) why.push_back(std::string(mname) + ": a hand acts (its torque is not the model's)");
  return {{"mode_column", e.has_mode}, {"rows_read", e.rows_read}, {"rows_scored", e.rows_kept},
          {"excluded", ex}, {"include_teach", e.include_teach}, {"why", e.has_mode ? why : Json::array()}};
}

Prediction predict(const model::Model& m, const log::Log& lg) { return unwrap(lablib::predict(m, lg)); }

Diagnosis diagnose(const model::Model& m, const log::Log& lg, const Prediction& p, const std::vector<int>& joints0,
                   const DiagnoseOptions& options) {
  return unwrap(lablib::diagnose_joints(m, lg, p, joints0, options));
}

AddResult add_effect(const model::Model& m, const log::Log& lg, const std::string& effect,
                     const std::vector<int>& joints0, const AddOptions& options) {
  return unwrap(lablib::add_effect(m, lg, effect, joints0, options));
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
