// Torque-constant (Kt) calibration from static holds with a known payload, without a force
// sensor (ffmodel identify --payload-log ...). Not RT.
//
// Thesis 001 eq. (6.4) calibrates the motor-torque gain at standstill against an F/T sensor,
//     -J^T F_ext = K_denso tau_denso - G(q),
// assuming no friction at rest. Here the known payload's weight takes the sensor's place
// (J^T F of a mass m at com is its gravity torque), and friction at rest -- indeterminate,
// anywhere within +-breakaway (docs/design.md) -- is not assumed away but cancelled:
//   - the same poses are held twice, without (log L) and with (log L2) the payload, and only
//     the DIFFERENCE is used: static friction, the current offset i0 and errors of the arm's
//     own gravity model cancel to first order;
//   - at each pose, holds are matched by the joint's approach direction and the per-direction
//     differences averaged (approaching from both directions cancels what is left of the
//     direction-dependent stuck friction).
// Per joint j and paired pose p (paper 000 eq. 3, tau = Kt I, with the config's sensor model
// I = tau / (Kt kt_ratio) + i0):
//     y_p = i_with - i_without                                  [A]
//     x_p = dG_j(q_with) + G0_j(q_with) - G0_j(q_without)       [Nm]
// dG = torque of the payload's weight (model::payload_regressor, gravity columns, at rest),
// G0 = the config's gravity (config payload included): only the small correction for the
// holds' position difference. Least squares through the origin, y = x / Kt_eff:
//     c = sum x y / sum x^2,  Kt_eff = 1 / c,
//     s^2 = max(RSS / (n - 1), mean un_p^2),  se(c) = s / sqrt(sum x^2),  se(Kt) = se(c) Kt^2
// and a 95 % interval +- t_{0.975}(n - 1) se(Kt) (lab/student_t.hpp: 3 poses give +-4.3 se)
// (un_p: the current noise of the pose's hold means alone, so that 2-3 residual degrees of freedom
// cannot claim more than the noise allows). u_p, the pose's own uncertainty of y, adds the spread
// between the approach directions (stuck friction that did not cancel); it is conservative --
// stuck friction mostly flips with the direction and cancels in the mean -- and decides only
// whether a pose counts: for joint j when |x_p| / Kt_config >= min_signal * u_p and |x_p| exceeds
// 1e-6 of the payload's weight times 1 m (numerically zero: the weight has no moment about the
// axis). A joint needs >= 3 such poses, else it is reported not observable with the reason,
// never guessed. A Kt is written when its relative standard error is <= max_rel_std_error and the
// configured value lies outside its 95 % interval (no churn within the calibration's own
// uncertainty). The drive value written is Kt_eff / kt_ratio (the config's torque_constant
// effect, 1 without one), so that the effective constant equals the identified one.
#pragma once

#include "model/robot_model.hpp"
#include "tools/ffmodel/lab/static_holds.hpp"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace ff::ffmodel {

inline constexpr int kKtMinPoses = 3;
// Holds of the two logs within this on every joint are one pose. Position control without
// integral action deflects under the payload (dG / stiffness), a few 0.1 deg on light wrist
// joints; the gravity correction G0(q_with) - G0(q_without) takes care of that difference.
inline constexpr double kKtDefaultPoseTolDeg = 0.5;

struct KtPayload {
  double mass_kg = 0.0;
  Eigen::Vector3d com_m = Eigen::Vector3d::Zero();  // flange frame
};

struct KtOptions {
  double pose_tolerance_rad = kKtDefaultPoseTolDeg * 3.14159265358979323846 / 180.0;  // every joint
  double min_signal = 3.0;
  double max_rel_std_error = 0.05;  // larger: reported, not written
  std::vector<int> joints0;         // joints to calibrate
};

struct KtPose {
  int id = 0;  // 1-based, in order of first appearance
  std::vector<std::size_t> without, with;  // indices into the hold lists
  std::vector<double> q_without_rad, q_with_rad;
  std::vector<double> x_Nm, y_A, u_A;       // per joint
  std::vector<double> u_noise_A;             // per joint: the current noise part of u_A
  std::vector<double> dG_Nm;                // payload torque alone, per joint
  std::vector<std::string> approach;        // per joint: "both", "+", "-", "none", "mismatch"
};

struct KtJoint {
  int joint0 = 0;
  bool observable = false;
  std::string reason;             // why not observable / not written
  double kt_config_Nm_per_A = 0.0;  // effective (Kt kt_ratio)
  double kt_ratio_config = 1.0;
  double kt_Nm_per_A = 0.0;       // identified, effective
  double std_error_Nm_per_A = 0.0;
  int dof = 0;                    // poses used - 1
  double ci95_Nm_per_A = 0.0;     // half-width, Student t_{0.975}(dof) x std error
  std::vector<int> poses;         // ids used
  std::vector<double> residual_A;  // y - x / Kt, per pose used
  double rms_residual_A = 0.0;
  bool written = false;
  double kt_drive_Nm_per_A = 0.0;  // the drive value to write (kt / kt_ratio_config)
};

struct KtCalibration {
  KtPayload payload;
  std::vector<lab::StaticHold> without, with;
  std::vector<std::string> rejected_without, rejected_with;
  std::vector<KtPose> poses;              // paired
  std::vector<std::string> unpaired;      // poses held in one log only
  std::vector<KtJoint> joints;            // per options.joints0
};

// Pairs the holds into poses and fits Kt per joint. Throws CliError(2) when fewer than
// kKtMinPoses poses are held in both logs (listing what was found).
// `without`: holds of the log without the payload (the config's payload state), `with`: with it.
KtCalibration calibrate_kt(const model::Model& m, lab::StaticHoldScan without, lab::StaticHoldScan with,
                           const KtPayload& payload, const KtOptions& options);

}  // namespace ff::ffmodel
