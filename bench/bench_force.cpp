// The force-estimation benchmark (issue 11, layout of thesis 001 Table 8.2): the quasi-static
// estimator (thesis eq. 7.4-7.5) and the momentum observer (model/external_torque.hpp), each
// mapped to a flange wrench (model/wrench.hpp), scored against the plant's truth. In process:
// model::PlantSim stepped at 1 kHz on simulated time, no daemon, no bus.
//
//   build/bench/bench_force [--free-s SECONDS] [--sign reference|measured] [--identify-s SECONDS]
//                           [--refit identify,fit | --no-refit] [--plant FILE] [--hold-dither V,F]
//     --free-s      length of the free-motion playback for the false-detection count (default
//                   600 s: the 10 minutes)
//     --sign        the estimators' Coulomb sign: reference (default: the measured velocity,
//                   else the commanded one, ExternalTorqueInput::dq_ref_rad_s) or measured only
//     --identify-s  length of the lab refit's identification run (default 120 s)
//     --refit       the lab refit's commands, in order (default fit,identify,fit); --no-refit: none
//     --plant       plant file (default config/plants/mismatch.yaml: the shipped 6-axis arm against
//                   a truth with friction x0.90..1.10, Stribeck on joints 1, 4, 6, links 2 % heavier,
//                   the drives' current noise and quantisation)
//     --hold-dither the held cases' sensing dither (docs/physics.md X8): speed amplitude V rad/s
//                   and frequency F Hz (default 0.05,8: +-1 mrad); V = 0: the dithered cases
//                   are not run
//
// Control: computed torque on the *model* (M(q)(ddq_ref + Kp e + Kd de) + C dq + G + f(dq_ref)),
// Kp = (2 pi 4 Hz)^2, Kd = 2 x 2 pi 4 Hz, from noisy measurements. Motion (sinusoidal and free):
// every joint q0 + A sin(w t + phase), TCP speed <= 250 mm/s (printed). Contact: a force at a
// tool point 0.15 m beyond the flange along its z axis, applied as the flange wrench
// [F; r x F] (so the moments are excited too), in the base frame:
//   static      arm held at q0; F = (40, 15, -30) N x a 3 s half-sine bump from t = 1 s
//   sinusoidal  arm moving; F = (30, 10, -20) N x (1 - cos(2 pi 0.5 t)) / 2 for t in [1, 7) s
//   step        arm held; F = (40, 10, -30) N from t = 2 s to t = 5 s
//   static, step dithered   the same with every joint dithered about q0 (docs/physics.md X8,
//               model/trajectory.hpp hold_dither): its joints slide
//   approach    joints at constant speed (thesis 9.2.1: move slowly to contact), the step's force
//   free        arm moving, no contact (band coverage, false detections)
// The quasi-static estimator is referenced at t = 0.5 s (the pre-contact point, thesis 7.4
// step 3; moving cases: after the motion has started, the thesis's option B).
// Figures per estimator and contact type: RMSE / (max - min) of each wrench component over
// the run, in %, beside the thesis's Table 8.2 and beside "zero", the score of an estimate that
// is always zero. Contact detection: |F_est| > 20 N (thesis 9.2); latency from the step (the
// true force jumps past 20 N at t = 2 s); false detections = rising edges in the free playback.
// Band coverage: share of free-motion samples (after 1 s) where every joint's |tau_ext_est| <=
// its band (and per joint). Error budget of the momentum observer per joint (kParts below).
// Lab refit (the engineer's answer to a 10 %-wrong friction model, a separate "+refit" table so
// that the config-model row stays the thesis comparison): a free-motion identification run on
// the truth plant (a friction-identification run: every joint at 9 constant speeds 0.005..1 rad/s,
// log-spaced, both ways, at least 4 s of travel per leg at the creeping ones; 15 Hz computed
// torque, measured signals only, other noise seed; the log states its rest threshold, 4 mrad/s,
// so that the lab scores the creeping speeds: lab/predict.hpp kRestThresholdMetaKey), then
// `ffmodel fit`, `ffmodel identify`, `ffmodel fit` on it in process; the estimators and the
// controller then use the written config.
//
// Measured (2-core shared machine, 2026-12-18, `build/bench/bench_force`, 600 s free playback;
// the run takes 37-50 s with the machine's load, of which the identification run and the lab
// 13-21 s, "figure refit_wall_s"; 25 s before the creeping speeds were scored):
//                       momentum observer Fx/Fy/Fz, Mx/My/Mz %          thesis Fx/Fy/Fz
//   static              52/52/50, 62/46/47     (zero estimate 52)       46/45/26
//   sinusoidal          48/88/39, 31/100/35    (zero 55/55/55)          7/80/34
//   step                73/70/73, 40/59/37     (zero 74)                7/61/29
//   sinusoidal +refit   7.3/7.9/5.0, 12.1/14.8/12.7   (every target met)
//   approach +refit     10.8/13.2/8.8, 27.7/43.7/39.7
//   static dithered          23.4/55.3/14.0, 24.5/57.2/23.3 (+-1 mrad at 8 Hz)
//   static dithered +refit   5.9/4.4/2.2, 5.0/13.7/6.0   (every target met)
//   step dithered +refit     9.6/12.2/7.1, 16.9/20.5/16.6 (Fy, My: the observer's lag on the
//                            step, J1 1.79 Nm RMS, 0.87 without it)
//   dithered: the TCP within 3.0 mm of its start before the push, 10.5 mm with it (the
//   hold's stiffness resists the push, not static friction); J1-J3 stuck 2-4 % of the time
//   (J6, no push on it, 79 %). Other dithers (+refit, static / step Fx/Fy/Fz): 0.1 rad/s at
//   2 Hz (+-8 mrad, TCP 24 mm with the push) 5.2/3.7/1.7 / 8.8/9.6/6.5, but the step's Mx 21.0;
//   0.05 at 4 Hz 5.3/3.9/1.9 / 9.3/10.9/7.0; 0.2 at 8 Hz 8.3/9.4/2.9 / 11.0/15.9/7.3 (faster
//   reversals: the 2 % mass error on the dither's acceleration).
//   band coverage (free, every joint)   86.8 % config model, 100.00 % after the refit
//   20 N approach detected (plain |F| > 20 N) after 5 ms (config model: 12 624 false
//   detections in 600 s) and 10 ms after the refit (0 false detections in 600 s); on the
//   detection residual (mo-detect, K_c 150 1/s, what the daemon judges) 2 ms (30 104 false)
//   and 4 ms after the refit (0 false in 600 s). The band-aware detector (CD2) cannot see 20 N
//   in motion (band about 34 N); the held step is never detected.
//   With --sign measured (the estimator before the commanded sign): sinusoidal 82/174/86,
//   coverage 62 %. Held cases: J1-J3 stuck 100 % of the time, the largest true external
//   torque (28.9/45.7/19.2 Nm) below the breakaway (86.1/61.7/31.4 Nm): the force goes into
//   static friction, the motor current does not change, and no motor-side estimator can see it
//   (their score equals the zero estimate's). README "Force estimation" has the full table.
//
// The lab refit before (identification speeds 0.02..0.4 rad/s, the default rest threshold
// max(0.01 rad/s, 1 % of the speed limit): J1 31 mrad/s, J4-J6 79 mrad/s) gave sinusoidal
// +refit 8.2/34.0/9.8, 16.2/20.3/22.7: J1's Stribeck (truth 18.7 Nm, vs 30 mrad/s) was seen only
// above 31 mrad/s, J4's and J6's (vs 40, 50 mrad/s) not at all. The first `fit` then fitted
// J1's Stribeck on the config's 62.4 Nm Coulomb (29.1 Nm, vs 31 mrad/s, exponent 2.5),
// `identify` corrected the Coulomb to 67.4 Nm, and `fit` could not re-fit the extra (at
// 12 mrad/s 10.6 Nm too high: Fy). Two changes: `fit` re-fits a joint's existing friction
// (refit_friction, lab/add.hpp, docs/lab-effects.md "The loop"; test
// HiddenEffectFit.refit_stribeck_fitted_on_a_wrong_coulomb), and the identification run above.
// With the speeds 0.005..1 rad/s but the default rest threshold: 4.8/25.0/4.6, 15.9/11.5/20.2
// (J1's Stribeck fitted 8.5 Nm, vs 37 mrad/s: below 31 mrad/s unscored). With the run's own
// threshold (the figures above) the first `fit` finds the truth's Stribeck terms directly: J1
// 18.6 Nm, vs 31 mrad/s, exponent 2 (truth 18.7, 30, 2); J4 0.68 Nm, vs 37 mrad/s (0.67, 40);
// J6 0.47 Nm, vs 54 mrad/s (0.45, 50); refit_friction then finds nothing to re-fit (held-out
// explained <= 0.008 on every joint).
//
// Why approach +refit misses (the "(target ..: ...)" note printed next to each figure): not the
// friction model. Fx, Fy: J2's error 3.18 Nm RMS, of which the observer's lag 2.73 Nm (1.52 Nm
// without it) and the dynamics 1.43 Nm (links 2 % heavier; the lab keeps a 0.24 kg payload, the
// rigid body is refused on validation); its sliding friction part is 0.06 Nm. (With the old
// refit Fx was 6.9 % with J2 at 2.93 Nm RMS: its tau_m, dynamics and sliding parts, 2.98, 3.64
// and 1.55 Nm alone, then partly cancelled the lag.) Mx, Mz: J4 (1.27 Nm, of which 1.20 Nm stiction: stuck 42 % of the run); My: J5 (1.55 Nm,
// 1.48 Nm stiction, stuck 31 %): at rest the joint's friction is anywhere within +-breakaway,
// and the push (3.4 / 3.1 Nm) is of the size of the joints' bands (2.0 / 2.1 Nm RMS).
#include "config/plant_loader.hpp"
#include "model/compensation.hpp"
#include "model/external_torque.hpp"
#include "model/kinematics.hpp"
#include "model/plant.hpp"
#include "model/rnea.hpp"
#include "model/trajectory.hpp"
#include "model/wrench.hpp"
#include "config/robot_loader.hpp"
#include "log/log_v1.hpp"
#include "tools/ffmodel/commands.hpp"
#include "tools/ffmodel/lab/predict.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <span>
#include <stdexcept>
#include <unistd.h>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace {

