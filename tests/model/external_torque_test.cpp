// The external-torque estimators of model/external_torque.hpp: the C^T dq identity against a
// numerically built Christoffel matrix; the momentum observer's first-order convergence on a
// known constant external torque (time constant 1/K) and its zero estimate in free motion
// with a perfect model, both on the plant (model/plant.hpp); the quasi-static estimator's
// reference; the friction model's sign (commanded velocity, the effects' odd part) and load
// torque; the config key; no allocation.
#include "alloc_counter.hpp"
#include "config/robot_loader.hpp"
#include "model/external_torque.hpp"
#include "model/plant.hpp"
#include "model/rnea.hpp"
#include "model/wrench.hpp"
#include "random_robot.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

namespace ff::model {
namespace {

using namespace std::chrono_literals;

// dM/dq_k by a central difference (the oracle; independent step from the code's).
MatJ dM_dq(const Model& m, Workspace& ws, const VecJ& q, int k) {
  const double e = 1e-5;
  VecJ qp = q, qm = q;
  qp[k] += e;
  qm[k] -= e;
  mass_matrix(m, ws, qp);
  const MatJ Mp = ws.M;
  mass_matrix(m, ws, qm);
  return (Mp - ws.M) / (2.0 * e);
}

// Christoffel C(q, dq): C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k.
MatJ christoffel_C(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq) {
  const int n = m.joints();
  std::vector<MatJ> d(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) d[static_cast<size_t>(k)] = dM_dq(m, ws, q, k);
  MatJ C = MatJ::Zero(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k)
        C(i, j) += 0.5 * (d[k](i, j) + d[j](i, k) - d[i](j, k)) * dq[k];
  return C;
}

TEST(ExternalTorque, coriolis_transpose_identity_matches_the_christoffel_matrix) {
  for (int n : {6, 7}) {
    for (unsigned seed = 1; seed <= 8; ++seed) {
      const Model m = testing::build_or_die(testing::random_robot(seed + 100 * n, n));
      Workspace ws(m);
      std::mt19937 rng(seed);
      const VecJ q = testing::random_vec(rng, n, 3.0);
      const VecJ dq = testing::random_vec(rng, n, 2.0);
      const MatJ C = christoffel_C(m, ws, q, dq);
      // The numerical C is the RNEA's: C dq equals coriolis_torque().
      coriolis_torque(m, ws, q, dq);
      const VecJ Cdq = ws.tau;
      const double scale = std::max(1.0, Cdq.cwiseAbs().maxCoeff());
      EXPECT_LT((C * dq - Cdq).cwiseAbs().maxCoeff(), 1e-6 * scale) << "n " << n << " seed " << seed;
      VecJ CTdq;
      coriolis_transpose_torque(m, ws, q, dq, CTdq);
      const VecJ ref = C.transpose() * dq;
      EXPECT_LT((CTdq - ref).cwiseAbs().maxCoeff(), 1e-6 * std::max(1.0, ref.cwiseAbs().maxCoeff()))
          << "n " << n << " seed " << seed << "\n" << CTdq.transpose() << "\n" << ref.transpose();
      // Equivalent form: C^T dq = d/dq (dq^T M dq / 2) (gradient of the kinetic energy).
      VecJ grad(n);
      for (int k = 0; k < n; ++k) grad[k] = 0.5 * dq.dot(dM_dq(m, ws, q, k) * dq);
      EXPECT_LT((CTdq - grad).cwiseAbs().maxCoeff(), 1e-6 * std::max(1.0, grad.cwiseAbs().maxCoeff()));
    }
  }
}

TEST(ExternalTorque, coriolis_transpose_is_zero_at_rest) {
  const Model m = testing::build_or_die(testing::random_robot(3, 6));
  Workspace ws(m);
  std::mt19937 rng(3);
  VecJ out;
  coriolis_transpose_torque(m, ws, testing::random_vec(rng, 6, 2.0), VecJ::Zero(6), out);
  EXPECT_EQ(out.cwiseAbs().maxCoeff(), 0.0);
}

// A plant (truth = the model unless changed) held by a PD controller around q0 with gravity
// feed-forward from the model, sampled every 1 ms; estimators fed from its measurements.
struct Rig {
  Model model;
  PlantSim plant;
  Workspace ws;
  Rig(const Model& m, const Model& truth, const PlantOptions& o = {})
      : model(m), plant(truth, o), ws(m) {}

