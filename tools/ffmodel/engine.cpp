#include "tools/ffmodel/engine.hpp"

#include "tools/ffmodel/lab/rigid_body.hpp"

#include <algorithm>
#include <cmath>

namespace ff::ffmodel {

int exit_code(const LabError& e) {
  return e.kind == LabError::Kind::invalid_input ? kExitInvalid : kExitRuntime;
}

lablib::LogLoadOptions lablib::LogLoadOptions::from_args(const Args& a) {
  LogLoadOptions o;
  o.diff_window = a.get_int("diff-window", 15, 1, 100000);
  if (a.has("ddq-filter")) {
    const std::string v = a.get("ddq-filter");
    if (v == "auto") {
      o.ddq_mode = lab::DdqFilter::Mode::automatic;
    } else if (v == "off") {
      o.ddq_mode = lab::DdqFilter::Mode::off;
    } else {
      const std::vector<double> hz = parse_number_list("ddq-filter", v);
      if (hz.size() != 1 || !(hz[0] > 0.0))
        throw CliError(kExitInvalid, "--ddq-filter expects auto, off or a cut-off in Hz > 0, got '" + v + "'");
      o.ddq_mode = lab::DdqFilter::Mode::fixed;
      o.ddq_cutoff_Hz = hz[0];
    }
  }
  o.skip_bad_rows = a.flag("skip-bad-rows");
  o.include_teach = a.flag("include-teach");
  return o;
}

log::Log load_log(const std::string& path, const model::Model& m, const LogLoadOptions& options, ModeExclusion* excluded) {
  return unwrap(lablib::read_log(path, m, options, excluded));
}

FitValidationLogs fit_validation_logs(const Args& a, const model::Model& m, const LogLoadOptions& options) {
  FitValidationLogs out;
  // A time split derives ddq within each part (slice_log): the whole log's would be discarded.
  LogLoadOptions whole = options;
  whole.derive_ddq = a.has("validate");
  const log::Log full = load_log(a.get("log"), m, whole);
  if (a.has("validate")) {
    out.validation = load_log(a.get("validate"), m, options);
    if (out.validation.effort_kind != full.effort_kind)
      throw CliError(kExitInvalid, out.validation.file + ":1:1: the validation log's effort unit differs from " + full.file + "'s");
    out.described = "fitted on " + full.file + " (" + std::to_string(full.rows) + " rows), validated on " +
                    out.validation.file + " (" + std::to_string(out.validation.rows) + " rows)";
    out.fit = full;
    return out;
  }
  double f = 0.3;
  if (a.has("holdout")) {
    const std::vector<double> v = parse_number_list("holdout", a.get("holdout"));
    if (v.size() != 1 || !(v[0] > 0.0 && v[0] < 1.0))
      throw CliError(kExitInvalid, "--holdout expects a fraction in (0, 1), got '" + a.get("holdout") + "'");
    f = v[0];
  }
  const auto cut = static_cast<std::size_t>(std::floor((1.0 - f) * static_cast<double>(full.rows)));
  if (cut < 100 || full.rows - cut < 100)
    throw CliError(kExitInvalid, full.file + ": " + std::to_string(full.rows) + " rows: too few to split " +
                                     fmt("%.0f/%.0f %%", 100 * (1 - f), 100 * f));
  const bool keep_ddq = log_file_has_ddq(full.file);
  out.fit = slice_log(full, 0, cut, keep_ddq, options.ddq_filter());
  out.validation = slice_log(full, cut, full.rows, keep_ddq, options.ddq_filter());
  // The log's own rest threshold (predict.hpp) holds for both parts.
  if (const auto it = full.meta.find(lablib::kRestThresholdMetaKey); it != full.meta.end())
    for (log::Log* part : {&out.fit, &out.validation}) part->meta[it->first] = it->second;
  out.described = fmt("time split: rows 1-%zu fitted (%.0f %%), rows %zu-%zu validate", cut, 100 * (1 - f), cut + 1, full.rows);
  return out;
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