using namespace ff;
using model::VecJ;
using model::Vec6;
using namespace std::chrono_literals;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDt = 1e-3;
constexpr double kToolOffset_m = 0.15;
constexpr double kDetect_N = 20.0;

enum class Contact { static_push, sinusoidal, step, approach, free };
const char* name(Contact c) {
  switch (c) {
    case Contact::static_push: return "static";
    case Contact::sinusoidal: return "sinusoidal";
    case Contact::step: return "step";
    case Contact::approach: return "approach";
    default: return "free";
  }
}
bool moving(Contact c) { return c == Contact::sinusoidal || c == Contact::free; }
bool approaching(Contact c) { return c == Contact::approach; }

Eigen::Vector3d contact_force(Contact c, double t) {
  switch (c) {
    case Contact::static_push:
      if (t < 1.0 || t > 4.0) return Eigen::Vector3d::Zero();
      return Eigen::Vector3d(40, 15, -30) * std::sin(kPi * (t - 1.0) / 3.0);
    case Contact::sinusoidal:
      if (t < 1.0 || t >= 7.0) return Eigen::Vector3d::Zero();
      return Eigen::Vector3d(30, 10, -20) * 0.5 * (1.0 - std::cos(2 * kPi * 0.5 * (t - 1.0)));
    case Contact::step:
    case Contact::approach:
      if (t < 2.0 || t >= 5.0) return Eigen::Vector3d::Zero();
      return Eigen::Vector3d(40, 10, -30);
    default: return Eigen::Vector3d::Zero();
  }
}

struct Series {
  std::vector<Vec6> truth, est[2];
  std::vector<double> t;
};

struct Result {
  Series s;
  double tcp_speed_max = 0.0;
  Eigen::Vector3d tcp0 = Eigen::Vector3d::Zero();  // TCP at t = 0 (truth)
  double tcp_excursion_max = 0.0;                  // max |TCP - tcp0|
  double tcp_excursion_before_contact = 0.0;       // the same for t < 1 s, before any contact
  // [estimator][detector]; estimator 2: the observer's detection residual (docs/physics.md X7)
  double detect_latency_ms[3][2] = {{-1, -1}, {-1, -1}, {-1, -1}};
  long false_detections[3][2] = {{0, 0}, {0, 0}, {0, 0}};
  long inside[3] = {0, 0, 0}, samples = 0;
  long inside_wrench[3] = {0, 0, 0};
  long inside_joint[3][model::kMaxJoints] = {};
  double update_us[2] = {0, 0};
  double joint_se[2][model::kMaxJoints] = {};  // sum of squared joint-torque errors
  long joint_n = 0;
  // Error budget of the momentum observer (see kParts): sum of squares per part and joint.
  double part_se[9][model::kMaxJoints] = {};
  // Sum of squares of (total - part): the joint's error were that part gone (parts can cancel,
  // e.g. a refitted Kt absorbs the mass error: the largest part is not always the one to fix).
  double part_rem_se[9][model::kMaxJoints] = {};
  long stuck_n[model::kMaxJoints] = {};
  double ext_max[model::kMaxJoints] = {};  // max |tau_ext true| per joint
  // Axis attribution of the momentum observer's wrench error over the scoring window (see
  // attribution()): per axis the sum of squares of the part each joint's torque error
  // contributes (column j of the wrench map times e_j), of the wrench band, and the
  // condition number's range.
  double axis_joint_se[6][model::kMaxJoints] = {};
  double axis_band_ss[6] = {};
  // Sum of |J(i, j)| (flange Jacobian of the model at the measured q: the torque a unit wrench
  // on axis i puts on joint j, J^T) and of the squared joint band, for the same samples.
  double jac_abs_sum[6][model::kMaxJoints] = {};
  double joint_band_ss[model::kMaxJoints] = {};
  long axis_n = 0;
  double cond_min = std::numeric_limits<double>::infinity(), cond_max = 0.0;
};