  ExternalTorqueInput sample() {
    const PlantMeasurement me = plant.measure();
    ExternalTorqueInput in;
    const int n = model.joints();
    in.q_rad = me.q_rad;
    in.dq_rad_s = me.dq_rad_s;
    in.temp_C = me.temperature_C;
    in.tau_motor_Nm.resize(n);
    for (int j = 0; j < n; ++j) in.tau_motor_Nm[j] = motor_torque_from_current_Nm(model, j, me.current_A[j]);
    return in;
  }
  // PD towards q_ref(t) with gravity from the model; per joint stiffness kp (capped at
  // 0.2 M_jj / h^2) and damping ratio zeta, so every joint settles whatever its inertia.
  void control(const ExternalTorqueInput& in, const VecJ& q_ref, double kp, double zeta) {
    mass_matrix(model, ws, in.q_rad);
    const VecJ Md = ws.M.diagonal();
    gravity_torque(model, ws, in.q_rad);
    for (int j = 0; j < model.joints(); ++j) {
      const double k = std::min(kp, 0.2 * Md[j] / 1e-6);
      const double d = std::min(2.0 * zeta * std::sqrt(k * Md[j]), 0.5 * Md[j] / 1e-3);
      plant.set_torque_command(j, ws.tau[j] + k * (q_ref[j] - in.q_rad[j]) - d * in.dq_rad_s[j]);
    }
  }
};

// The plant without its reversal stick (a frictionless joint that reverses is otherwise
// stopped dead for a substep: an impulse no model has).
PlantOptions no_reversal_stick() {
  PlantOptions o;
  o.stick_velocity_rad_s = 1e-12;
  return o;
}

RobotDescription arm(unsigned seed, int n) {
  RobotDescription d = testing::random_robot(seed, n);
  for (auto& j : d.joints) {
    j.kt_joint_Nm_per_A = 20.0;
    j.peak_current_A = 1000.0;  // never saturates in these tests
  }
  return d;
}

// Step response of the observer with gain K: the arm held by a PD controller, settled for
// 0.2 s, then a constant external torque from the step after sample k_on.
// detection (with Kc): the detection residual of the same run.
std::vector<VecJ> step_response(const Model& m, const VecJ& q0, const VecJ& tau_e, double K,
                                int k_on, int steps, double Kc = 150.0, std::vector<VecJ>* detection = nullptr) {
  Rig rig(m, m, no_reversal_stick());
  rig.plant.reset(q0);
  MomentumObserver obs(m);
  for (int j = 0; j < m.joints(); ++j) {
    obs.set_gain(j, K);
    obs.set_detection_gain(j, Kc);
  }
  ExternalTorqueEstimate est, det;
  std::vector<VecJ> r;
  for (int k = 0; k < steps; ++k) {
    if (k == k_on) rig.plant.set_external_torque(tau_e);
    const ExternalTorqueInput in = rig.sample();
    obs.update(m, in, 1ms, est, &det);
    r.push_back(est.tau_ext_Nm);
    if (detection) detection->push_back(det.tau_ext_Nm);
    for (int j = 0; j < m.joints(); ++j) EXPECT_GE(det.band_Nm[j], 0.0);
    rig.control(in, q0, 200.0, 1.0);
    rig.plant.step(1ms);
  }
  return r;
}

TEST(MomentumObserver, converges_on_a_constant_external_torque_with_time_constant_one_over_K) {
  const Model m = testing::build_or_die(arm(5, 6));
  EXPECT_EQ(MomentumObserver(m).gain_per_s(0), 50.0);  // the config default
  std::mt19937 rng(5);
  const VecJ q0 = testing::random_vec(rng, 6, 1.0);
  VecJ tau_e(6);
  tau_e << 8.0, -5.0, 4.0, -2.0, 1.5, -1.0;
  const int k_on = 200;
  EXPECT_EQ(MomentumObserver(m).detection_gain_per_s(0), 150.0);  // the config default
  for (double K : {50.0, 200.0}) {
    // The detection residual is the same equation with its own gain: in the same run it
    // follows with 1/Kc (the K = 50 run: far ahead of the estimate).
    const double Kc = 250.0;
    std::vector<VecJ> rd;
    const std::vector<VecJ> r = step_response(m, q0, tau_e, K, k_on, 800, Kc, &rd);
    const auto at = [&](double gain) { return static_cast<size_t>(k_on + std::lround(1000.0 / gain)); };
    for (int j = 0; j < 6; ++j) {
      EXPECT_NEAR(rd[at(Kc)][j] / tau_e[j], 1.0 - std::exp(-1.0), 0.02) << "Kc, joint " << j;
      EXPECT_NEAR(rd[at(K)][j] / tau_e[j], 1.0 - std::exp(-Kc / K), 0.02) << "Kc at 1/K, joint " << j;
      EXPECT_NEAR(rd.back()[j], tau_e[j], 0.01 * std::abs(tau_e[j])) << "Kc, joint " << j;
    }
    EXPECT_LT(r[k_on].cwiseAbs().maxCoeff(), 0.02) << "K " << K;  // before the push: nothing
    // Discrete first-order response: N samples after k_on (the push acts over N plant
    // steps) r = 1 - exp(-K h N); one time constant: 63 %, five: 99.3 %.
    const int tc = static_cast<int>(std::lround(1000.0 / K));
    for (int j = 0; j < 6; ++j) {
      EXPECT_NEAR(r[static_cast<size_t>(k_on + tc)][j] / tau_e[j], 1.0 - std::exp(-1.0), 0.02)
          << "K " << K << " joint " << j;
      EXPECT_NEAR(r[static_cast<size_t>(k_on + 5 * tc)][j] / tau_e[j], 1.0 - std::exp(-5.0), 0.01)
          << "K " << K << " joint " << j;
      EXPECT_NEAR(r.back()[j], tau_e[j], 0.01 * std::abs(tau_e[j])) << "K " << K << " joint " << j;
    }
  }
}

TEST(MomentumObserver, zero_estimate_in_free_motion_with_a_perfect_model) {
  for (int n : {6, 7}) {
    RobotDescription d = arm(7 + n, n);
    for (auto& j : d.joints) {
      j.friction.effort_unit = EffortUnit::torque_Nm;
      j.friction.velocity_unit = VelocityUnit::rad_s;
      j.friction.sets = {{25.0, 0.0, 2.0, 0.0, 0.0}};  // viscous only: the model is exact
    }
    const Model m = testing::build_or_die(d);
    Rig rig(m, m, no_reversal_stick());
    std::mt19937 rng(n);
    const VecJ q0 = testing::random_vec(rng, n, 1.0);
    rig.plant.reset(q0);
    MomentumObserver obs(m);
    QuasiStaticEstimator qs(m);
    ExternalTorqueEstimate est, est_qs;
    double worst = 0.0, peak_torque = 0.0, worst_qs = 0.0;
    for (int k = 0; k < 3000; ++k) {
      const double t = 1e-3 * k;
      VecJ q_ref = q0;
      for (int j = 0; j < n; ++j) q_ref[j] += 0.5 * std::sin(2.0 * t + j);  // ~1 rad/s, accelerating
      const ExternalTorqueInput in = rig.sample();
      obs.update(m, in, 1ms, est);
      qs.update(m, in, est_qs);
      if (k > 100) {
        worst = std::max(worst, est.tau_ext_Nm.cwiseAbs().maxCoeff());
        worst_qs = std::max(worst_qs, est_qs.tau_ext_Nm.cwiseAbs().maxCoeff());
        peak_torque = std::max(peak_torque, in.tau_motor_Nm.cwiseAbs().maxCoeff());
      }
      rig.control(in, q_ref, 400.0, 1.0);
      rig.plant.step(1ms);
    }
    // Residual: the plant's integration (semi-implicit Euler) against the observer's
    // trapezoid, well below 1 % of the motor torque.
    EXPECT_LT(worst, 0.002 * peak_torque) << "n " << n << " worst " << worst << " peak " << peak_torque;
    // The quasi-static estimate ignores M ddq + C dq: it does see a torque (the thesis's
    // limitation 2, "the robot should not move and accelerate too fast").
    EXPECT_GT(worst_qs, 10.0 * worst) << "n " << n;
  }
}

TEST(MomentumObserver, sensor_noise_passes_attenuated_and_the_band_covers_true_friction_error) {
  // Coulomb + viscous friction, the truth 10 % stronger than the model (delta 0.15 covers it).
  RobotDescription d = arm(11, 6);
  for (auto& j : d.joints) {
    j.friction.effort_unit = EffortUnit::torque_Nm;
    j.friction.velocity_unit = VelocityUnit::rad_s;
    j.friction.sets = {{25.0, 3.0, 2.0, 0.0, 0.0}};
    j.compensation.sigmoid_b_s_per_rad = 200.0;
  }
  const Model m = testing::build_or_die(d);
  RobotDescription dt = d;
  for (auto& j : dt.joints) j.friction.sets = {{25.0, 3.3, 2.2, 0.0, 0.0}};
  const Model truth = testing::build_or_die(dt);
  PlantOptions o;
  for (int j = 0; j < 6; ++j) o.joint[j].current_noise_A = 0.01;
  Rig rig(m, truth, o);
  std::mt19937 rng(11);
  const VecJ q0 = testing::random_vec(rng, 6, 1.0);
  rig.plant.reset(q0);
  MomentumObserver obs(m);
  ExternalTorqueEstimate est;
  int inside = 0, total = 0;
  for (int k = 0; k < 4000; ++k) {
    const double t = 1e-3 * k;
    VecJ q_ref = q0;
    for (int j = 0; j < 6; ++j) q_ref[j] += 0.4 * std::sin(1.5 * t + j);
    const ExternalTorqueInput in = rig.sample();
    obs.update(m, in, 1ms, est);
    if (k > 200) {
      for (int j = 0; j < 6; ++j) {
        ++total;
        // Noise allowance: 0.01 A x 20 Nm/A through the observer's filter, 4 sigma.
        if (std::abs(est.tau_ext_Nm[j]) <= est.band_Nm[j] + 0.2) ++inside;
      }
    }
    rig.control(in, q_ref, 400.0, 1.0);
    rig.plant.step(1ms);
  }
  EXPECT_GE(inside, static_cast<int>(0.99 * total)) << inside << " of " << total;
}

TEST(QuasiStaticEstimator, referenced_at_the_pre_contact_point_reads_the_push) {
  RobotDescription d = arm(13, 6);
  for (auto& j : d.joints) {
    j.friction.effort_unit = EffortUnit::torque_Nm;
    j.friction.velocity_unit = VelocityUnit::rad_s;
    j.friction.sets = {{25.0, 0.0, 1.0, 0.0, 0.0}};
  }
  const Model m = testing::build_or_die(d);
  // The truth's links are 5 % heavier: a constant gravity bias at the held pose.
  Model truth = m;
  for (int i = 0; i < 6; ++i) {
    LinkInertia l = m.link_without_payload(i);
    l.mass_kg *= 1.05;
    l.inertia_com_kg_m2 *= 1.05;
    truth.set_link(i, l);
  }
  Rig rig(m, truth, no_reversal_stick());
  std::mt19937 rng(13);
  const VecJ q0 = testing::random_vec(rng, 6, 1.0);
  rig.plant.reset(q0);
  QuasiStaticEstimator qs(m);
  ExternalTorqueEstimate est;
  VecJ tau_e(6);
  tau_e << 6.0, -4.0, 3.0, -2.0, 1.0, -1.0;
  VecJ unreferenced;
  for (int k = 0; k < 3000; ++k) {
    if (k == 1000) qs.capture_reference();  // held still: the pre-contact point
    if (k == 1500) rig.plant.set_external_torque(tau_e);
    const ExternalTorqueInput in = rig.sample();
    qs.update(m, in, est);
    if (k == 999) unreferenced = est.tau_ext_Nm;
    rig.control(in, q0, 1000.0, 1.0);  // stiff hold: the push barely moves the arm
    rig.plant.step(1ms);
  }
  EXPECT_TRUE(qs.referenced());
  EXPECT_GT(unreferenced.cwiseAbs().maxCoeff(), 0.1);  // the mass error, before referencing
  for (int j = 0; j < 6; ++j)
    EXPECT_NEAR(est.tau_ext_Nm[j], tau_e[j], 0.02 * std::abs(tau_e[j]) + 0.05) << "joint " << j;
}

// A 6-axis arm with Coulomb 20 Nm + viscous 1 Nm s/rad on every joint, delta 0.15, and extra
// effects on joint 0 (Stribeck 6 Nm at vs 0.03 rad/s, load friction mu 0.05).
Model friction_arm() {
  RobotDescription d = arm(19, 6);
  for (auto& j : d.joints) {
    j.friction.effort_unit = EffortUnit::torque_Nm;
    j.friction.velocity_unit = VelocityUnit::rad_s;
    j.friction.sets = {{25.0, 20.0, 1.0, 0.0, 0.0}};
    j.compensation.friction_uncertainty = 0.15;
  }
  d.joints[0].effects = {{"stribeck", {{"delta_fs_Nm", 6.0}, {"vs_rad_s", 0.03}}}, {"load_friction", {{"mu", 0.05}}}};
  return testing::build_or_die(d);
}

TEST(ModelFriction, coulomb_sign_from_the_commanded_velocity_where_the_measured_one_gives_none) {
  const Model m = friction_arm();
  const int j = 2;  // table friction only
  double f = 0, band = 0;
  // At rest without a command: no sign, the whole static friction in the band.
  model_friction_with_band(m, j, 0.1, 0.0, 25.0, &f, &band);
  EXPECT_NEAR(f, 0.0, 1e-6);
  EXPECT_NEAR(band, 1.15 * 20.0, 1e-6);
  // At rest, commanded +-0.1 rad/s: the commanded direction's Coulomb torque; the band keeps the
  // stiction term (a joint at rest may hold anything within its breakaway).
  for (double v_ref : {0.1, -0.1}) {
    model_friction_with_band(m, j, 0.1, 0.0, 25.0, &f, &band, v_ref);
    EXPECT_NEAR(f, 20.0 * std::tanh(v_ref / kEstimatorSignSpeed_rad_s), 1e-6) << v_ref;
    EXPECT_GE(band, 1.15 * 20.0) << v_ref;
  }
  // Sliding: the measured direction wins over a command the other way.
  double f_free = 0;
  model_friction_with_band(m, j, 0.1, 0.2, 25.0, &f, &band, -0.2);
  model_friction_with_band(m, j, 0.1, 0.2, 25.0, &f_free, &band);
  EXPECT_NEAR(f, 20.0 + 0.2, 1e-6);
  EXPECT_NEAR(f, f_free, 1e-6);
}

TEST(ModelFriction, odd_effects_take_the_smoothed_sign_and_the_stiction_band) {
  const Model m = friction_arm();
  double f = 0, band = 0;
  // Sliding at 0.1 rad/s both ways: the physical model (Stribeck, load friction) exactly.
  for (double v : {0.1, -0.1, 0.02}) {
    model_friction_with_band(m, 0, 0.3, v, 25.0, &f, &band, std::nan(""), 40.0);
    EffectInput in;
    in.q_rad = 0.3;
    in.dq_rad_s = v;
    in.temp_C = 25.0;
    in.load_Nm = 40.0;
    EXPECT_NEAR(f, m.friction(0).torque_Nm(in, {}), 1e-6) << v;
  }
  // Around zero the Stribeck term follows the smoothed sign: no jump of 2 (fc + fs) between
  // two speeds inside the encoder's noise.
  double fp = 0, fn = 0;
  model_friction_with_band(m, 0, 0.3, 1e-5, 25.0, &fp, &band);
  model_friction_with_band(m, 0, 0.3, -1e-5, 25.0, &fn, &band);
  EXPECT_LT(std::abs(fp - fn), 0.02 * 2 * 26.0);
  // At rest with a command, the odd part at the commanded speed (what a stuck joint holds of the
  // controller's feed-forward), not at zero: (20 + 6 exp(-(v_ref / 0.03)^2)) s(v_ref).
  for (double v_ref : {0.1, 0.01}) {
    model_friction_with_band(m, 0, 0.3, 0.0, 25.0, &f, &band, v_ref);
    EXPECT_NEAR(f, (20.0 + 6.0 * std::exp(-std::pow(v_ref / 0.03, 2.0))) * std::tanh(v_ref / kEstimatorSignSpeed_rad_s),
                1e-6) << v_ref;
  }
  // At rest the band holds the breakaway: Coulomb + Stribeck (+ the load friction).
  model_friction_with_band(m, 0, 0.3, 0.0, 25.0, &f, &band, std::nan(""), 40.0);
  EXPECT_NEAR(band, 1.15 * (20.0 + 6.0 + 0.05 * 40.0), 1e-6);
}

TEST(ModelFriction, estimators_give_load_friction_its_load_torque) {
  const Model m = friction_arm();
  ASSERT_TRUE(friction_uses_load(m));
  Workspace ws(m);
  std::mt19937 rng(19);
  ExternalTorqueInput in;
  in.q_rad = testing::random_vec(rng, 6, 1.0);
  in.dq_rad_s = testing::random_vec(rng, 6, 0.5);
  in.dq_rad_s[0] = 0.3;
  in.tau_motor_Nm = testing::random_vec(rng, 6, 30.0);
  in.temp_C = VecJ::Constant(6, 25.0);
  QuasiStaticEstimator qs(m);
  ExternalTorqueEstimate est;
  qs.update(m, in, est);
  // By hand: load = C dq + G (the lab's, tools/ffmodel/lab/predict.cpp), eq. 7.4 unreferenced.
  inverse_dynamics(m, ws, in.q_rad, in.dq_rad_s, VecJ::Zero(6));
  const double load = ws.tau[0];
  gravity_torque(m, ws, in.q_rad);
  double f = 0, band = 0;
  model_friction_with_band(m, 0, in.q_rad[0], in.dq_rad_s[0], 25.0, &f, &band, std::nan(""), load);
  EXPECT_NEAR(est.tau_ext_Nm[0], -(in.tau_motor_Nm[0] - ws.tau[0] - f), 1e-9);
  double f0 = 0;
  model_friction_with_band(m, 0, in.q_rad[0], in.dq_rad_s[0], 25.0, &f0, &band);
  EXPECT_GT(std::abs(f - f0), 0.01 * std::abs(load));  // the load term is there
}

// The shipped robot file with joint 1's compensation line extended by `extra` (e.g.
// ", observer_gain_per_s: 120"), loaded.
config::LoadResult robot_with_joint1(const std::string& extra) {
  const std::string path = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  std::string text = ss.str();
  const std::string key = "friction_uncertainty: 0.15, wall_zone_deg: 3";
  const auto at = text.find(key + "}");
  EXPECT_NE(at, std::string::npos) << "no '" << key << "}' in " << path;
  if (at != std::string::npos) text.insert(at + key.size(), extra);
  return config::load_robot_text(text, "robot.yaml");
}

TEST(ExternalTorqueConfig, observer_gains_are_read_with_a_default_and_a_range) {
  const config::LoadResult plain = robot_with_joint1("");
  ASSERT_TRUE(plain.robot);
  EXPECT_EQ(plain.robot->joints[0].compensation.observer_gain_per_s, 50.0);
  EXPECT_EQ(plain.robot->joints[0].compensation.contact_observer_gain_per_s, 150.0);
  // The estimate's gain and the detection residual's gain, each its own key.
  for (const char* key : {"observer_gain_per_s", "contact_observer_gain_per_s"}) {
    const bool detection = std::string(key) == "contact_observer_gain_per_s";
    const config::LoadResult lr = robot_with_joint1(std::string(", ") + key + ": 120");
    ASSERT_TRUE(lr.robot) << key;
    const model::JointCompensation& c0 = lr.robot->joints[0].compensation;
    EXPECT_EQ(detection ? c0.contact_observer_gain_per_s : c0.observer_gain_per_s, 120.0) << key;
    EXPECT_EQ(detection ? c0.observer_gain_per_s : c0.contact_observer_gain_per_s, detection ? 50.0 : 150.0) << key;
    EXPECT_EQ(lr.robot->joints[1].compensation.observer_gain_per_s, 50.0) << key;
    for (const char* bad : {": 0", ": 5000"}) {
      const config::LoadResult lb = robot_with_joint1(std::string(", ") + key + bad);
      ASSERT_FALSE(lb.robot) << key << bad;
      ASSERT_FALSE(lb.errors.empty());
      EXPECT_NE(lb.errors[0].message.find(key), std::string::npos) << lb.errors[0].message;
    }
  }
}

TEST(ExternalTorqueNoAlloc, estimators_and_wrench_allocate_nothing) {
  RobotDescription d = arm(17, 7);
  for (auto& j : d.joints) {
    j.friction.sets = {{20.0, 0.5, 1e-3, 1e-6, 0}};
    j.effects = {{"stribeck", {{"delta_fs_Nm", 2.0}, {"vs_rad_s", 0.05}}}, {"load_friction", {{"mu", 0.02}}}};
  }
  const Model m = testing::build_or_die(d);
  Workspace ws(m);
  MomentumObserver obs(m);
  QuasiStaticEstimator qs(m);
  std::mt19937 rng(17);
  std::vector<ExternalTorqueInput> ins;
  for (int k = 0; k < 32; ++k) {
    ExternalTorqueInput in;
    in.q_rad = testing::random_vec(rng, 7, 2.0);
    in.dq_rad_s = testing::random_vec(rng, 7, 1.0);
    in.tau_motor_Nm = testing::random_vec(rng, 7, 20.0);
    in.temp_C = VecJ::Constant(7, 30.0);
    if (k % 2) in.dq_ref_rad_s = testing::random_vec(rng, 7, 1.0);  // commanded sign on half the cycles
    ins.push_back(in);
  }
  ExternalTorqueEstimate est, est_qs;
  WrenchEstimate w;
  VecJ ct;
  qs.capture_reference();
  ff::testing::AllocationScope scope;
  for (int k = 0; k < 1000; ++k) {
    const ExternalTorqueInput& in = ins[static_cast<size_t>(k % 32)];
    obs.update(m, in, 1ms, est);
    qs.update(m, in, est_qs);
    coriolis_transpose_torque(m, ws, in.q_rad, in.dq_rad_s, ct);
    wrench_from_joint_torque(m, ws, in.q_rad, est.tau_ext_Nm, est.band_Nm, WrenchPoint::flange, {}, w);
  }
  EXPECT_EQ(scope.count(), 0u);
}

}  // namespace
}  // namespace ff::model
