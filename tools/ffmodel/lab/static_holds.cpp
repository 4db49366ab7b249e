#include "tools/ffmodel/lab/static_holds.hpp"

#include "log/log_v1.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace ff::lab {

namespace {

std::string window_text(double t0, double t1) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "t %.3f-%.3f s", t0, t1);
  return buf;
}

bool at_rest(const log::Log& lg, std::size_t row, const std::vector<double>& thr) {
  for (int j = 0; j < lg.joints; ++j)
    if (!(std::abs(lg.dq_rad_s[static_cast<std::size_t>(j)][row]) < thr[static_cast<std::size_t>(j)])) return false;
  return true;
}

// Averages rows [b, e) of a log (e > b).
StaticHold average(const log::Log& lg, std::size_t b, std::size_t e, const std::vector<double>& thr) {
  const auto n = static_cast<std::size_t>(lg.joints);
  StaticHold h;
  h.begin = b;
  h.end = e;
  h.t_begin_s = lg.t_s[b];
  h.t_end_s = lg.t_s[e - 1];
  h.q_rad.assign(n, 0.0);
  h.effort.assign(n, 0.0);
  h.effort_se.assign(n, 0.0);
  h.drift_rad.assign(n, 0.0);
  h.approach.assign(n, 0);
  const double count = static_cast<double>(e - b);
  for (std::size_t j = 0; j < n; ++j) {
    double sq = 0.0, se = 0.0, lo = lg.q_rad[j][b], hi = lo;
    for (std::size_t r = b; r < e; ++r) {
      sq += lg.q_rad[j][r];
      se += lg.effort[j][r];
      lo = std::min(lo, lg.q_rad[j][r]);
      hi = std::max(hi, lg.q_rad[j][r]);
    }
    h.q_rad[j] = sq / count;
    h.effort[j] = se / count;
    double ss = 0.0;
    for (std::size_t r = b; r < e; ++r) ss += (lg.effort[j][r] - h.effort[j]) * (lg.effort[j][r] - h.effort[j]);
    h.effort_se[j] = count > 1.0 ? std::sqrt(ss / (count - 1.0) / count) : 0.0;
    h.drift_rad[j] = hi - lo;
    for (std::size_t r = b; r-- > 0;)
      if (std::abs(lg.dq_rad_s[j][r]) >= thr[j]) {
        h.approach[j] = lg.dq_rad_s[j][r] > 0.0 ? 1 : -1;
        break;
      }
  }
  return h;
}

void check(const log::Log& lg, const StaticHoldOptions& o) {
  if (o.speed_threshold_rad_s.size() != static_cast<std::size_t>(lg.joints))
    throw std::invalid_argument("static holds: one speed threshold per joint expected");
}

}  // namespace

StaticHoldScan find_static_holds(const log::Log& lg, const StaticHoldOptions& o) {
  check(lg, o);
  StaticHoldScan scan;
  const auto& thr = o.speed_threshold_rad_s;
  std::size_t r = 0;
  while (r < lg.rows) {
    if (!at_rest(lg, r, thr)) {
      ++r;
      continue;
    }
    std::size_t e = r;
    while (e < lg.rows && at_rest(lg, e, thr)) ++e;
    // Run [r, e): drop the settling part, then check the length of what is left.
    std::size_t b = r;
    while (b < e && lg.t_s[b] - lg.t_s[r] < o.settle_s) ++b;
    const double rest_s = lg.t_s[e - 1] - lg.t_s[r];
    const double used_s = b < e ? lg.t_s[e - 1] - lg.t_s[b] : 0.0;
    if (e - b < 2 || used_s < o.min_duration_s) {
      // Short pauses (reversals, a single slow sample) are not worth listing one by one.
      if (rest_s >= 0.5 * o.min_duration_s) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "%s: %.3g s at rest, %.3g s after settling (%.3g s), need %.3g s",
                      window_text(lg.t_s[r], lg.t_s[e - 1]).c_str(), rest_s, used_s, o.settle_s, o.min_duration_s);
        scan.rejected.emplace_back(buf);
      }
      r = e;
      continue;
    }
    StaticHold h = average(lg, b, e, thr);
    h.source = "auto";
    int drifting = -1;
    for (int j = 0; j < lg.joints; ++j)
      if (o.max_drift_rad > 0.0 && h.drift_rad[static_cast<std::size_t>(j)] > o.max_drift_rad) drifting = j;
    if (drifting >= 0) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "%s: joint %d creeps %.3g rad while at rest (more than %.3g rad)",
                    window_text(h.t_begin_s, h.t_end_s).c_str(), drifting + 1,
                    h.drift_rad[static_cast<std::size_t>(drifting)], o.max_drift_rad);
      scan.rejected.emplace_back(buf);
    } else {
      scan.holds.push_back(std::move(h));
    }
    r = e;
  }
  return scan;
}

StaticHold static_hold_in_window(const log::Log& lg, double t0, double t1, const StaticHoldOptions& o) {
  check(lg, o);
  if (!(t1 > t0)) throw std::invalid_argument(window_text(t0, t1) + ": the end must be after the start");
  const auto b = static_cast<std::size_t>(std::lower_bound(lg.t_s.begin(), lg.t_s.end(), t0) - lg.t_s.begin());
  const auto e = static_cast<std::size_t>(std::upper_bound(lg.t_s.begin(), lg.t_s.end(), t1) - lg.t_s.begin());
  if (e < b + 2)
    throw std::invalid_argument(window_text(t0, t1) + ": fewer than 2 rows of the log in this window (log: t " +
                                std::to_string(lg.rows ? lg.t_s.front() : 0.0) + " to " +
                                std::to_string(lg.rows ? lg.t_s.back() : 0.0) + " s)");
  for (std::size_t r = b; r < e; ++r)
    for (int j = 0; j < lg.joints; ++j) {
      const auto ju = static_cast<std::size_t>(j);
      if (!(std::abs(lg.dq_rad_s[ju][r]) < o.speed_threshold_rad_s[ju])) {
        char buf[200];
        std::snprintf(buf, sizeof buf, "%s: joint %d moves at t %.3f s (|dq| %.3g rad/s, at rest below %.3g)",
                      window_text(t0, t1).c_str(), j + 1, lg.t_s[r], std::abs(lg.dq_rad_s[ju][r]),
                      o.speed_threshold_rad_s[ju]);
        throw std::invalid_argument(buf);
      }
    }
  StaticHold h = average(lg, b, e, o.speed_threshold_rad_s);
  h.source = "listed";
  for (int j = 0; j < lg.joints; ++j)
    if (o.max_drift_rad > 0.0 && h.drift_rad[static_cast<std::size_t>(j)] > o.max_drift_rad) {
      char buf[200];
      std::snprintf(buf, sizeof buf, "%s: joint %d creeps %.3g rad (more than %.3g rad)", window_text(t0, t1).c_str(),
                    j + 1, h.drift_rad[static_cast<std::size_t>(j)], o.max_drift_rad);
      throw std::invalid_argument(buf);
    }
  return h;
}

}  // namespace ff::lab