// The momentum observer's error r - tau_ext split into parts, each passed through the
// observer's own first-order lag (r follows the model's instantaneous estimate
// e = dyn_model + f_model(dq_meas) - tau_m_meas with time constant 1/K, and
// e - tau_ext = (dyn_model - dyn_true) + (f_model(dq_meas) - f_true) - (tau_m_meas - tau_m_true)).
// Parts: lag (L[tau_ext] - tau_ext), tau_m (measured motor torque: current noise, quantisation,
// and a refitted Kt), dynamics (M, C, G of the model vs the truth: the 2 % mass), sign (model
// friction at the estimator's smoothed, measured-else-commanded sign and the measured speed vs
// the model's friction at the true state with the exact sign(v), sliding joints), sliding (that
// model friction vs the true friction, sliding joints: the +-10 % scale and the unmodelled
// Stribeck), stiction (stuck joints: the model's friction vs the static friction holding them),
// rest (the remainder: discretisation). "of which Stribeck" is the truth's Stribeck term alone,
// part of sliding (not added).
const char* const kParts[9] = {"total", "lag", "tau_m", "dynamics", "sign", "sliding", "stiction", "rest",
                               "(Stribeck)"};

struct Bench {
  model::Model m, truth;
  model::PlantOptions opt;
  VecJ q0;
  bool sign_from_reference = false;
  // The held cases again with every joint dithered about q0 (see run()): speed amplitude
  // (0: not run) and frequency; main() sets them (--hold-dither).
  double dither_speed_rad_s = 0.0, dither_frequency_Hz = 1.0;

