// The proof of the model lab on data with a hidden effect (label `lab`): a truth model = the
// shipped industrial robot + ONE effect the config lacks (or none), simulated with known current
// noise sigma along an experiment chosen per effect; the lab must rank the hidden effect first on
// the right joint, claim nothing on the other moving joints, bring the rmse to <= 1.3 sigma after
// `add`, and call every joint at_noise_floor when nothing is hidden. The truth differs in FORM
// from the candidate where physics allows (LuGre truth vs the Dahl candidate, Stribeck exponent
// 1.3 vs the candidate grid {1, 2}, two-harmonic ripple, Kt error seen through gravity).
// Effect sizes 3-30x the noise (log-uniform), random seeds; >= 95 % of seeds must pass.
// The truths are in their PHYSICAL form (docs/lab-effects.md): Dahl/LuGre replacing the
// table's Coulomb term, a Kt error that leaves the friction table in A alone, one payload
// loading every pitch joint, ripples repeating 1.3-1.8 times in the travel, two effects at once;
// each case checks the name, the joint and the parameters, and that no claimed candidate breaks
// a physical bound (checked here independently of the lab's table).
#include "lab_sim.hpp"

#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/lab/fit.hpp"
#include "tools/ffmodel/lab/plausibility.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <functional>
#include <random>
#include <utility>

