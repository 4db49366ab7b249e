#include "tools/ffmodel/kt_calibration.hpp"

#include "model/rnea.hpp"
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/lab/student_t.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace ff::ffmodel {

namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
using JU = std::size_t;
inline JU u(int i) { return static_cast<JU>(i); }

model::VecJ to_vec(const std::vector<double>& v) {
  model::VecJ q(static_cast<Eigen::Index>(v.size()));
  for (std::size_t i = 0; i < v.size(); ++i) q[static_cast<Eigen::Index>(i)] = v[i];
  return q;
}

double max_abs_diff(const std::vector<double>& a, const std::vector<double>& b) {
  double d = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) d = std::max(d, std::abs(a[i] - b[i]));
  return d;
}

std::vector<double> mean_q(const std::vector<lab::StaticHold>& holds, const std::vector<std::size_t>& idx) {
  std::vector<double> q(holds[idx.front()].q_rad.size(), 0.0);
  for (std::size_t k : idx)
    for (std::size_t j = 0; j < q.size(); ++j) q[j] += holds[k].q_rad[j] / static_cast<double>(idx.size());
  return q;
}

std::string q_deg_text(const std::vector<double>& q) {
  std::string s = "[";
  for (std::size_t j = 0; j < q.size(); ++j) s += (j ? ", " : "") + fmt("%.2f", q[j] * kRadToDeg);
  return s + "] deg";
}

std::string holds_text(const std::vector<lab::StaticHold>& holds, const std::vector<std::size_t>& idx) {
  std::string s;
  for (std::size_t k : idx) s += (s.empty() ? "" : ", ") + fmt("t %.2f-%.2f s", holds[k].t_begin_s, holds[k].t_end_s);
  return s;
}

// Mean effort of joint j over some holds and the variance of that mean (from each hold's
// standard error).
struct Mean {
  double value = 0.0, var = 0.0;
  std::size_t n = 0;
};
Mean mean_effort(const std::vector<lab::StaticHold>& holds, const std::vector<std::size_t>& idx, JU j, int dir,
                 bool any_dir) {
  Mean m;
  for (std::size_t k : idx) {
    if (!any_dir && holds[k].approach[j] != dir) continue;
    m.value += holds[k].effort[j];
    m.var += holds[k].effort_se[j] * holds[k].effort_se[j];
    ++m.n;
  }
  if (m.n) {
    const double n = static_cast<double>(m.n);
    m.value /= n;
    m.var /= n * n;
  }
  return m;
}

}  // namespace