  Result run(Contact c, double duration_s, bool keep_series, bool dithered = false) {
    model::PlantSim plant(truth, opt);
    plant.reset(q0);
    model::Workspace ws(m), wst(truth);
    model::Workspace wsd(m), wsdt(truth);  // error budget
    VecJ part_lag[8];
    for (auto& v : part_lag) v = VecJ::Zero(m.joints());
    model::QuasiStaticEstimator qs(m);
    model::MomentumObserver mo(m);
    const int n = m.joints();
    Result r;
    const double w_c = 2 * kPi * 4.0, kp = w_c * w_c, kd = 2 * w_c;
    // Motion: amplitudes keep the TCP below 250 mm/s.
    const double A[6] = {0.12, 0.08, 0.08, 0.15, 0.15, 0.2};
    const double w = 2 * kPi * 0.15;
    bool above[3][2] = {{false, false}, {false, false}, {false, false}};
    const int cycles = static_cast<int>(duration_s / kDt);
    long update_ns[2] = {0, 0};
    for (int k = 0; k < cycles; ++k) {
      const double t = k * kDt;
      // Reference motion.
      VecJ q_ref = q0, dq_ref = VecJ::Zero(n), ddq_ref = VecJ::Zero(n);
      if (approaching(c)) {  // constant joint speeds after a 0.3 s ramp (thesis 9.2.1: move slowly to contact)
        const double v[6] = {0.05, 0.04, -0.04, 0.06, 0.06, 0.08};
        for (int j = 0; j < n; ++j) {
          const double tr = 0.3;
          q_ref[j] += v[j] * (t < tr ? 0.5 * t * t / tr : t - 0.5 * tr);
          dq_ref[j] = v[j] * std::min(t / tr, 1.0);
          ddq_ref[j] = t < tr ? v[j] / tr : 0.0;
        }
      }
      if (dithered) {
        // The held arm with its joints dithered about q0 (model/trajectory.hpp hold_dither):
        // they slide instead of resting in static friction, which takes any push below
        // breakaway out of the motor current; sliding, their friction alternates with the
        // direction the model knows (the commanded sign), and the controller's stiffness, which
        // the current shows, resists the push. Phases 0.9 j rad: the joints do not reverse
        // together.
        for (int j = 0; j < n; ++j) {
          const model::MotionSample d = model::hold_dither(dither_speed_rad_s, dither_frequency_Hz, j, t);
          q_ref[j] += d.q;
          dq_ref[j] = d.dq;
          ddq_ref[j] = d.ddq;
        }
      }
      if (moving(c)) {
        const double ramp = std::min(t / 0.3, 1.0);  // no jerk at the start
        for (int j = 0; j < n; ++j) {
          const double ph = 0.7 * j;
          q_ref[j] += ramp * A[j] * (std::sin(w * t + ph) - std::sin(ph));
          dq_ref[j] = ramp * A[j] * w * std::cos(w * t + ph);
          ddq_ref[j] = -ramp * A[j] * w * w * std::sin(w * t + ph);
        }
      }
      // Contact: force at the tool point, as a flange wrench (truth kinematics).
      model::forward_kinematics(truth, wst, plant.state().q_rad);
      const Eigen::Vector3d F = contact_force(c, t);
      const Eigen::Vector3d r_tool = wst.base_T_flange.linear().col(2) * kToolOffset_m;
      Vec6 W;
      W << F, r_tool.cross(F);
      plant.set_external_wrench(W);
      // TCP speed (truth).
      if (k == 0) r.tcp0 = wst.base_T_tcp.translation();
      const double excursion = (wst.base_T_tcp.translation() - r.tcp0).norm();
      r.tcp_excursion_max = std::max(r.tcp_excursion_max, excursion);
      if (F.norm() == 0.0 && t < 1.0) r.tcp_excursion_before_contact = std::max(r.tcp_excursion_before_contact, excursion);
      model::jacobian_tcp(truth, wst);
      r.tcp_speed_max = std::max(r.tcp_speed_max, (wst.J.topRows<3>() * plant.state().dq_rad_s).norm());

      // Measurements -> estimator input.
      const model::PlantMeasurement me = plant.measure();
      model::ExternalTorqueInput in;
      in.q_rad = me.q_rad;
      in.dq_rad_s = me.dq_rad_s;
      in.tau_motor_Nm.resize(n);
      in.temp_C.resize(n);
      if (sign_from_reference) in.dq_ref_rad_s = dq_ref;
      for (int j = 0; j < n; ++j) {
        in.tau_motor_Nm[j] = model::motor_torque_from_current_Nm(m, j, me.current_A[j]);
        in.temp_C[j] = model::friction_temperature_C(m, j, me.temperature_C[j], true);
      }
      if (std::abs(t - 0.5) < 0.5 * kDt) qs.capture_reference();
      model::ExternalTorqueEstimate est[3];  // qs, mo, mo's detection residual
      auto t0 = std::chrono::steady_clock::now();
      qs.update(m, in, est[0]);
      auto t1 = std::chrono::steady_clock::now();
      mo.update(m, in, 1ms, est[1], &est[2]);
      auto t2 = std::chrono::steady_clock::now();
      update_ns[0] += std::chrono::duration_cast<std::chrono::nanoseconds>(t1 - t0).count();
      update_ns[1] += std::chrono::duration_cast<std::chrono::nanoseconds>(t2 - t1).count();
      model::WrenchEstimate we[3];
      for (int e = 0; e < 3; ++e)
        model::wrench_from_joint_torque(m, ws, in.q_rad, est[e].tau_ext_Nm, est[e].band_Nm,
                                        model::WrenchPoint::flange, {}, we[e]);
      // Scoring (the wrench applied during the step that ended at this sample is the
      // previous one; for a held contact they are equal).
      if (keep_series && t >= 0.5) {
        r.s.t.push_back(t);
        r.s.truth.push_back(W);
        for (int e = 0; e < 2; ++e) r.s.est[e].push_back(we[e].wrench);
        // Attribution: the wrench error of joint j's torque error alone (the map is linear).
        ++r.axis_n;
        r.cond_min = std::min(r.cond_min, we[1].condition);
        r.cond_max = std::max(r.cond_max, we[1].condition);
        for (int i = 0; i < 6; ++i) r.axis_band_ss[i] += we[1].band[i] * we[1].band[i];
        for (int j = 0; j < n; ++j) r.joint_band_ss[j] += est[1].band_Nm[j] * est[1].band_Nm[j];
        model::forward_kinematics(m, ws, in.q_rad);
        model::jacobian_at(m, ws, ws.base_T_flange.translation(), n - 1, ws.J);
        for (int i = 0; i < 6; ++i)
          for (int j = 0; j < n; ++j) r.jac_abs_sum[i][j] += std::abs(ws.J(i, j));
        const VecJ zero = VecJ::Zero(n);
        for (int j = 0; j < n; ++j) {
          VecJ ej = VecJ::Zero(n);
          ej[j] = est[1].tau_ext_Nm[j] - plant.state().tau_ext_Nm[j];
          model::WrenchEstimate wj;
          model::wrench_from_joint_torque(m, ws, in.q_rad, ej, zero, model::WrenchPoint::flange, {}, wj);
          for (int i = 0; i < 6; ++i) r.axis_joint_se[i][j] += wj.wrench[i] * wj.wrench[i];
        }
      }
      // Detectors: plain |F| > 20 N, and band-aware |F| - |band| > 20 N (claims only a
      // force the friction uncertainty cannot explain).
      for (int e = 0; e < 3; ++e) {
        for (int d = 0; d < 2; ++d) {
          const double f = we[e].wrench.head<3>().norm() - (d ? we[e].band.head<3>().norm() : 0.0);
          const bool a = f > kDetect_N;
          if (t >= 1.0 && a && !above[e][d]) {
            if (c == Contact::free) ++r.false_detections[e][d];
            if ((c == Contact::step || c == Contact::approach) && t >= 2.0 && r.detect_latency_ms[e][d] < 0)
              r.detect_latency_ms[e][d] = (t - 2.0) * 1e3;
          }
          above[e][d] = a;
        }
      }
      if (t >= 1.0) {
        ++r.joint_n;
        for (int e = 0; e < 2; ++e)
          for (int j = 0; j < n; ++j) {
            const double d = est[e].tau_ext_Nm[j] - plant.state().tau_ext_Nm[j];
            r.joint_se[e][j] += d * d;
          }
      }
      // Error budget (truth state at this sample; see kParts).
      {
        const model::PlantState& st = plant.state();
        model::inverse_dynamics(m, wsd, in.q_rad, in.dq_rad_s, VecJ::Zero(n));  // load torque (load_friction)
        const VecJ load_m = wsd.tau;
        model::inverse_dynamics(truth, wsdt, st.q_rad, st.dq_rad_s, st.ddq_rad_s2);
        model::inverse_dynamics(m, wsd, st.q_rad, st.dq_rad_s, st.ddq_rad_s2);
        VecJ x[8];
        for (auto& v : x) v = VecJ::Zero(n);
        for (int j = 0; j < n; ++j) {
          const double f_true_eff = st.tau_motor_Nm[j] + st.tau_ext_Nm[j] - wsdt.tau[j];
          double fm_meas = 0, fm_true = 0, bnd = 0;
          model::model_friction_with_band(m, j, in.q_rad[j], in.dq_rad_s[j], in.temp_C[j], &fm_meas, &bnd,
                                          sign_from_reference ? dq_ref[j] : std::nan(""), load_m[j]);
          {  // the model's friction at the true state with the exact sign(v) (the physical model,
             // model/effects.hpp torque_Nm): what a perfect sign and speed would give
            model::EffectInput ei;
            ei.q_rad = st.q_rad[j];
            ei.dq_rad_s = st.dq_rad_s[j];
            ei.temp_C = in.temp_C[j];
            ei.load_Nm = load_m[j];
            fm_true = m.friction(j).torque_Nm(ei, {});
          }
          x[0][j] = st.tau_ext_Nm[j];                          // lag: L[tau_ext] - tau_ext
          x[1][j] = -(in.tau_motor_Nm[j] - st.tau_motor_Nm[j]);  // current noise, quantisation
          x[2][j] = wsd.tau[j] - wsdt.tau[j];                  // mass / inertia error
          if (st.stuck[j]) {
            // At rest: the holding torque (static friction) against the model's estimate of it
            // (its sign from the measured, or the commanded, speed).
            x[6][j] = fm_meas - f_true_eff;
            if (t >= 1.0) ++r.stuck_n[j];
          } else {
            model::EffectInput ei;
            ei.q_rad = st.q_rad[j];
            ei.dq_rad_s = st.dq_rad_s[j];
            ei.temp_C = st.temperature_C[j];
            const auto tt = truth.friction(j).terms(ei, {});
            const double f_table_true = tt.coulomb_Nm * model::sign_of(st.dq_rad_s[j]) + tt.viscous_Nm;
            x[3][j] = fm_meas - fm_true;       // sign while sliding (velocity noise, reversals)
            x[4][j] = fm_true - f_true_eff;             // sliding friction error
            x[5][j] = -(f_true_eff - f_table_true);  // of which the truth's Stribeck (other terms)
          }
        }
        const double a = 1.0 - std::exp(-mo.gain_per_s(0) * kDt);
        for (int p = 0; p < 8; ++p)
          for (int j = 0; j < n; ++j) part_lag[p][j] += a * (x[p][j] - part_lag[p][j]);
        if (t >= 1.0) {
          for (int j = 0; j < n; ++j) {
            const double tot = est[1].tau_ext_Nm[j] - st.tau_ext_Nm[j];
            double parts[9];
            parts[0] = tot;
            parts[1] = part_lag[0][j] - st.tau_ext_Nm[j];
            parts[2] = part_lag[1][j];
            parts[3] = part_lag[2][j];
            parts[4] = part_lag[3][j];
            parts[5] = part_lag[4][j];
            parts[6] = part_lag[6][j];
            parts[7] = tot - (parts[1] + parts[2] + parts[3] + parts[4] + parts[5] + parts[6]);
            parts[8] = part_lag[5][j];
            for (int p = 0; p < 9; ++p) {
              r.part_se[p][j] += parts[p] * parts[p];
              r.part_rem_se[p][j] += (tot - parts[p]) * (tot - parts[p]);
            }
            r.ext_max[j] = std::max(r.ext_max[j], std::abs(st.tau_ext_Nm[j]));
          }
        }
      }
      if (c == Contact::free && t >= 1.0) {
        ++r.samples;
        for (int e = 0; e < 3; ++e) {
          bool ok = true;
          for (int j = 0; j < n; ++j) {
            const bool in_band = std::abs(est[e].tau_ext_Nm[j]) <= est[e].band_Nm[j];
            r.inside_joint[e][j] += in_band;
            ok = ok && in_band;
          }
          if (ok) ++r.inside[e];
          bool okw = true;
          for (int i = 0; i < 3; ++i) okw = okw && std::abs(we[e].wrench[i]) <= we[e].band[i];
          if (okw) ++r.inside_wrench[e];
        }
      }

      // Computed-torque control on the model.
      model::mass_matrix(m, ws, in.q_rad);
      VecJ a = ddq_ref + kp * (q_ref - in.q_rad) + kd * (dq_ref - in.dq_rad_s);
      VecJ tau = ws.M * a;
      model::coriolis_torque(m, ws, in.q_rad, in.dq_rad_s);
      VecJ load = ws.tau;
      model::gravity_torque(m, ws, in.q_rad);
      load += ws.tau;
      tau += load;
      for (int j = 0; j < n; ++j) {
        double f = 0.0, band = 0.0;
        model::model_friction_with_band(m, j, in.q_rad[j], dq_ref[j], in.temp_C[j], &f, &band, std::nan(""), load[j]);
        plant.set_torque_command(j, tau[j] + f);
      }
      plant.step(1ms);
    }
    for (int e = 0; e < 2; ++e) r.update_us[e] = 1e-3 * static_cast<double>(update_ns[e]) / cycles;
    return r;
  }
};

