// Sensorless external joint torque (docs/physics.md "External torque estimation"; thesis 001
// chapter 7). Two estimators over the same inputs (measured motor torque, q, dq, temperature):
//
//  (a) Quasi-static (thesis eq. 7.4-7.5): the joint torque no static model term explains,
//        tau_ext_qs = -[(tau_m - G(q) - f(dq)) - (tau_m - G(q) - f(dq))_ref],
//      referenced at a pre-contact sample (thesis 7.4 step 3). The thesis drops G because the
//      reference absorbs it; we subtract G(q) as well so that moving away from the reference
//      pose is not read as force, and the reference still removes a constant model bias.
//      M ddq and C dq are ignored (the thesis's quasi-static assumption: slow motion only).
//
//  (b) Generalized-momentum observer (De Luca and Mattone 2003; docs/physics.md eq. X1-X4):
//        p = M(q) dq,  dp/dt = tau_m + tau_ext - f(dq) + C^T(q, dq) dq - G(q)
//        r = K (p(t) - p(0) - integral(tau_m - f + C^T dq - G + r) dt),  dr/dt = K (tau_ext - r)
//      so r follows tau_ext through a first-order lag of time constant 1/K per joint, with
//      no joint acceleration. Discrete form (1 kHz cycle, period h; the model terms
//      beta = -f + C^T dq - G by the trapezoid, the motor torque as measured at the end of
//      the interval: the drive's current loop (~1 kHz bandwidth) delivers within a fraction
//      of a period the torque commanded at its start, and the current measured at sample k
//      is that torque, so it is the interval's torque, not the mean of two samples):
//        S_k = S_{k-1} + h (tau_m,k + (beta_k + beta_{k-1}) / 2 + r_{k-1}),  S_0 = p_0,
//        r_k = Kd (p_k - S_k),   Kd = (1 - exp(-K h)) / h,
//      so that r_k = r_{k-1} + (1 - exp(-K h)) (tau_ext - r_{k-1}) for a constant tau_ext: the
//      continuous time constant 1/K exactly at any period, and stable for every K > 0.
//
// C^T dq without a Coriolis matrix. Identity used (M(q) symmetric, dM/dt = C + C^T for the
// Christoffel C, the property that makes the observer work):
//        C^T(q, dq) dq = dM/dt dq - C(q, dq) dq,
// C dq from the RNEA (coriolis_torque(): RNEA at zero acceleration minus G), dM/dt dq the
// directional derivative of M along dq by a central difference,
//        dM/dt dq ~ (M(q + e dq) - M(q - e dq)) dq / (2 e),   e = 1e-4 s / max(1, |dq|_inf),
// error O(e^2); tests/model/external_torque_test.cpp checks it against the Christoffel C built
// numerically and against the equivalent form C^T dq = d/dq (dq^T M(q) dq / 2).
//
// Friction model f(dq) of both estimators: the teaching law's decomposition of the model's
// friction (model/effects.hpp Terms at the joint temperature) with the Coulomb sign smoothed
// over kEstimatorSignSpeed (far narrower than the teaching law's sigmoid, which is tuned for
// feel, not accuracy; wide enough for encoder-velocity noise):
//        f = (fc + g(|v|)) s + f_visc(v) + e(v),   s = tanh(v / kEstimatorSignSpeed),
// where the effects' torque (Stribeck, load friction, ripple, ...) is split into its odd part
// g(|v|) sign(v) = (t(|v|) - t(-|v|)) / 2, which takes the same smoothed sign as the Coulomb
// term (a Stribeck term on a hard sign(v) would flip by 2 fs on velocity noise at rest), and
// its even part e (position ripple) kept as is. load_friction reads the rigid-body torque
// C dq + G as its load (the lab's, tools/ffmodel/lab/predict.cpp).
// Sign where the measured speed gives none: with a commanded velocity v_ref (playback's
// reference, ExternalTorqueInput::dq_ref_rad_s),
//        s = s(v) + (1 - |s(v)|) tanh(v_ref / kEstimatorSignSpeed),
// and the odd part g at the speed the sign comes from, max(|v|, (1 - |s(v)|) |v_ref|), so a
// sliding joint keeps its measured sign and a joint at rest takes the command's: a joint
// stuck at a reversal holds the controller's friction feed-forward for the new direction,
// which the measured sign (zero) would read as an external torque (bench/bench_force: the
// largest error of the moving cases, J1 14.4 -> 3.7 Nm RMS). Teach has no command: the
// measured sign alone.
// Uncertainty band per joint (the friction_uncertainty delta of the config, model/
// compensation.hpp assumption A1):
//        band = delta |f(dq)| + (1 - |s(v)|) (1 + delta) |fc + g(0+)|,
// the first term the sliding friction's known uncertainty, the second the static friction
// a joint at rest may hold (anywhere within plus or minus its breakaway, Coulomb plus the odd
// effects at creeping speed, docs/physics.md "Friction"; on the measured speed, whatever the
// command): the estimate cannot tell an external torque below it from stiction. The
// observer's r is a first-order lag of tau_ext plus the friction error, so its band is the
// same lag of the instantaneous band (|lag(e)| <= lag(|e|)); the quasi-static band is
// instantaneous (and excludes the reference sample's own friction error). Effects the model
// lacks (an unmodelled Stribeck, a mass error) are not in the band: bench/bench_force measures
// its coverage before and after the lab's refit.
//
// Sign: tau_ext is the torque the environment applies to the arm (model/plant.hpp,
// docs/physics.md "Sign conventions"); thesis 001's F_contact (force the robot gives to the
// object) is minus the wrench of model/wrench.hpp.
//
// RT-safe: update() is noexcept and allocation-free (fixed-size members, own Workspace).
#pragma once

