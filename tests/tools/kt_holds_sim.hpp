// In-process data for the Kt calibration tests: the shipped industrial robot as the config, a
// truth whose torque constants differ from it (torque_constant kt_ratio per joint) and whose
// friction has a Stribeck breakaway (stiction via model::PlantSim's Karnopp model), driven in
// position control (lab_sim.hpp's computed-torque PD on the CONFIG model) through a hold
// program: every pose is approached from above (+delta on every joint) and from below
// (-delta), each followed by a static hold. The same program is run twice, without and with a
// known flange payload, as an operator would.
#pragma once

#include "lab_sim.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace ff::testing {

struct HoldProgram {
  std::vector<model::VecJ> poses;
  double approach_rad = 0.05;  // every joint approaches from pose +- this
  double move_s = 1.5;         // each quintic move
  double hold_s = 2.5;         // each hold
};

struct HoldSegment {
  model::VecJ from, to;
  double t0 = 0.0, T = 0.0;
  bool hold = false;
};

inline std::vector<HoldSegment> hold_segments(const HoldProgram& prog) {
  std::vector<HoldSegment> s;
  double t = 0.0;
  model::VecJ cur = prog.poses.front();
  cur.array() += prog.approach_rad;
  auto add = [&](const model::VecJ& to, double T, bool hold) {
    s.push_back({cur, to, t, T, hold});
    t += T;
    cur = to;
  };
  for (const auto& p : prog.poses) {
    for (double side : {1.0, -1.0}) {
      model::VecJ a = p;
      a.array() += side * prog.approach_rad;
      add(a, prog.move_s, false);
      add(p, prog.move_s, false);
      add(p, prog.hold_s, true);
    }
  }
  return s;
}

inline double program_duration(const HoldProgram& prog) {
  const auto s = hold_segments(prog);
  return s.back().t0 + s.back().T;
}

inline Reference hold_reference(const HoldProgram& prog) {
  const auto segs = hold_segments(prog);
  return [segs](double t, model::VecJ& q, model::VecJ& dq, model::VecJ& ddq) {
    const auto n = segs.front().to.size();
    q = segs.front().from;
    dq = model::VecJ::Zero(n);
    ddq = model::VecJ::Zero(n);
    if (t >= segs.back().t0 + segs.back().T) {
      q = segs.back().to;
      return;
    }
    for (const auto& s : segs)
      if (t >= s.t0 && t < s.t0 + s.T) {
        for (Eigen::Index j = 0; j < n; ++j) {
          const auto m = model::quintic(s.from[j], s.to[j], s.T, t - s.t0);
          q[j] = m.q;
          dq[j] = m.dq;
          ddq[j] = m.ddq;
        }
        return;
      }
  };
}

// Poses of the industrial arm inside its limits that tilt J2-J5 differently (rad).
inline std::vector<model::VecJ> industrial_hold_poses() {
  const double p[][6] = {{0.0, 0.3, -0.4, 0.0, 0.8, 0.0},   {0.3, 0.8, -0.9, 0.6, 1.0, 0.5},
                         {-0.2, -0.2, 0.3, -0.7, -0.6, 1.0}, {0.5, 1.1, -0.2, 1.2, 0.4, -0.8},
                         {0.0, 0.5, -1.2, -1.0, 1.2, 0.3},   {-0.4, 0.1, -0.7, 0.9, -1.1, -0.4}};
  std::vector<model::VecJ> v;
  for (const auto& r : p) {
    model::VecJ q(6);
    for (int j = 0; j < 6; ++j) q[j] = r[j];
    v.push_back(q);
  }
  return v;
}

struct KtHoldData {
  model::Model config;
  model::Model truth;
  std::vector<double> kt_ratio;      // truth / config, per joint
  std::vector<double> noise_A;       // current noise sigma per joint
  model::PayloadDescription payload;
  log::Log without, with;
};

// Truth Kt = config Kt x kt_ratio; Stribeck breakaway of 40 % above Coulomb on J2-J5 (exponent
// 1.3); current noise 1 % of each joint's rated current, velocity noise 1e-4 rad/s.
inline KtHoldData simulate_kt_holds(const std::vector<double>& kt_ratio, const model::PayloadDescription& payload,
                                    const HoldProgram& prog, std::uint64_t seed) {
  KtHoldData d;
  d.config = build(industrial_description());
  d.truth = d.config;
  d.kt_ratio = kt_ratio;
  d.payload = payload;
  for (int j = 0; j < d.config.joints(); ++j) {
    const auto ju = static_cast<std::size_t>(j);
    d.noise_A.push_back(0.01 * d.config.joint(j).rated_current_A);
    if (kt_ratio[ju] != 1.0) d.truth = with_effect(d.truth, j, {"torque_constant", {{"kt_ratio", kt_ratio[ju]}}});
    if (j >= 1 && j <= 4) {
      const auto& f = d.config.friction(j);
      const double fc_Nm = f.table_at(f.table().sets.front().temperature_C).fc * f.table_effort_to_Nm();
      d.truth = with_effect(d.truth, j, {"stribeck", {{"delta_fs_Nm", 0.4 * fc_Nm}, {"vs_rad_s", 0.02}, {"exponent", 1.3}}});
    }
  }
  SimOptions o;
  o.duration_s = program_duration(prog);
  o.current_noise_A = d.noise_A;
  o.velocity_noise_rad_s.assign(static_cast<std::size_t>(d.config.joints()), 1e-4);  // as config/plants/demo.yaml
  // Softer than lab_sim's default (omega 158 rad/s, damping ratio 0.8): with the default the light
  // J6 falls into a stick-slip chatter locked to the 1 kHz period while "holding".
  o.kp_per_s2 = 2.5e4;
  o.kd_per_s = 250.0;
  o.seed = seed;
  const Reference ref = hold_reference(prog);
  d.without = simulate(d.truth, d.config, ref, o);
  d.without.file = "holds-without.csv";
  model::Model loaded = d.truth;
  loaded.set_payload(payload);
  o.seed = seed + 1000;
  d.with = simulate(loaded, d.config, ref, o);
  d.with.file = "holds-with.csv";
  return d;
}

}  // namespace ff::testing