// RMSE / (max - min) in % per component.
Vec6 score(const std::vector<Vec6>& truth, const std::vector<Vec6>& est) {
  Vec6 out;
  for (int i = 0; i < 6; ++i) {
    double lo = 1e300, hi = -1e300, se = 0.0;
    for (size_t k = 0; k < truth.size(); ++k) {
      lo = std::min(lo, truth[k][i]);
      hi = std::max(hi, truth[k][i]);
      se += (est[k][i] - truth[k][i]) * (est[k][i] - truth[k][i]);
    }
    const double rmse = std::sqrt(se / static_cast<double>(truth.size()));
    out[i] = hi > lo ? 100.0 * rmse / (hi - lo) : std::numeric_limits<double>::infinity();
  }
  return out;
}

double pct(long a, long b) { return 100.0 * static_cast<double>(a) / static_cast<double>(std::max(1L, b)); }

// A friction-identification run of one joint (paper 000 Fig. 4, model::ConstantVelocitySteps):
// each speed of kIdSpeeds both ways from lo, over the joint's stroke at the fast speeds and over
// at least kIdLegMinS seconds of travel at the creeping ones (a short stroke: 0.02 rad at
// 5 mrad/s), every leg starting and ending at rest at lo.
constexpr int kIdSpeedCount = 9;          // log-spaced 0.005 .. 1 rad/s (ratio 1.94)
constexpr double kIdSpeedMin_rad_s = 0.005, kIdSpeedMax_rad_s = 1.0;
constexpr double kIdLegMinS = 4.0;
constexpr double kIdAccel_rad_s2 = 4.0;   // 1 rad/s reached within 0.125 rad
constexpr double kIdRestThreshold_rad_s = 0.8 * kIdSpeedMin_rad_s;
std::string fmt_g(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", x);
  return buf;
}
struct IdentificationMotion {
  std::vector<model::ConstantVelocitySteps> legs;  // one per speed
  double total_s = 0.0;
  IdentificationMotion(double lo, double hi) {
    for (int k = 0; k < kIdSpeedCount; ++k) {
      const double v = kIdSpeedMin_rad_s * std::pow(kIdSpeedMax_rad_s / kIdSpeedMin_rad_s, k / (kIdSpeedCount - 1.0));
      const double stroke = std::min(hi - lo, v * kIdLegMinS + v * v / kIdAccel_rad_s2);
      legs.emplace_back(lo, lo + stroke, std::vector<double>{v}, kIdAccel_rad_s2);
      total_s += legs.back().duration_s();
    }
  }
  model::MotionSample sample(double t) const {
    t = std::fmod(t, total_s);
    for (const auto& l : legs) {
      if (t < l.duration_s()) return l.sample(t);
      t -= l.duration_s();
    }
    return legs.back().sample(legs.back().duration_s());
  }
};

// The identification run of the lab refit: free motion (no contact) of every joint at
// constant speeds 0.005..1 rad/s, log-spaced, both ways (IdentificationMotion), on the truth
// plant, controlled by a stiffer computed torque on the model (15 Hz), logged as log v1 from the
// measurements only (q, dq, current, temperature; ddq left to the lab's differentiation).
void write_identification_log(const Bench& b, double seconds, const std::string& path) {
  const model::Model& m = b.m;
  const int n = m.joints();
  model::PlantOptions o = b.opt;
  o.seed = b.opt.seed + 1000;  // other noise than the scored runs
  model::PlantSim plant(b.truth, o);
  const double range[6] = {0.15, 0.15, 0.15, 0.3, 0.3, 0.4};
  std::vector<IdentificationMotion> steps;
  for (int j = 0; j < n; ++j) steps.emplace_back(-range[j], range[j]);
  auto ref = [&](double t, VecJ& q, VecJ& dq, VecJ& ddq) {
    q = b.q0;
    dq = VecJ::Zero(n);
    ddq = VecJ::Zero(n);
    for (int j = 0; j < n; ++j) {
      const auto a = steps[static_cast<size_t>(j)].sample(t + 3.0 * j);  // joints out of phase
      q[j] += a.q, dq[j] = a.dq, ddq[j] = a.ddq;
    }
  };
  VecJ q(n), dq(n), ddq(n);
  ref(0.0, q, dq, ddq);
  plant.reset(q);
  model::Workspace ws(m);
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw std::runtime_error("cannot write " + path);
  log::LogColumns cols;
  cols.joints = n;
  cols.effort_kind = log::EffortKind::current_A;
  cols.temp = true;
  // The run's rest threshold for the lab (lab/predict.hpp kRestThresholdMetaKey): below the
  // slowest commanded speed, 40 x above the velocity noise; the default rule (1 % of the speed
  // limit: J1 31 mrad/s, J4-J6 79 mrad/s) would leave the creeping speeds unscored.
  log::LogWriter w(f, cols, {{"rate_hz", "1000"}, {ffmodel::lablib::kRestThresholdMetaKey, fmt_g(kIdRestThreshold_rad_s)}});
  const double wc = 2 * kPi * 15.0, kp = wc * wc, kd = 2 * wc;
  const int warm = 1000, cycles = static_cast<int>(seconds / kDt);
  for (int k = 0; k < warm + cycles; ++k) {
    const double t = k * kDt;
    const model::PlantMeasurement me = plant.measure();
    if (k >= warm) {
      log::LogRow row;
      row.t_s = (k - warm) * kDt;
      row.q_rad = std::span<const double>(me.q_rad.data(), static_cast<size_t>(n));
      row.dq_rad_s = std::span<const double>(me.dq_rad_s.data(), static_cast<size_t>(n));
      row.effort = std::span<const double>(me.current_A.data(), static_cast<size_t>(n));
      row.temp_C = std::span<const double>(me.temperature_C.data(), static_cast<size_t>(n));
      w.write(row);
    }
    ref(t + kDt, q, dq, ddq);
    const VecJ a = ddq + kp * (q - me.q_rad) + kd * (dq - me.dq_rad_s);
    model::inverse_dynamics(m, ws, me.q_rad, me.dq_rad_s, a);
    for (int j = 0; j < n; ++j) {
      model::EffectInput in;
      in.q_rad = me.q_rad[j];
      in.dq_rad_s = dq[j];
      in.temp_C = model::friction_temperature_C(m, j, me.temperature_C[j], true);
      plant.set_torque_command(j, ws.tau[j] + m.friction(j).torque_Nm(in, {}));
    }
    plant.step(1ms);
  }
  std::fclose(f);
}