#include "model/robot_model.hpp"

#include <chrono>
#include <limits>

namespace ff::model {

inline constexpr double kEstimatorSignSpeed_rad_s = 2e-3;

// One cycle's inputs (q coordinates).
struct ExternalTorqueInput {
  VecJ q_rad, dq_rad_s;
  // Optional (size 0: none): the commanded joint velocity of a motion in progress (playback's
  // reference). Gives the Coulomb sign where the measured velocity cannot (header, "sign").
  VecJ dq_ref_rad_s;
  VecJ tau_motor_Nm;  // measured: motor_torque_from_current()
  VecJ temp_C;        // joint temperature the friction table is read at
};

struct ExternalTorqueEstimate {
  VecJ tau_ext_Nm;  // torque the environment applies to the arm
  VecJ band_Nm;     // +- band from the friction uncertainty (>= 0)
};

// Measured joint torque from a measured current (model/effects.hpp sensor effects:
// I = tau / (Kt kt_ratio) + i0, inverted).
double motor_torque_from_current_Nm(const Model& m, int joint, double current_A) noexcept;

// Model friction f(dq) and its band (see the header comment) for one joint; dq_ref_rad_s the
// commanded velocity (NaN: none), load_Nm the rigid-body torque C dq + G the gear transmits
// (read by a load_friction effect only; the lab's predict uses the same).
void model_friction_with_band(const Model& m, int joint, double q_rad, double dq_rad_s,
                              double temp_C, double* tau_f_Nm, double* band_Nm,
                              double dq_ref_rad_s = std::numeric_limits<double>::quiet_NaN(),
                              double load_Nm = 0.0) noexcept;
// Whether any joint's friction reads the load torque (a load_friction effect).
bool friction_uses_load(const Model& m) noexcept;

// C^T(q, dq) dq into `out` by the identity above. Uses ws (overwrites tau, M, kinematics).
void coriolis_transpose_torque(const Model& m, Workspace& ws, const VecJ& q, const VecJ& dq,
                               VecJ& out) noexcept;

// (a) Quasi-static estimator, thesis eq. 7.4-7.5.
class QuasiStaticEstimator {
 public:
  explicit QuasiStaticEstimator(const Model& m);
  // Takes the next update()'s sample as the pre-contact reference (thesis 7.4 step 3).
  // Until a reference is taken the estimate is unreferenced (reference zero).
  void capture_reference() noexcept { capture_ = true; }
  void clear_reference() noexcept;
  bool referenced() const noexcept { return referenced_; }
  void update(const Model& m, const ExternalTorqueInput& in, ExternalTorqueEstimate& out) noexcept;

 private:
  Workspace ws_;
  VecJ ref_Nm_;  // (tau_m - G - f) at the reference
  VecJ load_Nm_;
  bool capture_ = false, referenced_ = false;
};

// (b) Generalized-momentum observer with two residuals over the one integrand (eq. X3):
//  - the estimate, gain K per joint (joints[i].compensation.observer_gain_per_s, 50 1/s): the
//    force the operator and telemetry see, smooth enough for the wrench's accuracy;
//  - the detection residual, gain K_c (contact_observer_gain_per_s, 150 1/s): the same
//    equation with its own S and r, so it follows a collision three times faster, at the cost
//    of more measurement noise, which only the thresholds of daemon/contact_check.hpp see
//    (collision detection wants bandwidth, force estimation accuracy: docs/physics.md X7).
// Both share p, beta and the friction band, so the second costs a few flops per joint.
class MomentumObserver {
 public:
  explicit MomentumObserver(const Model& m);
  void set_gain(int joint, double K_per_s) noexcept { est_.gain_per_s[joint] = K_per_s; }
  double gain_per_s(int joint) const noexcept { return est_.gain_per_s[joint]; }
  void set_detection_gain(int joint, double K_per_s) noexcept { det_.gain_per_s[joint] = K_per_s; }
  double detection_gain_per_s(int joint) const noexcept { return det_.gain_per_s[joint]; }
  // The next update() starts again from r = 0, p(0) = its p.
  void reset() noexcept { primed_ = false; }
  // A reloaded model of the same joint count: its gains, and a fresh start. RT-safe.
  void rebind(const Model& m) noexcept;
  // One cycle of length `period` (the time since the previous update). `detection`, when
  // given, receives the detection residual and its band.
  void update(const Model& m, const ExternalTorqueInput& in, std::chrono::nanoseconds period,
              ExternalTorqueEstimate& out, ExternalTorqueEstimate* detection = nullptr) noexcept;

 private:
  struct Residual {  // eq. X3 with one gain: S_k, r_k and the lagged band
    VecJ gain_per_s, S, r, band;
    void start(const VecJ& p, const VecJ& band0) noexcept;
    void step(const VecJ& p, const VecJ& tau_motor, const VecJ& beta, const VecJ& beta_prev,
              const VecJ& band_now, double h) noexcept;
  };
  Workspace ws_;
  Residual est_, det_;
  VecJ beta_prev_, load_Nm_;
  bool primed_ = false;
};

}  // namespace ff::model
