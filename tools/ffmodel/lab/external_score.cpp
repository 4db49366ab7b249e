#include "tools/ffmodel/lab/external_score.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string_view>

namespace ff::ffmodel::lablib {

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> split(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t p = 0;
  while (true) {
    const std::size_t e = line.find(',', p);
    out.push_back(trim(line.substr(p, e == std::string_view::npos ? std::string_view::npos : e - p)));
    if (e == std::string_view::npos) break;
    p = e + 1;
  }
  return out;
}

std::string col(const char* stem, int j, const char* unit) { return stem + std::to_string(j) + unit; }

// Linear interpolation of y(t) at time x (t non-decreasing); false outside [t0, tN]. hint: the
// index of the last call (queries mostly ascend).
bool interp(const std::vector<double>& t, const std::vector<double>& y, double x, std::size_t& hint, double& out) {
  if (t.empty() || x < t.front() || x > t.back()) return false;
  if (hint >= t.size() || t[hint] > x)
    hint = static_cast<std::size_t>(std::upper_bound(t.begin(), t.end(), x) - t.begin()) - 1;
  while (hint + 1 < t.size() && t[hint + 1] <= x) ++hint;  // t[hint] <= x < t[hint + 1]
  if (hint + 1 >= t.size()) {
    out = y[hint];
    return true;
  }
  const double dt = t[hint + 1] - t[hint];
  const double a = dt > 0.0 ? (x - t[hint]) / dt : 0.0;
  out = y[hint] + a * (y[hint + 1] - y[hint]);
  return true;
}

// Per joint pointers to the columns `stem{j}unit` (nullptr where absent).
std::vector<const std::vector<double>*> per_joint(const NamedColumns& c, const char* stem, const char* unit, int joints) {
  std::vector<const std::vector<double>*> out;
  for (int j = 1; j <= joints; ++j) out.push_back(c.find(col(stem, j, unit)));
  return out;
}
int present(const std::vector<const std::vector<double>*>& v) {
  return static_cast<int>(std::count_if(v.begin(), v.end(), [](auto* p) { return p != nullptr; }));
}

}  // namespace

const std::vector<double>* NamedColumns::find(const std::string& name) const {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return &columns[i];
  return nullptr;
}

std::vector<std::string> header_names(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot open");
  std::string line;
  while (std::getline(f, line)) {
    const std::string_view l = trim(line);
    if (l.empty() || l.front() == '#') continue;
    std::vector<std::string> out;
    for (const auto& p : split(l)) out.emplace_back(p);
    return out;
  }
  throw std::runtime_error(path + ": no header line");
}

namespace {
bool header_has(const std::string& path, const char* stem) {
  const auto h = header_names(path);
  const std::string st(stem);
  return std::any_of(h.begin(), h.end(), [&](const std::string& c) {
    if (c.rfind(st, 0) != 0 || c.size() <= st.size() + 3 || c.compare(c.size() - 3, 3, "_Nm") != 0) return false;
    const std::string mid = c.substr(st.size(), c.size() - st.size() - 3);  // the joint number
    return !mid.empty() && std::all_of(mid.begin(), mid.end(), [](char ch) { return ch >= '0' && ch <= '9'; });
  });
}
}  // namespace

bool has_external_torque_estimate(const std::string& path) { return header_has(path, "tau_ext_est"); }
bool has_external_torque_truth(const std::string& path) { return header_has(path, "tau_ext"); }

NamedColumns read_named_columns(const std::string& path, const std::vector<std::string>& wanted, bool skip_bad_rows) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot open");
  NamedColumns out;
  std::vector<int> index;  // field index per found column
  std::size_t fields = 0;
  std::string line;
  std::size_t line_no = 0;
  bool header = false;
  while (std::getline(f, line)) {
    ++line_no;
    const std::string_view l = trim(line);
    if (l.empty() || l.front() == '#') continue;
    const auto parts = split(l);
    if (!header) {
      header = true;
      fields = parts.size();
      for (const auto& w : wanted) {
        const auto it = std::find(parts.begin(), parts.end(), std::string_view(w));
        if (it == parts.end()) continue;
        out.names.push_back(w);
        index.push_back(static_cast<int>(it - parts.begin()));
      }
      out.columns.resize(out.names.size());
      continue;
    }
    std::string bad;
    if (parts.size() != fields)
      bad = path + ":" + std::to_string(line_no) + ": " + std::to_string(parts.size()) + " fields, the header has " +
            std::to_string(fields);
    std::vector<double> row(index.size());
    for (std::size_t c = 0; c < index.size() && bad.empty(); ++c) {
      const std::string_view s = parts[static_cast<std::size_t>(index[c])];
      const auto r = std::from_chars(s.data(), s.data() + s.size(), row[c]);
      if (r.ec != std::errc() || r.ptr != s.data() + s.size() || !std::isfinite(row[c]))
        bad = path + ":" + std::to_string(line_no) + ": not a finite number in column '" + out.names[c] + "'";
    }
    if (!bad.empty()) {
      if (!skip_bad_rows) throw std::runtime_error(bad);
      ++out.skipped_rows;
      continue;
    }
    for (std::size_t c = 0; c < index.size(); ++c) out.columns[c].push_back(row[c]);
    ++out.rows;
  }
  if (!header) throw std::runtime_error(path + ": no header line");
  return out;
}

