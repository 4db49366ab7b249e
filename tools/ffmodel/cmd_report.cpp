// ffmodel report --config C --log L --out report.html [--history DIR]: one self-contained HTML
// file (inline SVG, no script, no network).
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"
#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/output.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>

namespace ff::ffmodel {

namespace {
constexpr const char* kHelp =
    "usage: ffmodel report --config C --log L --out report.html [--history DIR] [--joints LIST]\n"
    "                      [--diff-window N] [--ddq-filter auto|off|HZ] [--skip-bad-rows]\n"
    "One self-contained HTML file (inline SVG, no JavaScript, no network): per joint measured vs model\n"
    "over time (decimated to about 2000 points), the residual against velocity, position and temperature\n"
    "(if logged) with binned means, the diagnose candidate ranking, and the rmse of every revision\n"
    "recorded in the history directory (add, identify and fit write them) -- watch the error fall -- with\n"
    "fit's revision table (every change it tried, kept or reverted, train/validation rmse per joint).\n"
    "Plot element ids: plot-time-jN, plot-velocity-jN, plot-position-jN, plot-temperature-jN,\n"
    "candidates-jN, history, fit-revisions-R (R = the revision fit recorded).\n";

std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else if (c == '"') o += "&quot;";
    else o += c;
  }
  return o;
}

struct Series {
  std::vector<double> x, y;
  std::string color;
  bool line = true;
  std::string label;
};

// A plot with axes, ticks and a legend. W x H pixels.
std::string svg_plot(const std::string& id, const std::string& title, const std::vector<Series>& series,
                     const std::string& xlabel, const std::string& ylabel) {
  const double W = 560, H = 260, L = 60, R = 10, T = 24, B = 40;
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const auto& s : series)
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]);
      y1 = std::max(y1, s.y[i]);
    }
  if (!std::isfinite(x0)) x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  if (x1 <= x0) x1 = x0 + 1;
  if (y1 <= y0) y1 = y0 + 1;
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad;
  y1 += pad;
  auto px = [&](double x) { return L + (x - x0) / (x1 - x0) * (W - L - R); };
  auto py = [&](double y) { return H - B - (y - y0) / (y1 - y0) * (H - T - B); };
  std::string s = fmt("<svg id=\"%s\" xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" "
                      "viewBox=\"0 0 %.0f %.0f\" style=\"background:#fff;border:1px solid #ccc\">",
                      id.c_str(), W, H, W, H);
  s += fmt("<text x=\"%.0f\" y=\"16\" font-size=\"13\" font-family=\"sans-serif\">%s</text>", L, esc(title).c_str());
  s += fmt("<rect x=\"%.0f\" y=\"%.0f\" width=\"%.0f\" height=\"%.0f\" fill=\"none\" stroke=\"#888\"/>", L, T, W - L - R, H - T - B);
  for (int k = 0; k <= 4; ++k) {
    const double xv = x0 + (x1 - x0) * k / 4, yv = y0 + (y1 - y0) * k / 4;
    s += fmt("<text x=\"%.1f\" y=\"%.0f\" font-size=\"10\" text-anchor=\"middle\" font-family=\"sans-serif\">%.3g</text>",
             px(xv), H - B + 14, xv);
    s += fmt("<text x=\"%.0f\" y=\"%.1f\" font-size=\"10\" text-anchor=\"end\" font-family=\"sans-serif\">%.3g</text>", L - 4,
             py(yv) + 3, yv);
    s += fmt("<line x1=\"%.0f\" x2=\"%.0f\" y1=\"%.1f\" y2=\"%.1f\" stroke=\"#eee\"/>", L, W - R, py(yv), py(yv));
  }
  s += fmt("<text x=\"%.0f\" y=\"%.0f\" font-size=\"11\" text-anchor=\"middle\" font-family=\"sans-serif\">%s</text>",
           (L + W - R) / 2, H - 6, esc(xlabel).c_str());
  s += fmt("<text x=\"12\" y=\"%.0f\" font-size=\"11\" text-anchor=\"middle\" font-family=\"sans-serif\" "
           "transform=\"rotate(-90 12 %.0f)\">%s</text>",
           (T + H - B) / 2, (T + H - B) / 2, esc(ylabel).c_str());
  int li = 0;
  for (const auto& se : series) {
    if (se.line) {
      std::string pts;
      for (std::size_t i = 0; i < se.x.size(); ++i)
        if (std::isfinite(se.x[i]) && std::isfinite(se.y[i])) pts += fmt("%.1f,%.1f ", px(se.x[i]), py(se.y[i]));
      s += "<polyline fill=\"none\" stroke=\"" + se.color + "\" stroke-width=\"1.2\" points=\"" + pts + "\"/>";
    } else {
      for (std::size_t i = 0; i < se.x.size(); ++i)
        if (std::isfinite(se.x[i]) && std::isfinite(se.y[i]))
          s += fmt("<circle cx=\"%.1f\" cy=\"%.1f\" r=\"1.3\" fill=\"%s\" fill-opacity=\"0.5\"/>", px(se.x[i]), py(se.y[i]),
                   se.color.c_str());
    }
    if (!se.label.empty()) {
      s += fmt("<rect x=\"%.0f\" y=\"%d\" width=\"10\" height=\"3\" fill=\"%s\"/>", W - R - 150, 30 + 13 * li, se.color.c_str());
      s += fmt("<text x=\"%.0f\" y=\"%d\" font-size=\"10\" font-family=\"sans-serif\">%s</text>", W - R - 136, 34 + 13 * li,
               esc(se.label).c_str());
      ++li;
    }
  }
  return s + "</svg>\n";
}