namespace ff {
namespace {

using model::EffectKind;
using model::VecJ;

static int kSeeds = std::getenv("FF_LAB_SEEDS") ? std::atoi(std::getenv("FF_LAB_SEEDS")) : 20;
constexpr double kRequiredPassRate = 0.95;

struct Case {
  model::Model truth;
  model::Model config;
  testing::Reference ref;
  testing::SimOptions sim;
  std::vector<int> target_joints0;  // where the effect acts (empty: null case)
  std::vector<int> moving_joints0;
  std::string effect;               // expected candidate ("" for null)
  std::string note;
  // Checks the top candidate's parameters on a target joint against the truth ("" = fine).
  std::function<std::string(const ffmodel::CandidateFit&)> check;
  // A second hidden effect (two effects at once): claimed on these joints too.
  std::string effect2;
  std::vector<int> target2_joints0;
  std::function<std::string(const ffmodel::CandidateFit&)> check2;
};

// "" when |x / truth - 1| <= rel, else a message.
std::string near_rel(const char* what, double x, double truth, double rel) {
  if (std::abs(x / truth - 1.0) <= rel) return "";
  return std::string(what) + " " + std::to_string(x) + " vs truth " + std::to_string(truth);
}
double param(const ffmodel::CandidateFit& c, const char* k) {
  const auto it = c.params.find(k);
  return it == c.params.end() ? std::nan("") : it->second;
}

// Noise: 1 % of each joint's rated current (the shipped file: 0.01-0.04 A).
std::vector<double> noise_for(const model::Model& m) {
  std::vector<double> s;
  for (int j = 0; j < m.joints(); ++j) s.push_back(0.01 * m.joint(j).rated_current_A);
  return s;
}

double log_uniform(std::mt19937_64& rng, double lo, double hi) {
  std::uniform_real_distribution<double> d(std::log(lo), std::log(hi));
  return std::exp(d(rng));
}

VecJ home_pose() {
  VecJ h(6);
  h << 0.0, 0.4, -0.5, 0.0, 0.6, 0.0;
  return h;
}

// Constant-velocity steps (paper 000 Fig. 4) on the given joints (each over +-range about home).
// The travel is chosen so that every speed fits into the log (at most +-range).
testing::Reference cv_steps(std::vector<int> joints, double range, std::vector<double> speeds, double accel,
                            double duration_s) {
  double inv = 0.0;
  for (double v : speeds) inv += 1.0 / v + 1.0 / accel;
  const double half = std::min(range, 0.9 * duration_s / (4.0 * inv));
  std::vector<model::ConstantVelocitySteps> gens;
  for (std::size_t i = 0; i < joints.size(); ++i) gens.emplace_back(-half, half, speeds, accel);
  return [joints, gens](double t, VecJ& q, VecJ& dq, VecJ& ddq) {
    q = home_pose();
    dq = VecJ::Zero(6);
    ddq = VecJ::Zero(6);
    for (std::size_t i = 0; i < joints.size(); ++i) {
      const double period = gens[i].duration_s();
      // Offset each joint's schedule so they do not reverse together.
      const double tt = std::fmod(t + 0.37 * static_cast<double>(i) * period, period);
      const auto s = gens[i].sample(tt);
      q[joints[i]] += s.q;
      dq[joints[i]] = s.dq;
      ddq[joints[i]] = s.ddq;
    }
  };
}

// Reference a on joints ja, reference b on joints jb (each joint its own experiment).
testing::Reference both(testing::Reference a, std::vector<int> ja, testing::Reference b, std::vector<int> jb) {
  return [=](double t, VecJ& q, VecJ& dq, VecJ& ddq) {
    VecJ qb(6), dqb(6), ddqb(6);
    a(t, q, dq, ddq);
    b(t, qb, dqb, ddqb);
    for (int j : jb) {
      q[j] = qb[j];
      dq[j] = dqb[j];
      ddq[j] = ddqb[j];
    }
    (void)ja;
  };
}

// Growing sines (thesis 001 eq. 5.1) on the given joints.
testing::Reference growing_sines(std::vector<int> joints, double a0, double a, double w, double a_max) {
  return [=](double t, VecJ& q, VecJ& dq, VecJ& ddq) {
    q = home_pose();
    dq = VecJ::Zero(6);
    ddq = VecJ::Zero(6);
    for (std::size_t i = 0; i < joints.size(); ++i) {
      model::GrowingSine g{0.0, a0, a, w * (1.0 + 0.23 * static_cast<double>(i)), a_max};
      const auto s = g.sample(t);
      q[joints[i]] += s.q;
      dq[joints[i]] = s.dq;
      ddq[joints[i]] = s.ddq;
    }
  };
}

// Chirps (thesis 001 eq. 5.2-5.3) on the given joints.
testing::Reference chirps(std::vector<int> joints, double a0, double w0, double B) {
  return [=](double t, VecJ& q, VecJ& dq, VecJ& ddq) {
    q = home_pose();
    dq = VecJ::Zero(6);
    ddq = VecJ::Zero(6);
    for (std::size_t i = 0; i < joints.size(); ++i) {
      model::Chirp g{0.0, a0, w0 * (1.0 + 0.31 * static_cast<double>(i)), B};
      const auto s = g.sample(t);
      q[joints[i]] += s.q;
      dq[joints[i]] = s.dq;
      ddq[joints[i]] = s.ddq;
    }
  };
}

// Slow multi-sines on J2, J3, J5 (and J1): the gravity load changes (payload, Kt, offset).
testing::Reference pose_sweep() {
  return [](double t, VecJ& q, VecJ& dq, VecJ& ddq) {
    q = home_pose();
    dq = VecJ::Zero(6);
    ddq = VecJ::Zero(6);
    const struct { int j; double amp, w, ph; } s[] = {{1, 0.5, 0.9, 0.0}, {2, 0.6, 0.7, 1.0}, {4, 0.6, 1.3, 0.5}, {0, 0.5, 1.1, 2.0}};
    for (const auto& x : s) {
      q[x.j] += x.amp * std::sin(x.w * t + x.ph);
      dq[x.j] = x.amp * x.w * std::cos(x.w * t + x.ph);
      ddq[x.j] = -x.amp * x.w * x.w * std::sin(x.w * t + x.ph);
    }
  };
}

Case make_case(const std::string& effect, std::uint64_t seed) {
  std::mt19937_64 rng(seed * 7919 + std::hash<std::string>{}(effect));
  const model::RobotDescription d = testing::industrial_description();
  Case c;
  c.config = testing::build(d);
  c.truth = c.config;
  c.sim.seed = seed;
  c.sim.current_noise_A = noise_for(c.config);
  c.effect = effect;
  const double k = log_uniform(rng, 3.0, 30.0);  // effect size / noise
  auto pick = [&rng](std::vector<int> v) { return v[std::uniform_int_distribution<std::size_t>(0, v.size() - 1)(rng)]; };
  auto sigma = [&c](int j) { return c.sim.current_noise_A[static_cast<std::size_t>(j)]; };
  auto kt = [&c](int j) { return c.config.friction(j).kt_effective_Nm_per_A(); };
  auto witness = [](int j) { return j == 0 ? 3 : (j == 3 ? 5 : 0); };
  std::uniform_real_distribution<double> U(0.0, 1.0);
  c.sim.duration_s = 16.0;
  if (effect == "stribeck") c.sim.duration_s = 20.0;
  if (effect == "stribeck") {
    // J1, J4 (paper 000: strong Stribeck on J1, J4, J6). Not J6 here: its link inertia is so
    // small that the stick-slip accelerations (~1e3 rad/s^2) make the plant's per-substep
    // friction (evaluated at the velocity before the step) differ from the logged state.
    const int j = pick({0, 3});
    const double vs = 0.08 + 0.17 * U(rng);
    // The Stribeck extra inside the physical bound (<= 3 fc, docs/lab-effects.md; a fit of the wrong exponent overshoots it): at most 1.5 fc.
    const auto& fj = c.config.friction(j);
    const double fcj = fj.table_at(c.config.joint(j).fixed_temperature_C).fc * fj.table_effort_to_Nm();
    c.truth = testing::with_effect(c.truth, j, {"stribeck", {{"delta_fs_Nm", std::min(1.5 * fcj, k * sigma(j) * kt(j))}, {"vs_rad_s", vs}, {"exponent", 1.3}}});
    c.ref = cv_steps({j, witness(j)}, 0.5, {0.6, 0.35, 0.2, 0.12, 0.08, 0.05}, 4.0, c.sim.duration_s);
    c.target_joints0 = {j};
    c.moving_joints0 = {j, witness(j)};
    c.note = "vs " + std::to_string(vs);
  } else if (effect == "velocity_poly") {
    // The config lacks the table's fb, ft on this joint; the truth has a velocity_poly effect.
    const int j = pick({0, 3, 5});
    auto dd = d;
    auto& s = dd.joints[static_cast<std::size_t>(j)].friction.sets[0];
    s.fb = 0.0;
    s.ft = 0.0;
    c.config = testing::build(dd);
    c.truth = c.config;
    const double vmax = 1.5;
    const double amp = k * sigma(j) * kt(j);  // at vmax
    const double share = U(rng);
    c.truth = testing::with_effect(c.truth, j, {"velocity_poly", {{"fb_Nm_s2_per_rad2", share * amp / (vmax * vmax)},
                                                         {"ft_Nm_s3_per_rad3", (1 - share) * amp / (vmax * vmax * vmax)}}});
    c.ref = cv_steps({j, witness(j)}, 0.8, {1.5, 1.0, 0.6, 0.3, 0.15}, 6.0, c.sim.duration_s);
    c.target_joints0 = {j};
    c.moving_joints0 = {j, witness(j)};
  } else if (effect == "load_friction") {
    const int j = pick({1, 2});
    // |load| is about the gravity torque: G2 ~ 150-300 Nm, G3 ~ 30-60 Nm at these poses.
    const double load = j == 1 ? 200.0 : 45.0;
    // mu inside the physical bound of docs/lab-effects.md (0.5).
    c.truth = testing::with_effect(c.truth, j, {"load_friction", {{"mu", std::min(0.4, k * sigma(j) * kt(j) / load)}}});
    // Large travel so that the gravity load (and so the load friction) changes a lot; with a
    // nearly constant load, load friction is indistinguishable from a larger Coulomb term.
    c.sim.duration_s = 24.0;
    // Witness J1 (not the other gravity joint: with the strong load friction the two gravity
    // joints' stick-slip coupling gives sample-level artefacts of the discrete plant).
    c.ref = cv_steps({j, 0}, 1.0, {0.8, 0.4}, 1.0, c.sim.duration_s);
    c.target_joints0 = {j};
    c.moving_joints0 = {j, 0};
  } else if (effect == "hysteresis" || effect == "hysteresis_dahl") {
    // The joint's Coulomb friction has pre-sliding (0.1-1 deg): the truth has NO table fc on
    // that joint, and a LuGre (with bristle damping sigma1, which Dahl lacks) or Dahl term whose
    // steady-sliding level is the table's fc. J1, J4 (J6: see stribeck).
    const int j = pick({0, 3});
    const auto& f = c.config.friction(j);
    const double fc = f.table_at(c.config.joint(j).fixed_temperature_C).fc * f.table_effort_to_Nm();
    const double x0 = log_uniform(rng, 0.1, 1.0) * M_PI / 180.0;  // pre-sliding distance fc / sigma
    auto dd = d;
    for (auto& set : dd.joints[static_cast<std::size_t>(j)].friction.sets) set.fc = 0.0;
    c.truth = testing::build(dd);
    if (effect == "hysteresis")
      c.truth = testing::with_effect(c.truth, j, {"lugre", {{"sigma0_Nm_per_rad", fc / x0}, {"sigma1_Nm_s_per_rad", 0.1 * fc},
                                                   {"fc_Nm", fc}, {"fs_Nm", fc}, {"vs_rad_s", 0.1}}});
    else
      c.truth = testing::with_effect(c.truth, j, {"hysteresis", {{"sigma_Nm_per_rad", fc / x0}, {"fc_Nm", fc}}});
    c.effect = "hysteresis";
    c.ref = growing_sines({j, witness(j)}, 0.02, 0.02, 2.0 * M_PI * 0.6, 0.3);
    // Logged from the plant's start (bristle state 0, as the lab's prediction assumes): the
    // state left by an unlogged warm-up would be unknown to any model.
    c.sim.warmup_s = 0.0;
    c.target_joints0 = {j};
    c.moving_joints0 = {j, witness(j)};
    c.note = "x0 " + std::to_string(x0 * 180.0 / M_PI) + " deg";
    c.check = [fc, x0](const ffmodel::CandidateFit& cf) {
      std::string e = near_rel("fc_Nm", param(cf, "fc_Nm"), fc, 0.15);
      const double xf = param(cf, "fc_Nm") / param(cf, "sigma_Nm_per_rad");
      if (!(xf > 0.5 * x0 && xf < 2.0 * x0)) e += " pre-sliding " + std::to_string(xf) + " vs truth " + std::to_string(x0);
      return e;
    };
  } else if (effect == "inertia") {
    // Joints with a large own inertia: the plant applies the effect from the previous
    // substep's acceleration, which is stable only for j below the joint's inertia.
    // J1 only: its own inertia (turret + arm about the vertical) is large enough for an
    // effect of 3-30 sigma at j <= 0.1 M11; on J2 (gravity, coupling to J3) the plant's
    // explicit inertia effect made the simulation itself unstable or inaccurate.
    const int j = 0;
    const double amax = 0.25 * std::pow(2.0 * M_PI * 1.2, 2);  // of the chirp below at its end
    model::Workspace ws(c.config);
    model::mass_matrix(c.config, ws, home_pose());
    const double jmax = 0.1 * ws.M(j, j);  // plant stability (see above)
    const double jk = std::min(k * sigma(j) * kt(j) / amax, jmax);
    c.truth = testing::with_effect(c.truth, j, {"inertia", {{"j_kg_m2", jk}}});
    c.note = "j " + std::to_string(jk) + " kg m^2 = " + std::to_string(jk * amax / (sigma(j) * kt(j))) + " sigma at amax";
    // A chirp, not a sine: for a pure sine ddq = -w^2 (q - q0) and inertia could not be told
    // from any position-dependent torque.
    const int w = j == 0 ? 3 : 2;
    c.ref = chirps({j, w}, 0.25, 2.0 * M_PI * 0.3, 2.0 * M_PI * 0.9 / c.sim.duration_s);
    c.target_joints0 = {j};
    c.moving_joints0 = {j, w};
  } else if (effect == "temperature_viscous") {
    const int j = pick({0, 3});
    // Paper 000 Fig. 6: viscous friction falls as the joint warms (dfv/dT < 0). The joint starts
    // cold (15 C) and warms towards the table's 40 C, so the total viscous term stays positive.
    const double dT = 12.0, vmax = 0.6;  // typical |T - 40| and speed
    c.truth = testing::with_effect(c.truth, j, {"temperature_viscous", {{"dfv_dT_Nm_s_per_rad_K", -k * sigma(j) * kt(j) / (dT * vmax)},
                                                               {"reference_C", 40.0}}});
    c.sim.initial_temperature_C = 15.0;
    c.sim.ambient_C = 38.0;
    c.sim.thermal_capacity_J_per_K = 40.0;  // time constant 16 s
    c.sim.log_temperature = true;
    c.ref = cv_steps({j, witness(j)}, 0.5, {0.2, 0.4, 0.6}, 4.0, c.sim.duration_s);
    c.target_joints0 = {j};
    c.moving_joints0 = {j, witness(j)};
  } else if (effect == "position_ripple") {
    const int j = pick({0, 3});  // not J6: see stribeck
    const int per = pick({12, 16, 20, 24, 30, 36});  // >= 2 periods inside the travel below
    const double amp = k * sigma(j) * kt(j);
    const double ph1 = 2 * M_PI * U(rng), ph2 = 2 * M_PI * U(rng), r2 = 0.3 + 0.4 * U(rng);
    c.truth = testing::with_effect(c.truth, j, {"position_ripple", {{"period_rad", 2 * M_PI / per},
                                                           {"a1_Nm", amp * std::cos(ph1)}, {"b1_Nm", amp * std::sin(ph1)},
                                                           {"a2_Nm", r2 * amp * std::cos(ph2)}, {"b2_Nm", r2 * amp * std::sin(ph2)}}});
    c.ref = cv_steps({j, witness(j)}, 0.7, {0.3, 0.6}, 3.0, c.sim.duration_s);
    c.target_joints0 = {j};
    c.moving_joints0 = {j, witness(j)};
    c.note = "period 2pi/" + std::to_string(per);
    c.check = [per](const ffmodel::CandidateFit& cf) { return near_rel("period_rad", param(cf, "period_rad"), 2 * M_PI / per, 0.02); };
  } else if (effect == "position_ripple_long") {
    // A ripple that repeats only 1.3-1.8 times in the travel (once per turn over a partial
    // sweep), with a second harmonic.
    const int j = pick({0, 3});
    const double amp = k * sigma(j) * kt(j);
    const double ph1 = 2 * M_PI * U(rng), ph2 = 2 * M_PI * U(rng), r2 = 0.3 + 0.4 * U(rng);
    c.ref = cv_steps({j, witness(j)}, 0.7, {0.3, 0.6}, 3.0, c.sim.duration_s);
    // The travel of the reference (cv_steps' half-width, limited by the duration).
    double inv = 0.0;
    for (double v : {0.3, 0.6}) inv += 1.0 / v + 1.0 / 3.0;
    const double travel = 2.0 * std::min(0.7, 0.9 * c.sim.duration_s / (4.0 * inv));
    const double repeats = 1.3 + 0.5 * U(rng);
    const double period = travel / repeats;
    c.truth = testing::with_effect(c.truth, j, {"position_ripple", {{"period_rad", period},
                                                           {"a1_Nm", amp * std::cos(ph1)}, {"b1_Nm", amp * std::sin(ph1)},
                                                           {"a2_Nm", r2 * amp * std::cos(ph2)}, {"b2_Nm", r2 * amp * std::sin(ph2)}}});
    c.effect = "position_ripple";
    c.target_joints0 = {j};
    c.moving_joints0 = {j, witness(j)};
    c.note = "repeats " + std::to_string(repeats);
    c.check = [period](const ffmodel::CandidateFit& cf) { return near_rel("period_rad", param(cf, "period_rad"), period, 0.03); };
  } else if (effect == "two_effects") {
    // Stribeck on J1 and a ripple on J4 at once, each joint the other's witness.
    const double vs = 0.08 + 0.17 * U(rng);
    const double k2 = log_uniform(rng, 3.0, 30.0);
    c.sim.duration_s = 20.0;
    const double dfs = k * sigma(0) * kt(0);
    c.truth = testing::with_effect(c.truth, 0, {"stribeck", {{"delta_fs_Nm", dfs}, {"vs_rad_s", vs}, {"exponent", 1.3}}});
    const int per = pick({12, 16, 20, 24});
    const double amp = k2 * sigma(3) * kt(3), ph = 2 * M_PI * U(rng);
    c.truth = testing::with_effect(c.truth, 3, {"position_ripple", {{"period_rad", 2 * M_PI / per},
                                                           {"a1_Nm", amp * std::cos(ph)}, {"b1_Nm", amp * std::sin(ph)}}});
    // Each joint its own experiment: the Stribeck speeds on J1 (a short travel), and on J4 a
    // travel of >= 2.7 ripple periods (with the Stribeck speeds J4 would travel 0.17 rad, less
    // than half a period: a smooth error, no ripple any data could show).
    c.ref = both(cv_steps({0}, 0.5, {0.6, 0.35, 0.2, 0.12, 0.08, 0.05}, 4.0, c.sim.duration_s), {0},
                 cv_steps({3}, 0.7, {0.3, 0.6}, 3.0, c.sim.duration_s), {3});
    c.effect = "stribeck";
    c.target_joints0 = {0};
    c.effect2 = "position_ripple";
    c.target2_joints0 = {3};
    c.moving_joints0 = {0, 3};
    c.check = [](const ffmodel::CandidateFit&) { return std::string(); };
    c.check2 = [per](const ffmodel::CandidateFit& cf) { return near_rel("period_rad", param(cf, "period_rad"), 2 * M_PI / per, 0.02); };
    c.note = "vs " + std::to_string(vs) + ", period 2pi/" + std::to_string(per);
  } else if (effect == "two_effects_one_joint") {
    // Stribeck and a ripple on the same joint (J1), J4 the witness. Not J4: with its small
    // inertia the stick-slip at the lowest speeds leaves an error an inertia term lowers on the
    // validation run too (seed 1: 0.0178 -> 0.0164 A after Stribeck and ripple), as for J6 in
    // the stribeck case.
    const int j = pick({0});
    const double vs = 0.08 + 0.17 * U(rng);
    const double k2 = log_uniform(rng, 3.0, 30.0);
    c.sim.duration_s = 30.0;
    const auto& fj = c.config.friction(j);
    const double fcj = fj.table_at(c.config.joint(j).fixed_temperature_C).fc * fj.table_effort_to_Nm();
    c.truth = testing::with_effect(c.truth, j, {"stribeck", {{"delta_fs_Nm", std::min(1.5 * fcj, k * sigma(j) * kt(j))},
                                                     {"vs_rad_s", vs}, {"exponent", 1.3}}});
    const int per = pick({48, 60, 72});
    const double amp = k2 * sigma(j) * kt(j), ph = 2 * M_PI * U(rng);
    c.truth = testing::with_effect(c.truth, j, {"position_ripple", {{"period_rad", 2 * M_PI / per},
                                                           {"a1_Nm", amp * std::cos(ph)}, {"b1_Nm", amp * std::sin(ph)}}});
    // Stribeck speeds over a travel of 0.3 rad: the ripple's period (2pi/48..2pi/72) repeats
    // 2.3-3.4 times in it.
    c.ref = cv_steps({j, witness(j)}, 0.5, {0.6, 0.3, 0.15, 0.08, 0.05}, 4.0, c.sim.duration_s);
    c.effect = "stribeck";
    c.target_joints0 = {j};
    c.effect2 = "position_ripple";
    c.target2_joints0 = {j};
    c.moving_joints0 = {j, witness(j)};
    c.check2 = [per](const ffmodel::CandidateFit& cf) { return near_rel("period_rad", param(cf, "period_rad"), 2 * M_PI / per, 0.02); };
    c.note = "J" + std::to_string(j + 1) + " vs " + std::to_string(vs) + ", period 2pi/" + std::to_string(per);
  } else if (effect == "payload") {
    const double mass = log_uniform(rng, 1.0, 6.0);
    model::PayloadDescription p;
    p.mass_kg = mass;
    p.com_m = Eigen::Vector3d(0.0, 0.0, 0.05 + 0.1 * U(rng));
    c.truth.set_payload(p);
    c.ref = pose_sweep();
    // The payload acts on every joint that moves here (J1 through its inertia, J2, J3, J5
    // through gravity): it must rank first on each.
    c.target_joints0 = {0, 1, 2, 4};
    c.moving_joints0 = {0, 1, 2, 4};
    c.note = "mass " + std::to_string(mass);
    c.check = [mass](const ffmodel::CandidateFit& cf) { return near_rel("mass_kg", param(cf, "mass_kg"), mass, 0.10); };
  } else if (effect == "kt_next_to_payload") {
    // A payload on the pitch joints AND a Kt error on one of them (friction in A unchanged).
    const double mass = log_uniform(rng, 2.0, 6.0);
    model::PayloadDescription p;
    p.mass_kg = mass;
    p.com_m = Eigen::Vector3d(0.0, 0.0, 0.05 + 0.1 * U(rng));
    c.truth.set_payload(p);
    const int j = pick({1, 2});
    const double irms = j == 1 ? 2.5 : 0.8;
    const double eps = std::max(0.03, std::min(0.3, k * sigma(j) / irms)) * (U(rng) < 0.5 ? -1.0 : 1.0);
    const double ratio = 1.0 / (1.0 + eps);
    c.truth = testing::with_effect(c.truth, j, {"torque_constant", {{"kt_ratio", ratio}}});
    c.ref = pose_sweep();
    c.effect = "payload";
    c.target_joints0 = {1, 2, 4};
    c.moving_joints0 = {0, 1, 2, 4};
    c.effect2 = "torque_constant";
    c.target2_joints0 = {j};
    c.check = [mass](const ffmodel::CandidateFit& cf) { return near_rel("mass_kg", param(cf, "mass_kg"), mass, 0.15); };
    c.check2 = [ratio](const ffmodel::CandidateFit& cf) { return near_rel("kt_ratio", param(cf, "kt_ratio"), ratio, 0.02); };
    c.note = "mass " + std::to_string(mass) + ", J" + std::to_string(j + 1) + " kt_ratio " + std::to_string(ratio);
  } else if (effect == "torque_constant") {
    const int j = pick({1, 2});
    // I_true = tau / (Kt r): the current error is (1/r - 1) I; I_rms ~ 2.5 A (J2), 0.8 A (J3).
    const double irms = j == 1 ? 2.5 : 0.8;
    const double eps = std::min(0.3, k * sigma(j) / irms) * (U(rng) < 0.5 ? -1.0 : 1.0);
    // The truth's friction table is in A (Table IV): with the truth's kt_ratio the table's
    // current stays what it is, only the torques converted through Kt scale.
    const double ratio = 1.0 / (1.0 + eps);
    c.truth = testing::with_effect(c.truth, j, {"torque_constant", {{"kt_ratio", ratio}}});
    c.ref = pose_sweep();
    c.target_joints0 = {j};
    c.moving_joints0 = {0, 1, 2, 4};
    c.check = [ratio](const ffmodel::CandidateFit& cf) { return near_rel("kt_ratio", param(cf, "kt_ratio"), ratio, 0.02); };
  } else if (effect == "current_offset") {
    const int j = pick({0, 1, 2, 4});
    c.truth = testing::with_effect(c.truth, j, {"current_offset", {{"i0_A", k * sigma(j) * (U(rng) < 0.5 ? -1.0 : 1.0)}}});
    c.ref = pose_sweep();
    c.target_joints0 = {j};
    c.moving_joints0 = {0, 1, 2, 4};
  } else if (effect == "none") {
    c.effect = "";
    c.ref = pose_sweep();
    c.moving_joints0 = {0, 1, 2, 4};
  } else {
    throw std::runtime_error("no case for " + effect);
  }
  return c;
}

// Calibration figures of the null case (printed): the largest held-out explained fraction of
// any candidate on pure noise (the claim threshold ffmodel::kClaimExplained must sit above it)
// and the largest rmse / estimated noise (kNoiseFloorFactor must sit above it).
double g_null_max_explained = -1.0;
double g_null_max_ratio = 0.0;

struct Outcome {
  bool pass = true;
  std::string why;
};

// Independent physical bounds (not the lab's table): what no claimed candidate may break.
std::string bound_broken(const Case& c, const ffmodel::CandidateFit& cf) {
  const std::string e = cf.effect;
  if (e == "payload") {
    double arm = 0.0;
    for (int j = 0; j < c.config.joints(); ++j) arm += c.config.link_without_payload(j).mass_kg;
    const double m = param(cf, "mass_kg");
    if (!(m >= 0.0 && m <= 3.0 * 0.15 * arm)) return "payload mass " + std::to_string(m);
    if (!(std::hypot(param(cf, "cx_m"), param(cf, "cy_m"), param(cf, "cz_m")) <= 0.5)) return "payload COM beyond 0.5 m";
  }
  if (e == "load_friction" && !(param(cf, "mu") >= 0.0 && param(cf, "mu") <= 0.5)) return "mu " + std::to_string(param(cf, "mu"));
  if (e == "torque_constant" && !(param(cf, "kt_ratio") >= 0.5 && param(cf, "kt_ratio") <= 2.0)) return "kt_ratio";
  if (e == "stribeck") {
    const auto& f = c.config.friction(cf.joint0);
    const double fc = f.table_at(c.config.joint(cf.joint0).fixed_temperature_C).fc * f.table_effort_to_Nm();
    if (fc > 0 && !(param(cf, "delta_fs_Nm") <= 3.0 * fc)) return "stribeck extra above 3 fc";
  }
  if (e == "inertia") {
    model::Workspace ws(c.config);
    model::mass_matrix(c.config, ws, home_pose());
    if (!(ws.M(cf.joint0, cf.joint0) + param(cf, "j_kg_m2") > 0.0)) return "effective inertia <= 0";
  }
  return "";
}

Outcome run_case(const Case& c) {
  Outcome o;
  auto fail = [&o](const std::string& s) {
    o.pass = false;
    o.why += (o.why.empty() ? "" : "; ") + s;
  };
  const log::Log lg = testing::simulate(c.truth, c.config, c.ref, c.sim);
  if (const char* dump = std::getenv("FF_LAB_DUMP")) testing::write_log(lg, dump);
  const ffmodel::Prediction p = ffmodel::lablib::predict(c.config, lg).value();
  const auto diag = ffmodel::lablib::diagnose_joints(c.config, lg, p, c.moving_joints0).value().joints;
  const bool verbose = std::getenv("FF_LAB_VERBOSE") != nullptr;
  auto in = [](const std::vector<int>& v, int j) { return std::find(v.begin(), v.end(), j) != v.end(); };
  for (const auto& d : diag) {
    if (verbose) {
      std::printf("    J%d rmse %.4g noise %.4g white %d n %zu:", d.joint0 + 1, d.score.moving.rmse, d.score.noise.sigma,
                  d.score.whiteness.white ? 1 : 0, d.score.moving.n);
      for (std::size_t k = 0; k < std::min<std::size_t>(4, d.candidates.size()); ++k)
        std::printf(" %s%s %.3f (%s)", d.candidates[k].claimed ? "*" : "", d.candidates[k].effect.c_str(),
                    d.candidates[k].explained, d.candidates[k].shape.c_str());
      std::printf("\n");
    }
    const std::string jn = "J" + std::to_string(d.joint0 + 1);
    for (const auto& cand : d.candidates)
      if (cand.claimed)
        if (const std::string b = bound_broken(c, cand); !b.empty()) fail(jn + " claims " + cand.effect + " breaking a bound: " + b);
    const std::string top = d.candidates.empty() ? "-" : d.candidates[0].effect;
    const double top_ex = d.candidates.empty() ? 0.0 : d.candidates[0].explained;
    if (c.effect.empty()) {
      for (const auto& cand : d.candidates) g_null_max_explained = std::max(g_null_max_explained, cand.explained);
      g_null_max_ratio = std::max(g_null_max_ratio, d.score.moving.rmse / d.score.noise.sigma);
      if (!d.at_noise_floor)
        fail(jn + " not at noise floor (rmse/sigma " + std::to_string(d.score.moving.rmse / d.score.noise.sigma) +
             ", white " + std::to_string(d.score.whiteness.white) + ", top " + top + " " + std::to_string(top_ex) + ")");
      for (const auto& cand : d.candidates)
        if (cand.claimed) fail(jn + " claims " + cand.effect);
      continue;
    }
    const bool t1 = in(c.target_joints0, d.joint0), t2 = !c.effect2.empty() && in(c.target2_joints0, d.joint0);
    auto claimed = [&d](const std::string& e) -> const ffmodel::CandidateFit* {
      for (const auto& cand : d.candidates)
        if (cand.claimed && cand.effect == e) return &cand;
      return nullptr;
    };
    if (t1 || t2) {
      // The top candidate is (one of) the hidden effect(s); each hidden effect is claimed here.
      if (!((t1 && top == c.effect) || (t2 && top == c.effect2)) || !d.candidates[0].claimed)
        fail(jn + " top is " + top + " (" + std::to_string(top_ex) + "), expected " + (t1 ? c.effect : c.effect2));
      for (int which = 0; which < 2; ++which) {
        if (!(which == 0 ? t1 : t2)) continue;
        const std::string& e = which == 0 ? c.effect : c.effect2;
        const auto* cf = claimed(e);
        if (!cf) {
          fail(jn + " does not claim " + e);
          continue;
        }
        const auto& chk = which == 0 ? c.check : c.check2;
        if (chk)
          if (const std::string m = chk(*cf); !m.empty()) fail(jn + " " + e + ": " + m);
      }
    } else {
      // The payload acts on every joint: there only payload may be claimed elsewhere.
      const bool arm = c.effect == "payload";
      for (const auto& cand : d.candidates)
        if (cand.claimed && !(arm && cand.effect == "payload"))
          fail(jn + " (no effect) claims " + cand.effect + " " + std::to_string(cand.explained));
    }
  }
  if (!c.effect.empty()) {
    // add the hidden effect(s) in turn; every moving joint ends at the noise.
    model::Model m = c.config;
    std::vector<double> rmse(6, 0.0);
    for (int which = 0; which < 2; ++which) {
      const std::string& e = which == 0 ? c.effect : c.effect2;
      if (e.empty()) continue;
      const bool arm = e == "payload";
      std::vector<int> joints = arm ? std::vector<int>{0, 1, 2, 3, 4, 5} : (which == 0 ? c.target_joints0 : c.target2_joints0);
      auto add = ffmodel::lablib::add_effect(m, lg, e, joints);
      if (!add.ok()) {
        fail("add " + e + ": " + add.error().message);
        return o;
      }
      m = add.value().fitted;
    }
    const ffmodel::Prediction after = ffmodel::lablib::predict(m, lg).value();
    for (int j : c.moving_joints0) {
      const double s = c.sim.current_noise_A[static_cast<std::size_t>(j)];
      const double r = ffmodel::score_joint(lg, after, j).moving.rmse;
      if (!(r <= 1.3 * s)) fail("J" + std::to_string(j + 1) + " after add rmse " + std::to_string(r / s) + " sigma");
    }
  }
  return o;
}

void run_effect(const std::string& effect, int seeds = kSeeds) {
  int passed = 0;
  for (int s = 1; s <= seeds; ++s) {
    const Case c = make_case(effect, static_cast<std::uint64_t>(s));
    const Outcome o = run_case(c);
    if (o.pass) ++passed;
    else std::printf("  %s seed %d FAIL (%s): %s\n", effect.c_str(), s, c.note.c_str(), o.why.c_str());
  }
  const double rate = static_cast<double>(passed) / seeds;
  std::printf("pass rate %s: %d/%d = %.0f %%\n", effect.c_str(), passed, seeds, 100.0 * rate);
  if (effect == "none")
    std::printf("null calibration: max held-out explained %.4f (claim threshold %.2f), max rmse/noise %.3f "
                "(noise-floor factor %.2f)\n",
                g_null_max_explained, ffmodel::kClaimExplained, g_null_max_ratio, ffmodel::kNoiseFloorFactor);
  EXPECT_GE(rate, kRequiredPassRate) << effect;
}

// ---- ffmodel fit (lab/fit.hpp): the whole loop on the same cases ----------------------------
// Fitted on the simulated log, validated on a second run of the same experiment (another noise
// seed, as `fit --validate L2`). Asserts: every hidden effect kept on its joint with the right
// parameters, no other change kept, no kept change raises the validation rmse of any joint
// (recomputed here from the models of the kept steps), and the validation rmse after fit
// <= 1.3 x the true noise on every moving joint. The null case: nothing kept.
// A case's simulated training log and a validation log of another noise seed of it.
template <class C>
std::pair<log::Log, log::Log> training_and_validation_logs(const C& c) {
  log::Log lg = testing::simulate(c.truth, c.config, c.ref, c.sim);
  if (const char* dump = std::getenv("FF_LAB_DUMP")) testing::write_log(lg, dump);
  testing::SimOptions vo = c.sim;
  vo.seed = c.sim.seed + 100000;
  return {std::move(lg), testing::simulate(c.truth, c.config, c.ref, vo)};
}

Outcome run_fit_case(const Case& c) {
  Outcome o;
  auto fail = [&o](const std::string& s) {
    o.pass = false;
    o.why += (o.why.empty() ? "" : "; ") + s;
  };
  const auto logs = training_and_validation_logs(c);
  const log::Log &lg = logs.first, &lv = logs.second;  // lv: captured below
  const auto r = ffmodel::lablib::fit_model(c.config, lg, lv);
  if (!r.ok()) {
    fail("fit: " + r.error().message);
    return o;
  }
  const ffmodel::lablib::FitResult& f = r.value();
  if (std::getenv("FF_LAB_VERBOSE"))
    std::printf("%s", ffmodel::lablib::fit_revisions_text(ffmodel::lablib::fit_revisions_json(f), "A").c_str());
  // Which hidden effects were kept, with their parameters.
  std::vector<bool> found_on1(6, false), found_on2(6, false);
  for (const auto& s : f.steps) {
    if (s.rigid) {
      fail("kept a rigid-body identification");
      continue;
    }
    const auto& a = *s.add;
    if (a.effect == ffmodel::lablib::kRefitFriction) {
      // Re-fits the terms a joint has (adds none): only on a joint that got a hidden effect.
      const int j = a.joints0.front();
      auto on = [j](const std::vector<int>& js) { return std::find(js.begin(), js.end(), j) != js.end(); };
      if (!on(c.target_joints0) && !on(c.target2_joints0)) fail("kept refit_friction on J" + std::to_string(j + 1) + " (no hidden effect)");
      continue;
    }
    const bool arm = a.effect == "payload";
    const std::vector<int> where = arm ? std::vector<int>{-1} : a.joints0;
    for (int j : where) {
      ffmodel::CandidateFit cf;
      cf.effect = a.effect;
      cf.joint0 = j;
      cf.params = a.params;
      const bool t1 = a.effect == c.effect && (arm || std::find(c.target_joints0.begin(), c.target_joints0.end(), j) != c.target_joints0.end());
      const bool t2 = !c.effect2.empty() && a.effect == c.effect2 &&
                      (arm || std::find(c.target2_joints0.begin(), c.target2_joints0.end(), j) != c.target2_joints0.end());
      if (!t1 && !t2) {
        fail("kept " + a.effect + (arm ? "" : " on J" + std::to_string(j + 1)) + " (not hidden)");
        continue;
      }
      const auto& chk = t1 ? c.check : c.check2;
      if (chk)
        if (const std::string m = chk(cf); !m.empty()) fail(a.effect + ": " + m);
      if (j >= 0) (t1 ? found_on1 : found_on2)[static_cast<std::size_t>(j)] = true;
      else (t1 ? found_on1 : found_on2).assign(6, true);
    }
  }
  for (int j : c.target_joints0)
    if (!c.effect.empty() && !found_on1[static_cast<std::size_t>(j)]) fail(c.effect + " not kept on J" + std::to_string(j + 1));
  for (int j : c.target2_joints0)
    if (!found_on2[static_cast<std::size_t>(j)]) fail(c.effect2 + " not kept on J" + std::to_string(j + 1));
  if (c.effect.empty() && !f.steps.empty()) fail("kept " + std::to_string(f.steps.size()) + " change(s) on pure noise");
  // Never raises the validation error: each kept step's models scored here.
  auto val_rmse = [&lv](const model::Model& m) {
    const ffmodel::Prediction p = ffmodel::lablib::predict(m, lv).value();
    std::vector<double> r6;
    for (int j = 0; j < 6; ++j) r6.push_back(ffmodel::score_joint(lv, p, j).moving.rmse);
    return r6;
  };
  // (per revision: the payload with one joint's Kt on top is one change of two steps)
  for (std::size_t k = 0; k < f.steps.size(); ++k) {
    std::size_t e = k;
    while (e + 1 < f.steps.size() && f.steps[e + 1].revision == f.steps[k].revision) ++e;
    const auto b = val_rmse(f.steps[k].before), a = val_rmse(f.steps[e].after);
    k = e;
    for (int j : c.moving_joints0) {
      const auto ju = static_cast<std::size_t>(j);
      if (a[ju] > b[ju] * (1.0 + 1e-9)) fail("a kept step raises J" + std::to_string(j + 1) + "'s validation rmse");
    }
  }
  const auto fin = val_rmse(f.fitted);
  for (int j : c.moving_joints0) {
    const double sg = c.sim.current_noise_A[static_cast<std::size_t>(j)];
    if (!(fin[static_cast<std::size_t>(j)] <= 1.3 * sg))
      fail("J" + std::to_string(j + 1) + " validation rmse after fit " + std::to_string(fin[static_cast<std::size_t>(j)] / sg) + " sigma");
  }
  return o;
}

void run_fit(const std::string& effect, int seeds = kSeeds) {
  int passed = 0;
  const int s0 = std::getenv("FF_LAB_FIRST_SEED") ? std::atoi(std::getenv("FF_LAB_FIRST_SEED")) : 1;
  seeds += s0 - 1;
  for (int s = s0; s <= seeds; ++s) {
    const Case c = make_case(effect, static_cast<std::uint64_t>(s));
    const Outcome o = run_fit_case(c);
    if (o.pass) ++passed;
    else std::printf("  fit %s seed %d FAIL (%s): %s\n", effect.c_str(), s, c.note.c_str(), o.why.c_str());
  }
  const double rate = static_cast<double>(passed) / (seeds - s0 + 1);
  std::printf("fit pass rate %s: %d/%d = %.0f %%\n", effect.c_str(), passed, seeds - s0 + 1, 100.0 * rate);
  EXPECT_GE(rate, kRequiredPassRate) << effect;
}

TEST(HiddenEffectFit, pure_noise_adds_nothing) { run_fit("none"); }
TEST(HiddenEffectFit, two_effects_on_two_joints) { run_fit("two_effects"); }
// Stribeck and a ripple on J1: when the ripple is kept first, add re-fits only the friction terms
// the ripple overlaps, so the eq. (9) table cannot take up the Stribeck dip (it failed 6 / 20
// seeds, all of period 2 pi / 60, while add re-fitted the whole table).
TEST(HiddenEffectFit, two_effects_on_one_joint) { run_fit("two_effects_one_joint"); }
TEST(HiddenEffectFit, kt_error_next_to_payload) { run_fit("kt_next_to_payload"); }
// Dahl / LuGre replacing the Coulomb term and a ripple of 1.3-1.8 repeats, through the whole loop.
TEST(HiddenEffectFit, hysteresis_lugre_replacing_coulomb) { run_fit("hysteresis"); }
TEST(HiddenEffectFit, hysteresis_dahl_replacing_coulomb) { run_fit("hysteresis_dahl"); }
TEST(HiddenEffectFit, position_ripple_1_3_to_1_8_repeats) { run_fit("position_ripple_long"); }
TEST(HiddenEffectFit, payload) { run_fit("payload"); }
TEST(HiddenEffectFit, torque_constant_with_friction_in_A) { run_fit("torque_constant"); }


// Issue 11's J1, small scale: the config's J1 has the right Coulomb (`identify` corrected it)
// and a Stribeck term fitted on the old, 8 % lower Coulomb (extra 1.55 x the truth's, exponent
// 2.5 instead of 2, bench_force's figures); the data come from a plant with that Coulomb and the
// true Stribeck. fit must keep refit_friction on J1, lower J1's validation rmse to its noise,
// and write a Stribeck extra near the truth's.
struct RefitCase {
  model::Model config, truth;
  testing::Reference ref;
  testing::SimOptions sim;
  double delta_true_Nm = 0.0;
};
RefitCase stale_stribeck_case(std::uint64_t seed, bool stale) {
  const model::RobotDescription d = testing::industrial_description();
  RefitCase c;
  auto dd = d;
  for (auto& set : dd.joints[0].friction.sets) set.fc *= 1.08;
  const model::Model base = testing::build(dd);
  const auto& f = base.friction(0);
  const double fc_Nm = f.table_at(base.joint(0).fixed_temperature_C).fc * f.table_effort_to_Nm();
  c.delta_true_Nm = 0.3 * fc_Nm / 1.08;  // mismatch.yaml: 30 % of the config's Coulomb
  c.truth = testing::with_effect(base, 0, {"stribeck", {{"delta_fs_Nm", c.delta_true_Nm}, {"vs_rad_s", 0.1}, {"exponent", 2.0}}});
  c.config = stale ? testing::with_effect(base, 0, {"stribeck", {{"delta_fs_Nm", 1.55 * c.delta_true_Nm}, {"vs_rad_s", 0.104}, {"exponent", 2.5}}})
                   : c.truth;
  c.sim.seed = seed;
  c.sim.current_noise_A = noise_for(c.config);
  c.sim.duration_s = 20.0;
  c.ref = cv_steps({0, 3}, 0.5, {0.6, 0.35, 0.2, 0.12, 0.08, 0.05}, 4.0, c.sim.duration_s);
  return c;
}

double stribeck_delta_Nm(const model::Model& m, int j) {
  const auto& f = m.friction(j);
  for (int e = 0; e < f.effect_count(); ++e)
    if (f.effect(e).kind == EffectKind::stribeck) return f.effect(e).p[0];
  return std::nan("");
}

TEST(HiddenEffectFit, refit_stribeck_fitted_on_a_wrong_coulomb) {
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    SCOPED_TRACE(seed);
    const RefitCase c = stale_stribeck_case(seed, true);
    const auto [lg, lv] = training_and_validation_logs(c);
    const auto r = ffmodel::lablib::fit_model(c.config, lg, lv);
    ASSERT_TRUE(r.ok()) << r.error().message;
    const auto& f = r.value();
    if (std::getenv("FF_LAB_VERBOSE"))
      std::printf("%s", ffmodel::lablib::fit_revisions_text(ffmodel::lablib::fit_revisions_json(f), "A").c_str());
    bool refit = false;
    for (const auto& s : f.steps)
      if (s.add && s.add->effect == ffmodel::lablib::kRefitFriction && s.add->joints0 == std::vector<int>{0}) {
        refit = true;
        EXPECT_GE(s.add->explained, ffmodel::lablib::kClaimExplained);
      }
    EXPECT_TRUE(refit) << "refit_friction not kept on J1";
    EXPECT_LT(f.val_after[0], f.val_before[0]);
    EXPECT_LE(f.val_after[0], 1.3 * c.sim.current_noise_A[0]);
    EXPECT_LE(f.val_after[3], f.val_before[3] * (1.0 + 1e-12));
    EXPECT_NEAR(stribeck_delta_Nm(f.fitted, 0), c.delta_true_Nm, 0.15 * c.delta_true_Nm);
  }
}

// The refit is not a way around the claim rule: with the config's Stribeck right (config =
// truth), the data are noise around it and nothing is kept.
TEST(HiddenEffectFit, refit_keeps_nothing_when_the_friction_is_right) {
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    SCOPED_TRACE(seed);
    const RefitCase c = stale_stribeck_case(seed, false);
    const auto [lg, lv] = training_and_validation_logs(c);
    const auto r = ffmodel::lablib::fit_model(c.config, lg, lv);
    ASSERT_TRUE(r.ok()) << r.error().message;
    for (const auto& s : r.value().steps) ADD_FAILURE() << "kept " << (s.add ? s.add->effect : "rigid_body");
  }
}