// `ffmodel fit --config ROBOT --log L --holdout 0.3 --out OUT` in process; the written model.
std::optional<model::Model> lab_refit(const Bench& b, const std::string& robot_file, double seconds,
                                      const std::vector<std::string>& steps) {
  namespace fs = std::filesystem;
  const fs::path tmp = fs::temp_directory_path() / ("ff_bench_force_" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  const std::string log = (tmp / "identification.csv").string(), out = (tmp / "refit.yaml").string();
  const auto t_start = std::chrono::steady_clock::now();
  write_identification_log(b, seconds, log);
  // The engineer's two steps: the friction tables (paper 000 II.D), then the lab's loop.
  std::vector<std::vector<std::string>> commands;
  std::string in = robot_file;
  std::printf("\nlab refit: %.0f s identification run (free motion, truth plant, measured signals; every joint at %d "
              "log-spaced constant speeds %g..%g rad/s both ways), then\n",
              seconds, kIdSpeedCount, kIdSpeedMin_rad_s, kIdSpeedMax_rad_s);
  for (size_t k = 0; k < steps.size(); ++k) {
    const std::string o = k + 1 == steps.size() ? out : (tmp / ("step" + std::to_string(k) + ".yaml")).string();
    if (steps[k] == "identify")
      commands.push_back({"ffmodel", "identify", "--config", in, "--log", log, "--out", o, "--history", (tmp / "hist").string()});
    else
      commands.push_back({"ffmodel", "fit", "--config", in, "--log", log, "--holdout", "0.3", "--out", o, "--history",
                          (tmp / "hist").string()});
    std::printf("  ffmodel %s --config %s --log identification.csv%s --out %s\n", steps[k].c_str(),
                k ? "(previous)" : "ROBOT", steps[k] == "fit" ? " --holdout 0.3" : "", k + 1 == steps.size() ? "refit.yaml" : "(next)");
    in = o;
  }
  int rc = 0;
  for (auto args : commands) {
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    std::fflush(stdout);
    try {
      rc = args[1] == "identify" ? ff::ffmodel::cmd_identify(static_cast<int>(argv.size()), argv.data(), 2)
                                 : ff::ffmodel::cmd_fit(static_cast<int>(argv.size()), argv.data(), 2);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "%s failed: %s\n", args[1].c_str(), e.what());
      rc = 1;
    }
    std::fflush(stdout);
    if (rc != 0) break;
  }
  std::optional<model::Model> fitted;
  if (rc == 0) {
    const auto r = config::load_robot_file(out);
    std::string err;
    if (r.robot) fitted = model::Model::build(*r.robot, &err);
    if (!fitted) std::fprintf(stderr, "refit config: %s\n", err.c_str());
  }
  fs::remove_all(tmp);
  std::printf("figure refit_wall_s: %.1f (identification run and the lab's commands)\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count());
  return fitted;
}

// Why the momentum observer's wrench misses its target on axis i of a case, from what the bench
// measured: the joint whose torque error alone makes most of the axis's RMS wrench error (the
// map is linear: column j of the wrench map times e_j, Result::axis_joint_se), that joint's
// RMS torque error and the largest part of its error budget (kParts), the axis's range, and
// the estimator's own RMS band on the axis (what the friction uncertainty of the config lets it
// tell, model/wrench.hpp "Band"). Whether the contact's force reaches the joint at all: its
// largest true external torque against the breakaway of a joint at rest, when the joint is
// stuck most of the run (the held cases: the force goes into static friction).
std::string miss_reason(const Bench& b, const Result& r, int i) {
  const char* unit = i < 3 ? "N" : "Nm";
  const int n = b.m.joints();
  const double nn = static_cast<double>(std::max(1L, r.axis_n));
  double lo = 1e300, hi = -1e300, se = 0.0;
  for (size_t k = 0; k < r.s.truth.size(); ++k) {
    lo = std::min(lo, r.s.truth[k][i]);
    hi = std::max(hi, r.s.truth[k][i]);
    se += (r.s.est[1][k][i] - r.s.truth[k][i]) * (r.s.est[1][k][i] - r.s.truth[k][i]);
  }
  const double rmse = std::sqrt(se / nn);
  int jd = 0;
  for (int j = 1; j < n; ++j)
    if (r.axis_joint_se[i][j] > r.axis_joint_se[i][jd]) jd = j;
  const double jn = static_cast<double>(std::max(1L, r.joint_n));
  int pd = 1;  // the part whose removal lowers the joint's error most
  for (int p = 2; p <= 6; ++p)
    if (r.part_rem_se[p][jd] < r.part_rem_se[pd][jd]) pd = p;
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "range %.2f %s, RMSE %.2f %s, of which J%d's torque error alone %.2f %s (J%d %.2f Nm RMS, %.2f "
                "without its %s part; stuck %.0f %%); the axis's range alone loads J%d with %.1f Nm against its RMS "
                "band %.1f Nm; RMS band of the axis %.1f %s = %.1f x the range",
                hi - lo, unit, rmse, unit, jd + 1, std::sqrt(r.axis_joint_se[i][jd] / nn), unit, jd + 1,
                std::sqrt(r.part_se[0][jd] / jn), std::sqrt(r.part_rem_se[pd][jd] / jn), kParts[pd],
                pct(r.stuck_n[jd], r.joint_n), jd + 1, (hi - lo) * r.jac_abs_sum[i][jd] / nn,
                std::sqrt(r.joint_band_ss[jd] / nn), std::sqrt(r.axis_band_ss[i] / nn), unit,
                std::sqrt(r.axis_band_ss[i] / nn) / std::max(1e-12, hi - lo));
  std::string out = buf;
  const double load = (hi - lo) * r.jac_abs_sum[i][jd] / nn, band = std::sqrt(r.joint_band_ss[jd] / nn);
  if (pct(r.stuck_n[jd], r.joint_n) > 90.0)
    out += "; J" + std::to_string(jd + 1) + " is at rest: the force goes into its static friction";
  else if (load < band)
    out += "; the push is within J" + std::to_string(jd + 1) + "'s friction uncertainty";
  return out;
}

// A case's RMSE / (max - min) per axis for both estimators and for an estimate that is always
// zero (what a force the arm's static friction holds leaves the estimators with).
struct CaseScore {
  Vec6 est[2], zero;
};
CaseScore score_case(const Result& r) {
  CaseScore out;
  for (int e = 0; e < 2; ++e) out.est[e] = score(r.s.truth, r.s.est[e]);
  out.zero = score(r.s.truth, std::vector<Vec6>(r.s.truth.size(), Vec6::Zero()));
  return out;
}