std::optional<ExternalTorqueScore> score_external_torque(const std::string& log, int joints,
                                                         const std::string& truth_log,
                                                         std::optional<double> offset_s, bool skip_bad_rows) {
  if (!has_external_torque_estimate(log)) return std::nullopt;  // nothing to score, nothing parsed
  std::vector<std::string> want = {"t_s"};
  for (int j = 1; j <= joints; ++j) {
    want.push_back(col("q", j, "_rad"));
    want.push_back(col("tau_ext_est", j, "_Nm"));
    want.push_back(col("tau_ext_band", j, "_Nm"));
    want.push_back(col("tau_ext", j, "_Nm"));
  }
  const NamedColumns e = read_named_columns(log, want, skip_bad_rows);
  const auto q_e = per_joint(e, "q", "_rad", joints), est = per_joint(e, "tau_ext_est", "_Nm", joints),
             band = per_joint(e, "tau_ext_band", "_Nm", joints), truth_e = per_joint(e, "tau_ext", "_Nm", joints);
  if (present(est) == 0) return std::nullopt;
  auto need_all = [&](const std::vector<const std::vector<double>*>& v, const char* what, const std::string& file) {
    if (present(v) != joints)
      throw std::runtime_error(file + ": " + std::to_string(present(v)) + " of " + std::to_string(joints) + " " +
                               what + " columns (all joints or none)");
  };
  need_all(est, "tau_ext_est{j}_Nm", log);
  if (present(band)) need_all(band, "tau_ext_band{j}_Nm", log);
  const std::vector<double>* t_est = e.find("t_s");
  if (!t_est) throw std::runtime_error(log + ": no t_s column");

  ExternalTorqueScore s;
  s.has_band = present(band) == joints;
  const auto J = static_cast<std::size_t>(joints);
  s.rmse_Nm.assign(J, 0.0);
  s.max_abs_Nm.assign(J, 0.0);
  if (s.has_band) s.within_band.assign(J, 0.0);
  std::vector<double> se(J, 0.0), inside(J, 0.0), truth(J, 0.0);
  auto add_row = [&](std::size_t r) {
    ++s.rows;
    for (std::size_t u = 0; u < J; ++u) {
      const double d = (*est[u])[r] - truth[u];
      se[u] += d * d;
      s.max_abs_Nm[u] = std::max(s.max_abs_Nm[u], std::abs(d));
      if (s.has_band && std::abs(d) <= (*band[u])[r]) inside[u] += 1.0;
    }
  };

  if (truth_log.empty()) {
    if (present(truth_e) == 0)
      throw std::runtime_error(log + ": tau_ext_est columns but no truth to score them against (tau_ext{j}_Nm "
                               "here, or --truth FILE: ffsim's truth log)");
    need_all(truth_e, "tau_ext{j}_Nm", log);
    s.truth_source = "same log";
    for (std::size_t r = 0; r < e.rows; ++r) {
      for (std::size_t u = 0; u < J; ++u) truth[u] = (*truth_e[u])[r];
      add_row(r);
    }
  } else {
    std::vector<std::string> tw = {"t_s"};
    for (int j = 1; j <= joints; ++j) {
      tw.push_back(col("q", j, "_rad"));
      tw.push_back(col("tau_ext", j, "_Nm"));
    }
    const NamedColumns tr = read_named_columns(truth_log, tw, skip_bad_rows);
    const auto q_t = per_joint(tr, "q", "_rad", joints), tau_t = per_joint(tr, "tau_ext", "_Nm", joints);
    need_all(tau_t, "tau_ext{j}_Nm", truth_log);
    const std::vector<double>* t_tr = tr.find("t_s");
    if (!t_tr || t_tr->empty()) throw std::runtime_error(truth_log + ": no t_s column or no rows");
    s.truth_source = truth_log;
    // Rows of the estimate used for the alignment (evenly spread).
    auto q_cost = [&](double off, double* rms, std::size_t samples = kAlignSamples) {
      const std::size_t step = std::max<std::size_t>(1, e.rows / samples);
      const std::size_t total = ((e.rows + step - 1) / step) * J;
      double c = 0.0;
      std::size_t n = 0;
      std::vector<std::size_t> hint(J, 0);
      for (std::size_t r = 0; r < e.rows; r += step)
        for (std::size_t u = 0; u < J; ++u) {
          double qt = 0.0;
          if (!interp(*t_tr, *q_t[u], (*t_est)[r] + off, hint[u], qt)) continue;
          const double d = (*q_e[u])[r] - qt;
          c += d * d;
          ++n;
        }
      if (rms) *rms = n ? std::sqrt(c / static_cast<double>(n)) : std::numeric_limits<double>::infinity();
      return 2 * n >= total ? c / static_cast<double>(n) : std::numeric_limits<double>::infinity();
    };
    const bool have_q = present(q_e) == joints && present(q_t) == joints;
    if (offset_s) {
      s.offset_s = *offset_s;
    } else {
      if (!have_q) throw std::runtime_error("no q{j}_rad columns in both logs to align them by: give --truth-offset-s");
      double motion = 0.0;
      for (std::size_t u = 0; u < J; ++u) {
        if (q_e[u]->empty()) continue;
        const auto [lo, hi] = std::minmax_element(q_e[u]->begin(), q_e[u]->end());
        motion = std::max(motion, *hi - *lo);
      }
      if (motion < kAlignMinMotion_rad)
        throw std::runtime_error(log + ": the arm hardly moves, the logs cannot be aligned by position: give "
                                 "--truth-offset-s (truth time = log time + offset)");
      const double lo = t_tr->front() - t_est->back(), hi = t_tr->back() - t_est->front();
      double best = std::numeric_limits<double>::infinity(), best_off = 0.0;
      std::vector<std::pair<double, double>> coarse;  // (offset, cost) of the 10 ms grid
      for (double grid : {1e-2, 1e-3, 1e-4}) {
        if (grid != 1e-2) best = q_cost(best_off, nullptr);  // the finer stages compare on all samples
        const double a = grid == 1e-2 ? lo : best_off - 10 * grid, b = grid == 1e-2 ? hi : best_off + 10 * grid;
        const auto steps = static_cast<long>(std::floor((b - a) / grid + 0.5));
        for (long k = 0; k <= steps; ++k) {
          const double off = a + static_cast<double>(k) * grid;
          const double c = q_cost(off, nullptr, grid == 1e-2 ? kAlignSamples / 10 : kAlignSamples);
          if (grid == 1e-2) coarse.emplace_back(off, c);
          if (c < best) best = c, best_off = off;
        }
        if (grid == 1e-2 && std::isfinite(best)) {
          // A repeated motion matches at several offsets: another one as good (header) is ambiguous.
          for (const auto& [off, c] : coarse)
            if (std::abs(off - best_off) > kAlignAmbiguity_s && c <= 4.0 * best + kAlignAmbiguity_rad * kAlignAmbiguity_rad)
              throw std::runtime_error("the positions match at offsets " + std::to_string(best_off) + " s and " +
                                       std::to_string(off) + " s (a repeated motion): give --truth-offset-s");
        }
      }
      if (!std::isfinite(best)) throw std::runtime_error("the logs do not overlap in time by half the log");
      s.offset_s = best_off;
      s.offset_found = true;
    }
    if (have_q) q_cost(s.offset_s, &s.q_rms_rad);
    std::vector<std::size_t> hint(J, 0);
    for (std::size_t r = 0; r < e.rows; ++r) {
      bool ok = true;
      for (std::size_t u = 0; u < J && ok; ++u) ok = interp(*t_tr, *tau_t[u], (*t_est)[r] + s.offset_s, hint[u], truth[u]);
      if (ok) add_row(r);
    }
    if (s.rows == 0) throw std::runtime_error("no row of " + log + " falls inside " + truth_log + "'s time span");
  }
  for (std::size_t u = 0; u < J; ++u) {
    s.rmse_Nm[u] = std::sqrt(se[u] / static_cast<double>(std::max<std::size_t>(1, s.rows)));
    if (s.has_band) s.within_band[u] = inside[u] / static_cast<double>(std::max<std::size_t>(1, s.rows));
  }
  return s;
}

}  // namespace ff::ffmodel::lablib