// The Stribeck bound of docs/lab-effects.md ("Stribeck extra <= 3 x fc") and the resolved
// velocity range, named by judge; and add refuses a Stribeck beyond 3 x the Coulomb level it
// writes with it (a plant with a 5 fc Stribeck on J4), naming the bound.
TEST(LabBounds, stribeck_beyond_the_bounds_is_rejected_with_the_bound) {
  using ffmodel::lablib::judge;
  ffmodel::lablib::PlausibilityContext pc;
  pc.coulomb_Nm = 10.0;
  pc.peak_torque_Nm = 1000.0;
  pc.stribeck_v_scored_min_rad_s = 0.0314;
  pc.stribeck_v_scored_max_rad_s = 1.0;
  const auto ok = judge("stribeck", {{"delta_fs_Nm", 29.0}, {"vs_rad_s", 0.03}, {"exponent", 2.0}}, pc);
  EXPECT_TRUE(ok.ok) << ok.bound;
  const auto big = judge("stribeck", {{"delta_fs_Nm", 31.0}, {"vs_rad_s", 0.03}, {"exponent", 2.0}}, pc);
  EXPECT_FALSE(big.ok);
  EXPECT_NE(big.bound.find("<= 3 x fc"), std::string::npos) << big.bound;
  // 237 Nm at 0.015 rad/s, scored from 0.031 rad/s: exp(-(0.0314/0.015)^2) = 0.013 of the extra seen.
  pc.coulomb_Nm = 100.0;
  const auto slow = judge("stribeck", {{"delta_fs_Nm", 237.0}, {"vs_rad_s", 0.015}, {"exponent", 2.0}}, pc);
  EXPECT_FALSE(slow.ok);
  EXPECT_NE(slow.bound.find("resolved by the log"), std::string::npos) << slow.bound;
  const auto fast = judge("stribeck", {{"delta_fs_Nm", 10.0}, {"vs_rad_s", 2.0}, {"exponent", 2.0}}, pc);
  EXPECT_FALSE(fast.ok);

  const model::RobotDescription d = testing::industrial_description();
  const model::Model config = testing::build(d);
  const auto& f3 = config.friction(3);
  const double fc3 = f3.table_at(config.joint(3).fixed_temperature_C).fc * f3.table_effort_to_Nm();
  const model::Model truth = testing::with_effect(config, 3, {"stribeck", {{"delta_fs_Nm", 5.0 * fc3}, {"vs_rad_s", 0.1}, {"exponent", 2.0}}});
  testing::SimOptions so;
  so.seed = 1;
  so.current_noise_A = noise_for(config);
  so.duration_s = 20.0;
  const log::Log lg = testing::simulate(truth, config, cv_steps({3, 5}, 0.5, {0.6, 0.35, 0.2, 0.12, 0.08, 0.05}, 4.0, so.duration_s), so);
  const auto r = ffmodel::lablib::add_effect(config, lg, "stribeck", {3});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("<= 3 x fc"), std::string::npos) << r.error().message;
}