// "figure rmse_pct EST CASE AXIS: X"; for the momentum observer (judge) against the issue's
// target (10 % force, 20 % moment axes): where it misses, why, from the attribution (see
// Result::axis_joint_se).
void print_rmse_figure(const Bench& b, const Result& r, const std::string& est, const std::string& case_name, int i,
                       double value, bool judge) {
  const char* axes[6] = {"Fx", "Fy", "Fz", "Mx", "My", "Mz"};
  std::printf("figure rmse_pct %s %s %s: %.1f", est.c_str(), case_name.c_str(), axes[i], value);
  const double target = i < 3 ? 10.0 : 20.0;
  if (judge && value > target) std::printf("  (target %.0f: %s)", target, miss_reason(b, r, i).c_str());
  std::printf("\n");
}

// Runs every case with b's model and prints the table and figures, tagged `tag`.
void report(Bench& b, const char* tag, double free_s) {
  const char* axes[6] = {"Fx", "Fy", "Fz", "Mx", "My", "Mz"};
  // Thesis 001 Table 8.2 (static, sinusoidal, step), %.
  const double thesis[3][6] = {{46.2, 45.5, 26.5, 146.7, 186.1, 408.7},
                               {7.0, 79.9, 33.7, 247.2, 683.4, 90.3},
                               {6.8, 61.4, 29.1, 136.6, 532.1, 51.2}};
  const Contact cases[4] = {Contact::static_push, Contact::sinusoidal, Contact::step, Contact::approach};
  Result res[4];
  for (int c = 0; c < 4; ++c) res[c] = b.run(cases[c], cases[c] == Contact::sinusoidal ? 8.0 : 6.0, true);
  const std::string qs = std::string("qs") + tag, mo = std::string("mo") + tag, mod = std::string("mo-detect") + tag;
  const char* en[3] = {qs.c_str(), mo.c_str(), mod.c_str()};

  std::printf("\n[%s] RMSE / (max - min) %% per axis (flange wrench, base frame):\n", *tag ? tag + 1 : "config model");
  std::printf("%-4s", "");
  for (int c = 0; c < 3; ++c) std::printf(" | %-10s %6s %6s %6s %6s", name(cases[c]), "thesis", "zero", "qs", "mo");
  std::printf(" | %-8s %6s %6s %6s\n", name(cases[3]), "zero", "qs", "mo");
  CaseScore sc[4];
  for (int c = 0; c < 4; ++c) sc[c] = score_case(res[c]);
  for (int i = 0; i < 6; ++i) {
    std::printf("%-4s", axes[i]);
    for (int c = 0; c < 3; ++c)
      std::printf(" | %-10s %6.1f %6.1f %6.1f %6.1f", "", thesis[c][i], sc[c].zero[i], sc[c].est[0][i], sc[c].est[1][i]);
    std::printf(" | %-8s %6.1f %6.1f %6.1f\n", "", sc[3].zero[i], sc[3].est[0][i], sc[3].est[1][i]);
  }
  for (int c = 0; c < 4; ++c)
    for (int e = 0; e < 2; ++e)
      for (int i = 0; i < 6; ++i) print_rmse_figure(b, res[c], en[e], name(cases[c]), i, sc[c].est[e][i], e == 1);

  if (b.dither_speed_rad_s > 0) {
    // The held cases with the joints dithered (Bench::run): what the estimators tell of a push
    // once static friction no longer holds it.
    const Contact held[2] = {Contact::static_push, Contact::step};
    Result rd[2];
    for (int c = 0; c < 2; ++c) rd[c] = b.run(held[c], 6.0, true, true);
    std::printf("\n[%s] held, every joint dithered (+-%.2f mrad at %.1f Hz, up to %.2f rad/s): the TCP within %.1f mm "
                "of its start before the push, %.1f mm with it (the hold's stiffness resists it, not static friction), "
                "<= %.0f mm/s. RMSE / (max - min) %%\n",
                *tag ? tag + 1 : "config model", 1e3 * model::hold_dither_amplitude_rad(b.dither_speed_rad_s, b.dither_frequency_Hz),
                b.dither_frequency_Hz,
                b.dither_speed_rad_s, 1e3 * std::max(rd[0].tcp_excursion_before_contact, rd[1].tcp_excursion_before_contact),
                1e3 * std::max(rd[0].tcp_excursion_max, rd[1].tcp_excursion_max),
                1e3 * std::max(rd[0].tcp_speed_max, rd[1].tcp_speed_max));
    std::printf("%-4s", "");
    for (int c = 0; c < 2; ++c) std::printf(" | %-16s %6s %6s %6s %6s", name(held[c]), "thesis", "zero", "qs", "mo");
    std::printf("\n");
    const CaseScore sd[2] = {score_case(rd[0]), score_case(rd[1])};
    for (int i = 0; i < 6; ++i) {
      std::printf("%-4s", axes[i]);
      for (int c = 0; c < 2; ++c)
        std::printf(" | %-16s %6.1f %6.1f %6.1f %6.1f", "", thesis[c == 0 ? 0 : 2][i], sd[c].zero[i], sd[c].est[0][i],
                    sd[c].est[1][i]);
      std::printf("\n");
    }
    for (int c = 0; c < 2; ++c)
      for (int i = 0; i < 6; ++i)
        print_rmse_figure(b, rd[c], en[1], std::string(name(held[c])) + "-dithered", i, sd[c].est[1][i], true);
    std::printf("figure stuck_pct %s static-dithered J1..J%d:", en[1], b.m.joints());
    for (int j = 0; j < b.m.joints(); ++j) std::printf(" %.1f", pct(rd[0].stuck_n[j], rd[0].joint_n));
    std::printf("\n");
  }

  const Result fr = b.run(Contact::free, free_s, false);
  std::printf("\nfree motion: %.0f s, TCP speed max %.0f mm/s (sinusoidal case %.0f mm/s)\n", free_s,
              1e3 * fr.tcp_speed_max, 1e3 * res[1].tcp_speed_max);
  for (int e = 0; e < 3; ++e) {  // 2: detection figures only
    for (int d = 0; d < 2; ++d) {
      const char* dn = d ? "band-aware" : "plain";
      for (int c : {2, 3}) {
        const double l = res[c].detect_latency_ms[e][d];
        std::printf("figure detect_latency_ms %s %s %s 20N: %.0f%s\n", en[e], dn, name(cases[c]), l, l < 0 ? " (not detected)" : "");
      }
      std::printf("figure false_detections %s %s free %.0fs: %ld\n", en[e], dn, free_s, fr.false_detections[e][d]);
    }
    std::printf("figure band_coverage_pct %s free joints: %.2f\n", en[e], pct(fr.inside[e], fr.samples));
    std::printf("figure band_coverage_pct %s free Fxyz: %.2f\n", en[e], pct(fr.inside_wrench[e], fr.samples));
    std::printf("figure band_coverage_pct %s free per joint:", en[e]);
    for (int j = 0; j < b.m.joints(); ++j) std::printf(" %.2f", pct(fr.inside_joint[e][j], fr.samples));
    std::printf("\n");
    if (e == 2) break;
    std::printf("figure update_us %s: %.2f\n", en[e], fr.update_us[e]);
    for (int c = 0; c < 5; ++c) {
      const Result& rr = c < 4 ? res[c] : fr;
      if (e == 1) {
        std::printf("error budget %s %s (RMS Nm per joint J1..J%d; stuck %%, max |tau_ext|):\n", en[e],
                    c < 4 ? name(cases[c]) : "free", b.m.joints());
        for (int p = 0; p < 9; ++p) {
          std::printf("  %-10s", kParts[p]);
          for (int j = 0; j < b.m.joints(); ++j)
            std::printf(" %7.2f", std::sqrt(rr.part_se[p][j] / static_cast<double>(std::max(1L, rr.joint_n))));
          std::printf("\n");
        }
        std::printf("  %-10s", "stuck%");
        for (int j = 0; j < b.m.joints(); ++j) std::printf(" %7.1f", pct(rr.stuck_n[j], rr.joint_n));
        std::printf("\n  %-10s", "ext_max");
        for (int j = 0; j < b.m.joints(); ++j) std::printf(" %7.2f", rr.ext_max[j]);
        std::printf("\n");
      }
      if (e == 1 && c < 4) {
        const Result& ra = res[c];
        const double nn = static_cast<double>(std::max(1L, ra.axis_n));
        std::printf("axis attribution %s %s (condition %.1f..%.1f): range, RMSE, RMS band, RMS wrench error from each joint's torque error J1..J%d\n",
                    en[e], name(cases[c]), ra.cond_min, ra.cond_max, b.m.joints());
        for (int i = 0; i < 6; ++i) {
          double lo = 1e300, hi = -1e300, se = 0.0;
          for (size_t k = 0; k < ra.s.truth.size(); ++k) {
            lo = std::min(lo, ra.s.truth[k][i]);
            hi = std::max(hi, ra.s.truth[k][i]);
            se += (ra.s.est[1][k][i] - ra.s.truth[k][i]) * (ra.s.est[1][k][i] - ra.s.truth[k][i]);
          }
          std::printf("  %-3s %6.2f %6.2f %6.2f |", axes[i], hi - lo, std::sqrt(se / nn), std::sqrt(ra.axis_band_ss[i] / nn));
          for (int j = 0; j < b.m.joints(); ++j) std::printf(" %6.2f", std::sqrt(ra.axis_joint_se[i][j] / nn));
          std::printf("\n");
        }
      }
      std::printf("figure joint_rmse_Nm %s %s:", en[e], c < 4 ? name(cases[c]) : "free");
      for (int j = 0; j < b.m.joints(); ++j)
        std::printf(" %.2f", std::sqrt(rr.joint_se[e][j] / static_cast<double>(std::max(1L, rr.joint_n))));
      std::printf("\n");
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  double free_s = 600.0, ident_s = 120.0, dither_v = 0.05, dither_f = 8.0;
  std::string sign = "reference";
  bool refit = true;
  std::vector<std::string> refit_steps = {"fit", "identify", "fit"};
  std::string plant_file = std::string(FF_SOURCE_DIR) + "/config/plants/mismatch.yaml";
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--free-s") && i + 1 < argc) {
      free_s = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--sign") && i + 1 < argc) {
      sign = argv[++i];
    } else if (!std::strcmp(argv[i], "--identify-s") && i + 1 < argc) {
      ident_s = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--refit") && i + 1 < argc) {
      refit_steps.clear();
      std::string v = argv[++i];
      for (size_t p = 0; p <= v.size();) {
        const size_t e = std::min(v.find(',', p), v.size());
        refit_steps.push_back(v.substr(p, e - p));
        p = e + 1;
      }
      for (const auto& st : refit_steps)
        if (st != "identify" && st != "fit") {
          std::fprintf(stderr, "bench_force: --refit takes identify and fit steps, e.g. identify,fit\n");
          return 2;
        }
    } else if (!std::strcmp(argv[i], "--hold-dither") && i + 1 < argc) {
      if (std::sscanf(argv[++i], "%lf,%lf", &dither_v, &dither_f) != 2 || !(dither_v >= 0) || !(dither_f > 0) ||
          dither_v > 1.0 || dither_f > 50.0) {
        std::fprintf(stderr, "bench_force: --hold-dither takes SPEED,FREQUENCY, 0 <= rad/s <= 1, 0 < Hz <= 50 (e.g. 0.1,2)\n");
        return 2;
      }
    } else if (!std::strcmp(argv[i], "--no-refit")) {
      refit = false;
    } else if (!std::strcmp(argv[i], "--plant") && i + 1 < argc) {
      plant_file = argv[++i];
    } else {
      std::fprintf(stderr,
                   "usage: bench_force [--free-s SECONDS] [--sign reference|measured] [--identify-s SECONDS]\n"
                   "                   [--refit identify,fit | --no-refit] [--plant FILE] [--hold-dither SPEED,HZ]\n");
      return 2;
    }
  }
  if (sign != "reference" && sign != "measured") {
    std::fprintf(stderr, "bench_force: --sign takes reference or measured\n");
    return 2;
  }
  const config::PlantLoadResult lr = config::load_plant_file(plant_file);
  if (!lr.plant) {
    for (const auto& e : lr.errors) std::fprintf(stderr, "%s\n", config::format_error(e).c_str());
    return 1;
  }
  std::optional<model::Model> m, truth;
  std::string err;
  if (!config::build_plant(*lr.plant, m, truth, &err)) {
    std::fprintf(stderr, "%s\n", err.c_str());
    return 1;
  }
  Bench b{*m, *truth, lr.plant->options, VecJ::Zero(m->joints())};
  if (m->joints() != 6) {
    std::fprintf(stderr, "bench_force: a 6-axis plant expected\n");
    return 1;
  }
  b.sign_from_reference = sign == "reference";
  b.dither_speed_rad_s = dither_v;
  b.dither_frequency_Hz = dither_f;
  b.q0 << 0.2, 0.4, -0.3, 0.3, 0.8, 0.2;  // rad: an ordinary working pose, away from singularities

  std::printf("bench_force: plant %s, 1 kHz, simulated time, Coulomb sign from the %s velocity\n",
              plant_file.c_str(), sign == "reference" ? "measured, else the commanded," : "measured");
  std::printf("estimators: qs = quasi-static (thesis eq. 7.4-7.5), mo = momentum observer (K = %.0f 1/s joint 1),\n"
              "            mo-detect = its detection residual (K_c = %.0f 1/s joint 1; detection figures only)\n",
              b.m.compensation(0).observer_gain_per_s, b.m.compensation(0).contact_observer_gain_per_s);
  {
    model::PlantSim ps(b.truth, b.opt);
    std::printf("truth breakaway torque (static friction a held joint can resist), Nm:");
    for (int j = 0; j < b.m.joints(); ++j) std::printf(" %.1f", ps.breakaway_Nm(j));
    std::printf("\n");
  }
  report(b, "", free_s);
  if (refit) {
    std::optional<model::Model> fitted = lab_refit(b, lr.plant->model.source_file, ident_s, refit_steps);
    if (!fitted) return 1;
    Bench br = b;
    br.m = *fitted;
    report(br, "+refit", free_s);
  }
  return 0;
}