std::vector<std::size_t> decimate(std::size_t n, std::size_t target) {
  std::vector<std::size_t> idx;
  const std::size_t step = std::max<std::size_t>(1, n / std::max<std::size_t>(1, target));
  for (std::size_t i = 0; i < n; i += step) idx.push_back(i);
  return idx;
}

Series scatter(const std::vector<double>& x, const std::vector<double>& y, const std::vector<std::uint8_t>& mask,
               const std::string& color, const std::string& label) {
  Series s;
  s.color = color;
  s.line = false;
  s.label = label;
  std::vector<std::size_t> use;
  for (std::size_t i = 0; i < x.size(); ++i)
    if (mask[i]) use.push_back(i);
  for (std::size_t k : decimate(use.size(), 2000)) {
    s.x.push_back(x[use[k]]);
    s.y.push_back(y[use[k]]);
  }
  return s;
}

Series bin_means(const std::vector<lab::Bin>& bins) {
  Series s;
  s.color = "#d62728";
  s.label = "binned mean";
  for (const auto& b : bins)
    if (b.count > 0) {
      s.x.push_back(0.5 * (b.lo + b.hi));
      s.y.push_back(b.mean_residual);
    }
  return s;
}

}  // namespace

int cmd_report(int argc, char** argv, int first) {
  const Args a = parse_args(argc, argv, first, {"config", "log", "out", "history", "joints", "diff-window", "ddq-filter"}, {"skip-bad-rows", "include-teach"});
  if (a.help) {
    std::cout << kHelp;
    return kExitOk;
  }
  const LoadedRobot r = load_robot(a.get("config"));
  const std::string out = a.get("out");
  const LogLoadOptions lo = LogLoadOptions::from_args(a);
  const log::Log lg = load_log(a.get("log"), r.model, lo);
  const std::vector<int> joints = parse_joints(a.get_or("joints", "all"), r.model.joints());
  const Prediction p = predict(r.model, lg);
  const auto diag = diagnose(r.model, lg, p, joints).joints;
  const std::string unit(log::effort_unit(lg.effort_kind));
  const std::string hist = history_dir(a, out);
  const std::vector<Json> revisions = std::filesystem::exists(hist) ? read_history(hist) : std::vector<Json>{};

  std::string h = "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>ffmodel report: " + esc(r.model.name()) +
                  "</title>\n<style>body{font-family:sans-serif;margin:20px;color:#222}table{border-collapse:collapse;"
                  "font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px}h2{margin-top:28px}.plots{display:flex;"
                  "flex-wrap:wrap;gap:8px}</style></head><body>\n";
  h += "<h1>ffmodel report</h1>\n<p>model <b>" + esc(r.model.name()) + "</b> (" + esc(a.get("config")) + ") on log <b>" +
       esc(lg.file) + "</b>: " + std::to_string(lg.rows) + " rows, effort in " + unit +
       ". Residual = measured - model; samples with |dq| below the rest threshold are excluded from scores.</p>\n";
  // Summary table.
  h += "<table id=\"summary\"><tr><th>joint</th><th>rmse [" + unit + "]</th><th>noise</th><th>rmse/noise</th><th>white</th>"
       "<th>status</th><th>top candidate</th><th>explained</th></tr>\n";
  for (const auto& d : diag) {
    const std::string top = d.candidates.empty() ? "-" : d.candidates[0].effect;
    h += fmt("<tr><td>J%d</td><td>%.4g</td><td>%.4g</td><td>%.2f</td><td>%s</td><td>%s</td><td>%s</td><td>%.3f</td></tr>\n",
             d.joint0 + 1, d.score.moving.rmse, d.score.noise.sigma,
             d.score.noise.sigma > 0 ? d.score.moving.rmse / d.score.noise.sigma : 0.0, d.score.whiteness.white ? "yes" : "no",
             d.at_noise_floor ? "at_noise_floor" : "model_incomplete", top.c_str(),
             d.candidates.empty() ? 0.0 : d.candidates[0].explained);
  }
  h += "</table>\n";
  // History.
  h += "<h2>Revisions (watch the error fall)</h2>\n";
  if (revisions.empty()) {
    h += "<p>No revisions in " + esc(hist) + " (add and identify record them).</p>\n";
    h += svg_plot("history", "rmse per revision (none recorded)", {}, "revision", "rmse [" + unit + "]");
  } else {
    std::vector<Series> ss;
    const char* colors[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"};
    for (int j : joints) {
      Series s;
      s.color = colors[j % 8];
      s.label = "J" + std::to_string(j + 1);
      for (std::size_t k = 0; k < revisions.size(); ++k) {
        const Json& rv = revisions[k];
        if (k == 0 && rv["rmse_before"].size() > static_cast<std::size_t>(j) && rv["rmse_before"][j].is_number()) {
          s.x.push_back(0);
          s.y.push_back(rv["rmse_before"][j].get<double>());
        }
        if (rv["rmse"].size() > static_cast<std::size_t>(j) && rv["rmse"][j].is_number()) {
          s.x.push_back(rv["revision"].get<double>());
          s.y.push_back(rv["rmse"][j].get<double>());
        }
      }
      ss.push_back(s);
    }
    h += svg_plot("history", "rmse per joint by revision (0 = before the first)", ss, "revision", "rmse");
    h += "<table><tr><th>rev</th><th>time</th><th>command</th></tr>\n";
    for (const auto& rv : revisions)
      h += "<tr><td>" + std::to_string(rv["revision"].get<int>()) + "</td><td>" + esc(rv["time_utc"].get<std::string>()) +
           "</td><td>" + esc(rv["command"].get<std::string>()) + "</td></tr>\n";
    h += "</table>\n";
    // fit's revision table (every change it tried, kept or reverted, with the rmse per joint).
    for (const auto& rv : revisions) {
      if (!rv.contains("fit")) continue;
      const int rn = rv["revision"].get<int>();
      h += "<h3>Revision " + std::to_string(rn) + ": fit</h3>\n<table id=\"fit-revisions-" + std::to_string(rn) +
           "\"><tr><th>round</th><th>effect</th><th>joints</th><th>params</th><th>kept</th><th>reason</th>"
           "<th>joint</th><th>train rmse before</th><th>after</th><th>validation rmse before</th><th>after</th></tr>\n";
      auto v = [](const Json& x) { return x.is_number() ? fmt("%.4g", x.get<double>()) : std::string("-"); };
      for (const auto& f : rv["fit"]) {
        std::string params, fjoints;
        for (const auto& [k, x] : f["params"].items()) params += k + "=" + v(x) + " ";
        for (const auto& jn : f["joints"]) fjoints += (fjoints.empty() ? "" : ",") + std::to_string(jn.get<int>());
        const std::size_t rows = std::max<std::size_t>(1, f["per_joint"].size());
        std::string head = fmt("<td rowspan=\"%zu\">%d</td><td rowspan=\"%zu\">", rows, f["round"].get<int>(), rows) +
                           esc(f["effect"].get<std::string>()) + fmt("</td><td rowspan=\"%zu\">", rows) + esc(fjoints) +
                           fmt("</td><td rowspan=\"%zu\">", rows) + esc(params) +
                           fmt("</td><td rowspan=\"%zu\">%s</td><td rowspan=\"%zu\">", rows,
                               f["accepted"].get<bool>() ? "yes" : "no", rows) +
                           esc(f["reason"].get<std::string>()) + "</td>";
        if (f["per_joint"].empty()) h += "<tr>" + head + "<td>-</td><td></td><td></td><td></td><td></td></tr>\n";
        bool first_row = true;
        for (const auto& pj : f["per_joint"]) {
          h += "<tr>" + (first_row ? head : std::string()) +
               fmt("<td>J%d</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td></tr>\n", pj["joint"].get<int>(),
                   v(pj["train_before"]).c_str(), v(pj["train_after"]).c_str(), v(pj["val_before"]).c_str(),
                   v(pj["val_after"]).c_str());
          first_row = false;
        }
      }
      h += "</table>\n";
    }
  }
  for (const auto& d : diag) {
    const int j = d.joint0;
    const auto ju = static_cast<std::size_t>(j);
    const std::string js = std::to_string(j + 1);
    h += "<h2>Joint " + js + "</h2>\n<div class=\"plots\">\n";
    Series meas, model;
    meas.color = "#1f77b4";
    meas.label = "measured";
    model.color = "#ff7f0e";
    model.label = "model";
    for (std::size_t k : decimate(lg.rows, 2000)) {
      meas.x.push_back(lg.t_s[k]);
      meas.y.push_back(lg.effort[ju][k]);
      model.x.push_back(lg.t_s[k]);
      model.y.push_back(p.predicted[ju][k]);
    }
    h += svg_plot("plot-time-j" + js, "J" + js + ": measured vs model", {meas, model}, "t [s]", "effort [" + unit + "]");
    const auto& res = p.residual[ju];
    const auto& mv = p.moving[ju];
    auto resid_plot = [&](const std::string& kind, const std::vector<double>& x, const std::string& xl) {
      const auto bins = lab::bin_residual(x, res, lg.effort[ju], 12, lab::BinSpacing::equal_width, mv);
      h += svg_plot("plot-" + kind + "-j" + js, "J" + js + ": residual vs " + kind,
                    {scatter(x, res, mv, "#1f77b4", "residual"), bin_means(bins)}, xl, "residual [" + unit + "]");
    };
    resid_plot("velocity", lg.dq_rad_s[ju], "dq [rad/s]");
    resid_plot("position", lg.q_rad[ju], "q [rad]");
    if (lg.has_temp()) resid_plot("temperature", lg.temp_C[ju], "T [C]");
    h += "</div>\n";
    h += "<table id=\"candidates-j" + js + "\"><tr><th>candidate</th><th>explained (held-out)</th><th>rmse after</th>"
         "<th>claimed</th><th>params</th><th>why</th></tr>\n";
    for (const auto& c : d.candidates) {
      std::string params;
      for (const auto& [k, v] : c.params) params += k + "=" + fmt("%.4g", v) + " ";
      h += fmt("<tr><td>%s</td><td>%.3f</td><td>%.4g</td><td>%s</td><td>", esc(c.effect).c_str(), c.explained,
               c.rmse_after, c.claimed ? "yes" : "") +
           esc(params) + "</td><td>" + esc(c.why) + "</td></tr>\n";
    }
    h += "</table>\n";
    for (const auto& am : d.ambiguous) {
      std::string names;
      for (const auto& e : am.effects) names += (names.empty() ? "" : " / ") + e;
      h += "<p>ambiguous: " + esc(names) + ": " + esc(am.reason) + "</p>\n";
    }
  }
  h += "</body></html>\n";
  std::ofstream f(out, std::ios::binary | std::ios::trunc);
  if (!f) throw CliError(kExitRuntime, out + ": cannot write");
  f << h;
  if (!f) throw CliError(kExitRuntime, out + ": write failed");
  std::cout << "wrote " << out << " (" << h.size() << " bytes, " << diag.size() << " joints, " << revisions.size()
            << " revisions)\n";
  return kExitOk;
}

}  // namespace ff::ffmodel