// A log may state its own rest threshold (lab/predict.hpp kRestThresholdMetaKey: a
// friction-identification run with creeping speeds): every joint's threshold is then the log's,
// its rows above it scored; a value that is not a speed > 0 is an error naming the key.
TEST(LabRest, a_log_states_its_rest_threshold) {
  const model::Model m = testing::build(testing::industrial_description());
  testing::SimOptions so;
  so.current_noise_A = noise_for(m);
  so.duration_s = 12.0;
  log::Log lg = testing::simulate(m, m, cv_steps({0}, 0.05, {0.02, 0.008}, 1.0, so.duration_s), so);
  const auto p0 = ffmodel::lablib::predict(m, lg);
  ASSERT_TRUE(p0.ok()) << p0.error().message;
  EXPECT_DOUBLE_EQ(p0.value().rest_threshold_rad_s[0], ffmodel::lablib::rest_threshold_rad_s(m, 0));
  EXPECT_EQ(p0.value().excluded_at_rest[0], lg.rows) << "0.02 rad/s is below J1's default 31 mrad/s";
  lg.meta[ffmodel::lablib::kRestThresholdMetaKey] = "0.004";
  const auto p1 = ffmodel::lablib::predict(m, lg);
  ASSERT_TRUE(p1.ok()) << p1.error().message;
  for (int j = 0; j < 6; ++j) EXPECT_DOUBLE_EQ(p1.value().rest_threshold_rad_s[static_cast<std::size_t>(j)], 0.004);
  EXPECT_LT(p1.value().excluded_at_rest[0], lg.rows / 2) << "the creeping speeds are scored";
  lg.meta[ffmodel::lablib::kRestThresholdMetaKey] = "-1";
  const auto p2 = ffmodel::lablib::predict(m, lg);
  ASSERT_FALSE(p2.ok());
  EXPECT_NE(p2.error().message.find(ffmodel::lablib::kRestThresholdMetaKey), std::string::npos) << p2.error().message;
}

