// The robot as a validated configuration describes it: plain data, SI units unless a
// name says otherwise. config/ fills it from YAML (and reports file:line:col there);
// model::Model::build() turns it into the immutable, fixed-size model the cycle uses.
// Nothing here is used inside the 1 kHz cycle (std::string and std::vector allowed).
#pragma once

#include <Eigen/Geometry>

#include <map>
#include <string>
#include <vector>

namespace ff::model {

inline constexpr int kMaxJoints = 8;  // 6 for the paper's arm, 7 for the Panda

// Where a joint's temperature comes from (paper 000 II.D: the arm has no joint sensor,
// the authors used external sensors and a table look-up).
enum class TemperatureSource { drive, external, none };

// How the Coulomb term's sign(v) is treated in the teaching command (paper 000 III.C).
enum class StaticFrictionMethod {
  sign,     // plain sign(v) fc (not recommended: chatters at rest)
  sigmoid,  // fc tanh(b|v|/2) sign(v): smooth, zero at rest (joints 2, 3, 5)
  dither,   // sign-alternating torque near rest (joints 1, 4, 6: strong Stribeck effect)
};

// Units of a friction table. Paper 000 Table IV is read as current [A] over joint speed
// [deg/s] (docs/design.md: only that reading matches Table V for J1 and J4). Changing the
// reading is a change of these two fields, nothing else.
enum class EffortUnit { current_A, torque_Nm };
enum class VelocityUnit { rad_s, deg_s };

// One eq. (9) parameter set, valid at one joint temperature (paper 000 Fig. 6).
// T_f = sign(v) (fc + fv |v| + fb v^2 + ft |v|^3), in the table's units.
struct FrictionSet {
  double temperature_C = 0.0;
  double fc = 0.0, fv = 0.0, fb = 0.0, ft = 0.0;
};

enum class TableInterpolation { nearest, linear };

struct FrictionTable {
  EffortUnit effort_unit = EffortUnit::current_A;
  VelocityUnit velocity_unit = VelocityUnit::deg_s;
  TableInterpolation interpolation = TableInterpolation::linear;
  std::vector<FrictionSet> sets;  // sorted by temperature; may be empty (no eq. 9 term)
};

// An effect of the docs/design.md vocabulary beyond the eq. (9) table, as named parameters
// (names carry their units, e.g. "fs_Nm", "vs_rad_s"); model/effects.hpp lists the
// parameters every effect accepts.
struct EffectSpec {
  std::string effect;
  std::map<std::string, double> params;
};

struct JointCompensation {
  StaticFrictionMethod static_friction = StaticFrictionMethod::sigmoid;
  double sigmoid_b_s_per_rad = 50.0;          // paper 000 eq. (8): b [s/rad]
  double dither_amplitude_ratio = 1.0;        // dither amplitude / fc (may exceed 1 up to breakaway)
  double dither_period_s = 0.02;              // full period of the square wave
  double dither_speed_threshold_rad_s = 0.03; // dither fades out from 0 to this speed
  double limit_zone_rad = 0.17;               // friction compensation withdrawn over this zone
  double teach_speed_limit_rad_s = 0.5;       // III.E threshold
  double damping_Nm_s_per_rad = 50.0;         // active damping beyond the threshold (floor)
  // Robust teaching law (docs/teaching.md, model/compensation.hpp "Guarantee"):
  double friction_uncertainty = 0.15;         // true friction within (1 +- this) x the model
  double wall_zone_rad = 0.0523599;           // 3 deg: virtual wall starts this far before the limit (0: none)
  // External torque estimation (model/external_torque.hpp): momentum-observer gain K, the
  // estimate follows the true external torque with time constant 1/K.
  double observer_gain_per_s = 50.0;
  // Its detection residual's gain K_c (model/external_torque.hpp): what contact detection
  // judges, a faster lag 1/K_c of the same estimate.
  double contact_observer_gain_per_s = 150.0;
  // Contact detection (daemon/contact_check.hpp): an external torque beyond its band by more
  // than this is a contact in playback and identify (x ContactSettings::teach_joint_ratio in
  // teach). 0: auto, 10 % of the joint's peak torque Kt x I_peak.
  double contact_threshold_Nm = 0.0;
};

struct JointDescription {
  std::string name;
  // Modified DH row (Craig; paper 000 eq. 4-6, Table III):
  //   {i-1}_T_{i} = RotX(alpha) TransX(a) RotZ(theta) TransZ(d),
  //   theta = theta_offset + direction * pos  (Table III: direction = -1).
  double alpha_rad = 0.0, a_m = 0.0, d_m = 0.0, theta_offset_rad = 0.0;
  double direction = 1.0;  // +1 or -1
  // Limits (paper 000 Table I), in joint position `pos` coordinates.
  double pos_min_rad = 0.0, pos_max_rad = 0.0, speed_max_rad_s = 0.0;
  // Drive (paper 000 Table II: joint-side torque constant).
  int node_id = 0;
  double kt_joint_Nm_per_A = 0.0;
  double rated_current_A = 0.0, peak_current_A = 0.0;
  double encoder_counts_per_rev = 0.0;  // motor side
  double gear_ratio = 1.0;              // motor turns per joint turn
  double rotor_inertia_kg_m2 = 0.0;     // motor side (rotor + gear input); reflected: x gear^2
  int polarity = 1;                     // drive direction vs pos (+1 or -1): drive config, not DH
  TemperatureSource temperature_source = TemperatureSource::none;
  double fixed_temperature_C = 25.0;    // used when source is none
  // Inertial parameters of link i (attached after joint i), in link frame i.
  double mass_kg = 0.0;
  Eigen::Vector3d com_m = Eigen::Vector3d::Zero();
  Eigen::Matrix3d inertia_com_kg_m2 = Eigen::Matrix3d::Zero();  // about the COM
  // Friction, in pos coordinates.
  FrictionTable friction;
  std::vector<EffectSpec> effects;
  JointCompensation compensation;
};

struct PayloadDescription {
  double mass_kg = 0.0;
  Eigen::Vector3d com_m = Eigen::Vector3d::Zero();  // in the flange frame
  Eigen::Matrix3d inertia_com_kg_m2 = Eigen::Matrix3d::Zero();
};

// Arm-wide settings of the teaching law (paper 000 III; beyond the paper: TCP speed limit
// per ISO 10218-1 hand guiding, torque-rate limit and low-pass as in libfranka).
struct CompensationSettings {
  double k = 0.9;                           // eq. (10)-(11): friction compensation ratio, 0 < k < 1
  double velocity_fade_start_ratio = 0.8;   // viscous fade starts at this fraction of the limit
  double tcp_speed_limit_m_s = 0.25;
  double tcp_damping_N_s_per_m = 200.0;
  double torque_rate_limit_Nm_s = 1000.0;
  double lowpass_cutoff_Hz = 100.0;
  // Robust teaching law (docs/teaching.md):
  double passivity_margin = 0.025;           // eps: compensation <= (1 - eps)(1 - delta) x model
  double release_stop_time_s = 0.4;          // released at the teach speed limit: stopped within this (0: no damping)
  double overspeed_time_constant_s = 0.02;   // over-speed damping M_jj / this
  double wall_force_ratio = 3.0;             // wall torque at the soft limit / ((1 + delta) fc)
  double wall_damping_ratio = 1.0;           // wall damping / critical (2 sqrt(K M_jj))
};

// Contact detection and collision reaction (daemon/contact_check.hpp, docs/physics.md
// "Contact detection"): arm-wide thresholds on the estimated flange force.
struct ContactSettings {
  double force_threshold_N = 20.0;         // |F| beyond its band (thesis 001 9.2: 20 N)
  double teach_force_threshold_N = 500.0;  // the same while hand guiding (the hand is a force)
  double teach_joint_ratio = 8.0;          // joint thresholds x this while hand guiding
  double max_force_N = 0.0;                // force-limited playback: |F| beyond this stops (0: off)
  double confirm_s = 0.003;                // a test must fire this long in a row, on fresh data
  // The sensing hold (docs/physics.md X8, model/trajectory.hpp hold_dither): in hold, every
  // joint dithered about the hold pose at this speed amplitude (0: off, a still hold) and
  // frequency, so that a push on the held arm shows in the estimate.
  double hold_dither_speed_rad_s = 0.0;
  double hold_dither_frequency_Hz = 8.0;
};

struct RobotDescription {
  std::string name;
  Eigen::Vector3d gravity_m_s2{0.0, 0.0, -9.81};  // in the base frame
  std::vector<JointDescription> joints;
  Eigen::Isometry3d last_T_flange = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d flange_T_tcp = Eigen::Isometry3d::Identity();
  PayloadDescription payload;
  CompensationSettings compensation;
  ContactSettings contact;
  std::string source_file;  // for messages
};

}  // namespace ff::model
