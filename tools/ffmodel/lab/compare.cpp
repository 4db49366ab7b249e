#include "tools/ffmodel/lab/compare.hpp"

#include "tools/ffmodel/lab/parallel.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace ff::ffmodel::lablib {

JointScore score_joint(const log::Log& lg, const Prediction& p, int j) {
  auto u = [](int i) { return static_cast<std::size_t>(i); };
  JointScore s;
  s.joint = j + 1;
  s.moving = lab::fit_stats(lg.effort[u(j)], p.predicted[u(j)], p.moving[u(j)]);
  s.all = lab::fit_stats(lg.effort[u(j)], p.predicted[u(j)]);
  s.noise = lab::estimate_noise(lg.effort[u(j)], p.hold);
  lab::WhitenessOptions wo;
  wo.decimation = lab::decimation_for(lg);
  wo.z = kWhitenessZ;
  s.whiteness = lab::whiteness_test(p.residual[u(j)], wo, p.hold, p.moving[u(j)]);
  s.excluded_at_rest = p.excluded_at_rest[u(j)];
  return s;
}

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
using JU = std::size_t;
inline JU u(int i) { return static_cast<JU>(i); }

Json bins_json(const std::vector<lab::Bin>& bins) {
  Json a = Json::array();
  for (const auto& b : bins)
    a.push_back({{"lo", num(b.lo)}, {"hi", num(b.hi)}, {"count", b.count}, {"mean_residual", num(b.mean_residual)},
                 {"rmse", num(b.rmse)}, {"mean_measured", num(b.mean_measured)}});
  return a;
}

}  // namespace

Json whiteness_json(const lab::Whiteness& w) {
  return {{"white", w.white}, {"fraction_outside", num(w.fraction_outside)}, {"max_abs_acf", num(w.max_abs_acf)},
          {"lags", w.lags}, {"band", num(w.band)}, {"n", w.n}, {"decimation", w.decimation}};
}

Json compare_json(const model::Model& m, const log::Log& lg, const Prediction& p, const std::vector<int>& joints0) {
  (void)m;
  const std::string unit(log::effort_unit(lg.effort_kind));
  Json out;
  out["effort_unit"] = unit;
  out["log"] = lg.file;
  out["rows"] = lg.rows;
  out["skipped_rows"] = lg.skipped_rows;
  out["ddq_source"] = "log or central difference";
  // The figures of each joint (independent: computed side by side), then the JSON in order.
  struct Figures {
    JointScore s;
    std::vector<lab::Bin> vb, pb, ab, tb, temp;
    std::vector<lab::Segment> segments;
  };
  std::vector<Figures> fig(joints0.size());
  lab::SegmentOptions so;
  so.count = 2;
  so.effort_unit = unit;
  so.window = std::max<std::size_t>(50, lg.rows / 40);
  lab::parallel_for(joints0.size(), [&](std::size_t k) {
    const int j = joints0[k];
    Figures& g = fig[k];
    g.s = score_joint(lg, p, j);
    const auto& mv = p.moving[u(j)];
    const auto& res = p.residual[u(j)];
    const auto& meas = lg.effort[u(j)];
    g.vb = lab::bin_residual(lg.dq_rad_s[u(j)], res, meas, 8, lab::BinSpacing::equal_width, mv);
    g.pb = lab::bin_residual(lg.q_rad[u(j)], res, meas, 8, lab::BinSpacing::equal_width, mv);
    g.ab = lab::bin_residual(lg.ddq_rad_s2[u(j)], res, meas, 8, lab::BinSpacing::equal_width, mv);
    g.tb = lab::bin_residual(lg.t_s, res, meas, 10, lab::BinSpacing::equal_width, mv);
    if (lg.has_temp()) g.temp = lab::bin_residual(lg.temp_C[u(j)], res, meas, 6, lab::BinSpacing::equal_width, mv);
    g.segments = lab::worst_segments(lg.t_s, lg.dq_rad_s[u(j)], meas, p.predicted[u(j)], so, mv);
  });
  Json joints = Json::array();
  for (std::size_t k = 0; k < joints0.size(); ++k) {
    const int j = joints0[k];
    const Figures& g = fig[k];
    const JointScore& s = g.s;
    Json o;
    o["joint"] = j + 1;
    const bool moved = s.moving.n > 0;  // a joint that never moved has no scores (null), not 0
    o["rmse"] = num(moved ? s.moving.rmse : kNaN);
    o["nrmse"] = num(moved ? s.moving.nrmse : kNaN);
    o["r2"] = num(moved ? s.moving.r2 : kNaN);
    o["max_abs"] = num(moved ? s.moving.max_abs : kNaN);
    o["mean_residual"] = num(moved ? s.moving.mean_residual : kNaN);
    o["n"] = s.moving.n;
    o["rmse_all"] = num(s.all.rmse);
    o["excluded_at_rest"] = s.excluded_at_rest;
    o["rest_threshold_rad_s"] = num(p.rest_threshold_rad_s[u(j)]);
    o["noise"] = num(s.noise.sigma);
    o["rmse_over_noise"] = num(moved && s.noise.sigma > 0 ? s.moving.rmse / s.noise.sigma : kNaN);
    o["whiteness"] = whiteness_json(s.whiteness);
    Json bins;
    bins["velocity_rad_s"] = bins_json(g.vb);
    bins["position_rad"] = bins_json(g.pb);
    if (lg.has_temp()) bins["temperature_C"] = bins_json(g.temp);
    bins["acceleration_rad_s2"] = bins_json(g.ab);
    bins["time_s"] = bins_json(g.tb);
    o["bins"] = bins;
    Json worst = Json::array();
    const std::string jn = "joint " + std::to_string(j + 1) + ", ";
    for (std::size_t b : lab::worst_bins(g.vb, 2)) worst.push_back(jn + lab::describe_bin(g.vb[b], "dq", "rad/s", unit));
    for (std::size_t b : lab::worst_bins(g.pb, 1)) worst.push_back(jn + lab::describe_bin(g.pb[b], "q", "rad", unit));
    for (const auto& seg : g.segments) worst.push_back(jn + seg.description);
    o["worst"] = worst;
    joints.push_back(o);
  }
  out["joints"] = joints;
  return out;
}

}  // namespace ff::ffmodel::lablib
