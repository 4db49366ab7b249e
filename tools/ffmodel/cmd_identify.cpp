// ffmodel identify --config C --log L --out C2: paper 000 II.D friction identification.
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"
#include "tools/ffmodel/config_write.hpp"
#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/output.hpp"

#include <cmath>
#include <filesystem>
#include <iostream>
#include <limits>

namespace ff::ffmodel {

namespace {
constexpr const char* kHelp =
    "usage: ffmodel identify --config C --log L --out C2 [--in-place] [--history DIR] [--bin-width-K W]\n"
    "                        [--min-samples N] [--diff-window N] [--skip-bad-rows] [--json]\n"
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
    "ffmodel-history/). Kt calibration from static holds with a known payload (thesis 001 eq. 6.4) is not\n"
    "implemented yet.\n";

struct SetFit {
  model::FrictionSet set;
  std::size_t n = 0;
  double rmse_table_units = 0.0;
};
}  // namespace

int cmd_identify(int argc, char** argv, int first) {
  const Args a = parse_args(argc, argv, first,
                            {"config", "log", "out", "history", "bin-width-K", "min-samples", "diff-window", "joints"},
                            {"json", "in-place", "skip-bad-rows"});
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
  const model::Model& m = r.model;
  const int n = m.joints();
  LogLoadOptions lo;
  lo.diff_window = a.get_int("diff-window", 15, 1, 100000);
  lo.skip_bad_rows = a.flag("skip-bad-rows");
  const log::Log lg = load_log(a.get("log"), m, lo);
  const std::vector<int> joints = parse_joints(a.get_or("joints", "all"), n);
  const double width = a.has("bin-width-K") ? parse_number_list("bin-width-K", a.get("bin-width-K")).at(0) : 5.0;
  if (!(width > 0)) throw CliError(kExitInvalid, "--bin-width-K must be > 0");
  const int min_samples = a.get_int("min-samples", 2000, 10, 100000000);
  const Prediction p = predict(m, lg);

  model::Model fitted = m;
  ConfigEdit edit;
  edit.joints.resize(static_cast<std::size_t>(n));
  Json jj = Json::array();
  for (int j : joints) {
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
      JointEdit je;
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
    rb.push_back(score_joint(lg, p, j).moving.rmse);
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
  j["kt_calibration"] = "not implemented";
  if (a.flag("json")) {
    print_json(j);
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