KtCalibration calibrate_kt(const model::Model& m, lab::StaticHoldScan without, lab::StaticHoldScan with,
                           const KtPayload& payload, const KtOptions& o) {
  const int n = m.joints();
  KtCalibration c;
  c.payload = payload;
  c.without = std::move(without.holds);
  c.with = std::move(with.holds);
  c.rejected_without = std::move(without.rejected);
  c.rejected_with = std::move(with.rejected);

  // 1. Poses: holds within the tolerance on every joint (nearest pose if several).
  struct Cluster {
    std::vector<double> ref;
    std::vector<std::size_t> without, with;
  };
  std::vector<Cluster> clusters;
  auto assign = [&](const lab::StaticHold& h, std::size_t index, bool is_with) {
    int best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < clusters.size(); ++k) {
      const double d = max_abs_diff(h.q_rad, clusters[k].ref);
      if (d <= o.pose_tolerance_rad && d < best_d) {
        best = static_cast<int>(k);
        best_d = d;
      }
    }
    if (best < 0) {
      clusters.push_back({h.q_rad, {}, {}});
      best = static_cast<int>(clusters.size() - 1);
    }
    (is_with ? clusters[u(best)].with : clusters[u(best)].without).push_back(index);
  };
  for (std::size_t k = 0; k < c.without.size(); ++k) assign(c.without[k], k, false);
  for (std::size_t k = 0; k < c.with.size(); ++k) assign(c.with[k], k, true);

  model::Workspace ws(m);
  model::PayloadRegressor Y;
  const model::VecJ zero = model::VecJ::Zero(n);
  for (const Cluster& cl : clusters) {
    if (cl.without.empty() || cl.with.empty()) {
      const bool in_with = cl.without.empty();
      c.unpaired.push_back(fmt("pose %s held only ", q_deg_text(cl.ref).c_str()) +
                           (in_with ? "with the payload (" + holds_text(c.with, cl.with)
                                    : "without the payload (" + holds_text(c.without, cl.without)) +
                           ")");
      continue;
    }
    KtPose p;
    p.id = static_cast<int>(c.poses.size()) + 1;
    p.without = cl.without;
    p.with = cl.with;
    p.q_without_rad = mean_q(c.without, cl.without);
    p.q_with_rad = mean_q(c.with, cl.with);
    const model::VecJ qw = to_vec(p.q_with_rad), qo = to_vec(p.q_without_rad);
    // Gravity torque of the payload's weight at rest: the (m, m c) columns of the payload regressor.
    model::payload_regressor(m, ws, qw, zero, zero, Y);
    const Eigen::Matrix<double, 4, 1> pi(payload.mass_kg, payload.mass_kg * payload.com_m[0],
                                         payload.mass_kg * payload.com_m[1], payload.mass_kg * payload.com_m[2]);
    const model::VecJ dG = Y.leftCols<4>() * pi;
    model::gravity_torque(m, ws, qw);
    const model::VecJ g_with = ws.tau;
    model::gravity_torque(m, ws, qo);
    const model::VecJ g_without = ws.tau;
    for (int j = 0; j < n; ++j) {
      const JU ju = u(j);
      p.dG_Nm.push_back(dG[j]);
      p.x_Nm.push_back(dG[j] + g_with[j] - g_without[j]);
      // Match holds by this joint's approach direction; average the per-direction differences.
      std::vector<double> d;
      double var = 0.0;
      std::string label;
      for (int dir : {1, -1, 0}) {
        const Mean a = mean_effort(c.with, cl.with, ju, dir, false);
        const Mean b = mean_effort(c.without, cl.without, ju, dir, false);
        if (!a.n || !b.n) continue;
        d.push_back(a.value - b.value);
        var += a.var + b.var;
        label += label.empty() ? "" : "/";
        label += dir > 0 ? "+" : (dir < 0 ? "-" : "none");
      }
      if (d.empty()) {
        const Mean a = mean_effort(c.with, cl.with, ju, 0, true);
        const Mean b = mean_effort(c.without, cl.without, ju, 0, true);
        p.y_A.push_back(a.value - b.value);
        p.u_A.push_back(std::sqrt(a.var + b.var));
        p.u_noise_A.push_back(std::sqrt(a.var + b.var));
        p.approach.push_back("mismatch");
        continue;
      }
      const double k = static_cast<double>(d.size());
      double mean = 0.0;
      for (double x : d) mean += x / k;
      double spread = 0.0;
      for (double x : d) spread += (x - mean) * (x - mean);
      const double var_mean = var / (k * k) + (d.size() >= 2 ? spread / (k - 1.0) / k : 0.0);
      p.y_A.push_back(mean);
      p.u_A.push_back(std::sqrt(var_mean));
      p.u_noise_A.push_back(std::sqrt(var / (k * k)));
      p.approach.push_back(label == "+/-" ? "both" : label);
    }
    c.poses.push_back(std::move(p));
  }
  if (c.poses.size() < static_cast<std::size_t>(kKtMinPoses)) {
    std::string msg = fmt("Kt calibration needs static holds at >= %d poses held both without and with the payload; found %zu "
                          "(%zu holds without, %zu with; pose tolerance %.3g deg)",
                          kKtMinPoses, c.poses.size(), c.without.size(), c.with.size(), o.pose_tolerance_rad * kRadToDeg);
    for (const auto& s : c.unpaired) msg += "\n  " + s;
    for (const auto& s : c.rejected_without) msg += "\n  not a hold (without): " + s;
    for (const auto& s : c.rejected_with) msg += "\n  not a hold (with): " + s;
    throw CliError(kExitInvalid, msg);
  }

  // 2. Per joint: y = x / Kt through the origin.
  const double floor_Nm = 1e-6 * payload.mass_kg * m.gravity().norm();
  for (int j : o.joints0) {
    const JU ju = u(j);
    KtJoint r;
    r.joint0 = j;
    const auto& f = m.friction(j);
    r.kt_config_Nm_per_A = f.kt_effective_Nm_per_A();
    r.kt_ratio_config = f.kt_effective_Nm_per_A() / f.kt_Nm_per_A();
    double max_dG = 0.0;
    int mismatched = 0;
    std::vector<const KtPose*> used;
    for (const KtPose& p : c.poses) {
      max_dG = std::max(max_dG, std::abs(p.dG_Nm[ju]));
      if (p.approach[ju] == "mismatch") {
        ++mismatched;
        continue;
      }
      const double x = p.x_Nm[ju];
      if (std::abs(p.dG_Nm[ju]) > floor_Nm && std::abs(x) / r.kt_config_Nm_per_A >= o.min_signal * p.u_A[ju]) used.push_back(&p);
    }
    if (used.size() < static_cast<std::size_t>(kKtMinPoses)) {
      if (max_dG <= floor_Nm)
        r.reason = fmt("not observable: the payload's weight has no moment about J%d at any held pose (max |dG| %.2g Nm): "
                       "its axis is parallel to gravity or passes through the payload's centre of mass at every pose",
                       j + 1, max_dG);
      else
        r.reason = fmt("not observable: only %zu of %zu paired poses load J%d measurably (|dG| / Kt >= %g x the hold "
                       "uncertainty; max |dG| %.3g Nm)%s; need %d",
                       used.size(), c.poses.size(), j + 1, o.min_signal, max_dG,
                       mismatched ? fmt(", %d with differing approach directions in the two logs", mismatched).c_str() : "",
                       kKtMinPoses);
      c.joints.push_back(r);
      continue;
    }
    r.observable = true;
    double sxx = 0.0, sxy = 0.0, su2 = 0.0;
    for (const KtPose* p : used) {
      sxx += p->x_Nm[ju] * p->x_Nm[ju];
      sxy += p->x_Nm[ju] * p->y_A[ju];
      su2 += p->u_noise_A[ju] * p->u_noise_A[ju];
      r.poses.push_back(p->id);
    }
    const double cc = sxy / sxx;  // 1 / Kt_eff
    double rss = 0.0;
    for (const KtPose* p : used) {
      const double e = p->y_A[ju] - cc * p->x_Nm[ju];
      r.residual_A.push_back(e);
      rss += e * e;
    }
    const double nu = static_cast<double>(used.size());
    r.rms_residual_A = std::sqrt(rss / nu);
    const double s2 = std::max(rss / (nu - 1.0), su2 / nu);
    const double se_c = std::sqrt(s2 / sxx);
    if (!(cc > 0.0)) {
      r.kt_Nm_per_A = cc != 0.0 ? 1.0 / cc : std::numeric_limits<double>::infinity();
      r.std_error_Nm_per_A = std::numeric_limits<double>::infinity();
      r.reason = fmt("not written: the current change opposes the payload's torque (slope %.3g A/Nm): check the payload's "
                     "COM and frame, the logs' order (--log without, --payload-log with) or the drive polarity",
                     cc);
      c.joints.push_back(r);
      continue;
    }
    r.kt_Nm_per_A = 1.0 / cc;
    r.std_error_Nm_per_A = se_c / (cc * cc);  // delta method
    r.dof = static_cast<int>(used.size()) - 1;
    r.ci95_Nm_per_A = lab::student_t_quantile(0.975, r.dof) * r.std_error_Nm_per_A;
    r.kt_drive_Nm_per_A = r.kt_Nm_per_A / r.kt_ratio_config;
    const double rel = r.std_error_Nm_per_A / r.kt_Nm_per_A;
    if (rel > o.max_rel_std_error) {
      r.reason = fmt("not written: relative standard error %.2g %% > %.2g %% (--kt-max-rel-se)", 100.0 * rel,
                     100.0 * o.max_rel_std_error);
    } else if (std::abs(r.kt_Nm_per_A - r.kt_config_Nm_per_A) <= r.ci95_Nm_per_A) {
      r.reason = fmt("kept: the configured %.4g Nm/A is inside the 95 %% interval %.4g +- %.2g", r.kt_config_Nm_per_A,
                     r.kt_Nm_per_A, r.ci95_Nm_per_A);
    } else {
      r.written = true;
    }
    c.joints.push_back(r);
  }
  return c;
}

}  // namespace ff::ffmodel