TEST(HiddenEffect, null_case_is_at_noise_floor_everywhere) { run_effect("none"); }
TEST(HiddenEffect, stribeck) { run_effect("stribeck"); }
TEST(HiddenEffect, velocity_poly) { run_effect("velocity_poly"); }
TEST(HiddenEffect, load_friction) { run_effect("load_friction"); }
TEST(HiddenEffect, hysteresis_lugre_replacing_coulomb) { run_effect("hysteresis"); }
TEST(HiddenEffect, hysteresis_dahl_replacing_coulomb) { run_effect("hysteresis_dahl"); }
TEST(HiddenEffect, position_ripple_1_3_to_1_8_repeats) { run_effect("position_ripple_long"); }
// diagnose alone cannot do this one: with a Kt error on one pitch joint the arm-level payload
// fit is pulled by that joint and refuted by the others (seeds 1-4: 0 / 4). fit does it
// (HiddenEffectFit.kt_error_next_to_payload: the payload without that joint, its Kt on top).
// Run with --gtest_also_run_disabled_tests to see diagnose's answer.
TEST(HiddenEffect, DISABLED_kt_error_next_to_payload) { run_effect("kt_next_to_payload"); }
TEST(HiddenEffect, two_effects_on_two_joints) { run_effect("two_effects"); }
TEST(HiddenEffect, inertia) { run_effect("inertia"); }
TEST(HiddenEffect, temperature_viscous) { run_effect("temperature_viscous"); }
TEST(HiddenEffect, position_ripple) { run_effect("position_ripple"); }
TEST(HiddenEffect, payload) { run_effect("payload"); }
TEST(HiddenEffect, torque_constant_with_friction_in_A) { run_effect("torque_constant"); }
TEST(HiddenEffect, current_offset) { run_effect("current_offset"); }

}  // namespace
}  // namespace ff
