#include "config/robot_loader.hpp"

#include "config/effect_specs.hpp"
#include "model/trajectory.hpp"
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <cerrno>
#include <cstring>
#include <optional>
#include <sstream>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace ff::config {
namespace {

using model::JointDescription;
using model::RobotDescription;

// ---------------------------------------------------------------------------------------
// The schema: one table per section. Ranges are in the key's own unit.

constexpr Key kTopKeys[] = {
    {.name = "robot", .type = Type::mapping, .required = true, .section = "robot",
     .description = "name and gravity"},
    {.name = "joints", .type = Type::sequence, .required = true, .section = "joint",
     .description = "one entry per joint, base to flange (1 to 8)"},
    {.name = "flange", .type = Type::mapping, .section = "pose",
     .description = "pose of the flange in the last joint's frame; default identity"},
    {.name = "tcp", .type = Type::mapping, .section = "pose",
     .description = "pose of the tool centre point in the flange frame; default identity"},
    {.name = "payload", .type = Type::mapping, .section = "payload",
     .description = "known payload at the flange; default none"},
    {.name = "compensation", .type = Type::mapping, .section = "compensation",
     .description = "arm-wide settings of the teaching law; defaults from paper 000"},
    {.name = "contact", .type = Type::mapping, .section = "contact",
     .description = "contact detection and collision reaction on the estimated force; safe defaults"},
};
constexpr Section kTop{kTopLevel, kTopKeys, "Top level of a robot file."};

constexpr Key kRobotKeys[] = {
    {.name = "name", .type = Type::string, .required = true, .description = "robot model name"},
    {.name = "gravity_m_s2", .type = Type::vec3, .unit = kMPerS2,
     .default_vec = {0.0, 0.0, -9.81}, .min = -20, .max = 20,
     .description = "gravity in the base frame; |g| <= 20 (Earth 9.81, any tilt)"},
};
constexpr Section kRobot{"robot", kRobotKeys, "Identity of the arm."};

constexpr Key kJointKeys[] = {
    {.name = "name", .type = Type::string, .required = true, .description = "joint name"},
    {.name = "dh", .type = Type::mapping, .required = true, .section = "dh",
     .description = "modified DH row"},
    {.name = "limits", .type = Type::mapping, .required = true, .section = "limits",
     .description = "position and speed limits"},
    {.name = "drive", .type = Type::mapping, .required = true, .section = "drive",
     .description = "drive and motor"},
    {.name = "temperature", .type = Type::mapping, .section = "temperature",
     .description = "where the joint temperature comes from; default none at 25 degC"},
    {.name = "link", .type = Type::mapping, .required = true, .section = "link",
     .description = "inertial parameters of the link after this joint"},
    {.name = "friction", .type = Type::mapping, .section = "friction",
     .description = "friction model; default none"},
    {.name = "compensation", .type = Type::mapping, .section = "joint compensation",
     .description = "per-joint settings of the teaching law"},
};
constexpr Section kJoint{"joint", kJointKeys, "One joint and the link after it."};

constexpr Key kDhKeys[] = {
    {.name = "alpha_deg", .unit = kDeg, .required = true, .min = -360, .max = 360,
     .description = "alpha_{i-1}, rotation about x_{i-1}"},
    {.name = "a_m", .unit = kMetre, .required = true, .min = -10, .max = 10,
     .description = "a_{i-1}, translation along x_{i-1}"},
    {.name = "d_m", .unit = kMetre, .required = true, .min = -10, .max = 10,
     .description = "d_i, translation along z_i"},
    {.name = "theta_offset_deg", .unit = kDeg, .min = -360, .max = 360,
     .description = "theta_i = theta_offset + direction * pos"},
    {.name = "direction", .type = Type::sign, .required = true,
     .description = "-1 or +1: sign of pos in theta (paper 000 Table III: -1)"},
};
constexpr Section kDh{"dh", kDhKeys,
                      "Craig's modified DH: {i-1}_T_{i} = RotX(alpha) TransX(a) RotZ(theta) TransZ(d)."};

constexpr Key kLimitsKeys[] = {
    {.name = "pos_min_deg", .unit = kDeg, .required = true, .min = -720, .max = 720,
     .description = "lower position limit"},
    {.name = "pos_max_deg", .unit = kDeg, .required = true, .min = -720, .max = 720,
     .description = "upper position limit, > pos_min_deg"},
    {.name = "speed_max_deg_s", .unit = kDegPerS, .required = true, .min = 0, .max = 3600,
     .min_open = true, .description = "maximum joint speed (10 turns/s)"},
};
constexpr Section kLimits{"limits", kLimitsKeys, "Limits in joint position (pos) coordinates."};

constexpr Key kDriveKeys[] = {
    {.name = "node_id", .type = Type::integer, .required = true, .min = 1, .max = 127,
     .description = "CANopen node id, unique"},
    {.name = "kt_joint_Nm_per_A", .unit = kNmPerA, .required = true, .min = 1e-3, .max = 1e3,
     .description = "joint-side torque constant (paper 000 eq. 3, Table II)"},
    {.name = "rated_current_A", .unit = kAmpere, .required = true, .min = 0, .max = 1000,
     .min_open = true, .description = "continuous current"},
    {.name = "peak_current_A", .unit = kAmpere, .required = true, .min = 0, .max = 1000,
     .min_open = true, .description = "peak current, >= rated_current_A"},
    {.name = "encoder_counts_per_rev", .type = Type::integer, .required = true, .min = 1,
     .max = 1e12, .description = "motor-side encoder counts per motor turn"},
    {.name = "gear_ratio", .required = true, .min = 1e-2, .max = 1e4,
     .description = "motor turns per joint turn"},
    {.name = "rotor_inertia_kg_m2", .unit = kKgM2, .default_number = 0, .min = 0, .max = 0.1,
     .description = "motor-side inertia (rotor, brake, gear input); the joint feels it x gear_ratio^2"},
    {.name = "polarity", .type = Type::sign, .required = true,
     .description = "-1 or +1: drive direction vs pos (drive configuration, not DH)"},
};
constexpr Section kDrive{"drive", kDriveKeys, "Joint drive (CiA 402) and motor."};

constexpr std::string_view kTemperatureSources[] = {"drive", "external", "none"};
constexpr Key kTemperatureKeys[] = {
    {.name = "source", .type = Type::choice, .default_text = "none", .choices = kTemperatureSources,
     .description = "drive: the drive reports it; external: a separate sensor; none: fixed_C"},
    {.name = "fixed_C", .unit = kCelsius, .default_number = 25, .min = -50, .max = 200,
     .description = "temperature assumed when source is none"},
};
constexpr Section kTemperature{"temperature", kTemperatureKeys,
                               "Joint temperature, which selects the friction set (paper 000 II.D)."};

constexpr Key kLinkKeys[] = {
    {.name = "mass_kg", .unit = kKg, .required = true, .min = 0, .max = 500,
     .description = "link mass; 0 only with zero inertia"},
    {.name = "com_m", .type = Type::vec3, .unit = kMetre, .required = true, .min = -10, .max = 10,
     .description = "centre of mass in the link frame"},
    {.name = "inertia_kg_m2", .type = Type::mapping, .required = true, .section = "inertia",
     .description = "inertia tensor about the COM, link-frame axes"},
};
constexpr Section kLink{"link", kLinkKeys, "Inertial parameters of the link after the joint."};

constexpr Key kInertiaKeys[] = {
    {.name = "xx", .unit = kKgM2, .required = true, .min = 0, .max = 1000, .description = "I_xx"},
    {.name = "yy", .unit = kKgM2, .required = true, .min = 0, .max = 1000, .description = "I_yy"},
    {.name = "zz", .unit = kKgM2, .required = true, .min = 0, .max = 1000, .description = "I_zz"},
    {.name = "xy", .unit = kKgM2, .min = -1000, .max = 1000,
     .description = "I_xy, off-diagonal element of the tensor"},
    {.name = "xz", .unit = kKgM2, .min = -1000, .max = 1000, .description = "I_xz"},
    {.name = "yz", .unit = kKgM2, .min = -1000, .max = 1000, .description = "I_yz"},
};
constexpr Section kInertia{"inertia", kInertiaKeys,
                           "Symmetric inertia tensor [[xx,xy,xz],[xy,yy,yz],[xz,yz,zz]] in kg m^2."};

constexpr std::string_view kEffortUnits[] = {"A", "Nm"};
constexpr std::string_view kVelocityUnits[] = {"deg_s", "rad_s"};
constexpr std::string_view kInterpolations[] = {"linear", "nearest"};
constexpr Key kFrictionKeys[] = {
    {.name = "effort_unit", .type = Type::choice, .required = true, .choices = kEffortUnits,
     .description = "unit of the eq. (9) sets: motor current A or joint torque Nm"},
    {.name = "velocity_unit", .type = Type::choice, .required = true, .choices = kVelocityUnits,
     .description = "joint speed unit of the eq. (9) sets"},
    {.name = "interpolation", .type = Type::choice, .default_text = "linear",
     .choices = kInterpolations, .description = "between sets of neighbouring temperatures"},
    {.name = "sets", .type = Type::sequence, .section = "friction set",
     .description = "eq. (9) sets sorted by temperature; omit for no eq. (9) term"},
    {.name = "effects", .type = Type::sequence,
     .description = "further effects of model::effect_catalog(): {effect: NAME, PARAM: value}"},
};
constexpr Section kFriction{"friction", kFrictionKeys,
                            "Friction in pos coordinates (paper 000 eq. 9, Table IV)."};

constexpr Key kFrictionSetKeys[] = {
    {.name = "temperature_C", .unit = kCelsius, .required = true, .min = -50, .max = 200,
     .description = "joint temperature at which the set was identified"},
    {.name = "fc", .unit = kTableUnit, .required = true, .min = 0, .max = 5000,
     .description = "Coulomb term"},
    {.name = "fv", .unit = kTableUnit, .min = 0, .max = 1000,
     .description = "viscous term, per velocity unit"},
    {.name = "fb", .unit = kTableUnit, .min = -1000, .max = 1000, .description = "second-order term"},
    {.name = "ft", .unit = kTableUnit, .min = -1000, .max = 1000, .description = "third-order term"},
};
constexpr Section kFrictionSet{
    "friction set", kFrictionSetKeys,
    "T_f = sign(v) (fc + fv|v| + fb v^2 + ft|v|^3) in effort_unit over velocity_unit."};

constexpr Unit kPerSecond{"1/s", 1.0};  // a gain: inverse of a time constant
constexpr std::string_view kStaticMethods[] = {"sign", "sigmoid", "dither"};
constexpr Key kJointCompKeys[] = {
    {.name = "static_friction", .type = Type::choice, .default_text = "sigmoid",
     .choices = kStaticMethods,
     .description = "paper 000 III.C: sigmoid (joints 2, 3, 5) or dither (joints 1, 4, 6)"},
    {.name = "sigmoid_b_s_per_rad", .unit = kSPerRad, .default_number = 50, .min = 0, .max = 1e4,
     .min_open = true, .description = "b of the sigmoid fc tanh(b|v|/2)"},
    {.name = "dither_amplitude_ratio", .default_number = 1, .min = 0, .max = 3,
     .description = "dither amplitude / fc"},
    {.name = "dither_period_ms", .unit = kMs, .default_number = 20, .min = 0, .max = 1000,
     .min_open = true, .description = "full period of the dither square wave"},
    {.name = "dither_speed_threshold_deg_s", .unit = kDegPerS, .default_number = 2, .min = 0,
     .max = 360, .min_open = true, .description = "dither fades out from 0 to this speed"},
    {.name = "limit_zone_deg", .unit = kDeg, .default_number = 10, .min = 0, .max = 90,
     .description = "friction compensation withdrawn over this zone before a limit (Fig. 10)"},
    {.name = "teach_speed_limit_deg_s", .unit = kDegPerS, .default_number = 30, .min = 0,
     .max = 3600, .min_open = true, .description = "III.E speed threshold, <= limits.speed_max_deg_s"},
    {.name = "damping_Nm_s_per_rad", .unit = kNmSPerRad, .default_number = 50, .min = 0,
     .max = 1e4, .description = "least over-speed damping beyond the threshold (capped for stability)"},
    {.name = "friction_uncertainty", .default_number = 0.15, .min = 0, .max = 0.9,
     .description = "true friction within (1 +- this) x the model (temperature, wear, load)"},
    {.name = "wall_zone_deg", .unit = kDeg, .default_number = 3, .min = 0, .max = 45,
     .description = "virtual wall starts this far before a soft limit; 0: none (Fig. 10 torque)"},
    {.name = "observer_gain_per_s", .unit = kPerSecond, .default_number = 50, .min = 0, .max = 1000,
     .min_open = true,
     .description = "momentum-observer gain K: external torque estimated with time constant 1/K"},
    {.name = "contact_observer_gain_per_s", .unit = kPerSecond, .default_number = 150, .min = 0,
     .max = 1000, .min_open = true,
     .description = "momentum observer's detection residual gain K_c: contact detection judges "
                    "the estimate lagged by 1/K_c"},
    {.name = "contact_threshold_Nm", .type = Type::number_or_auto, .unit = kNm, .default_text = "auto",
     .min = 0, .max = 5000, .min_open = true,
     .description = "contact: |external torque| beyond its band by more than this (playback, "
                    "identify; x contact.teach_joint_ratio in teach); auto = 10 % of Kt x peak current"},
};
constexpr Section kJointComp{"joint compensation", kJointCompKeys,
                             "Per-joint settings of the teaching law (paper 000 III.C-E)."};

constexpr Key kPoseKeys[] = {
    {.name = "xyz_m", .type = Type::vec3, .unit = kMetre, .min = -10, .max = 10,
     .description = "translation"},
    {.name = "rpy_deg", .type = Type::vec3, .unit = kDeg, .min = -360, .max = 360,
     .description = "roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll) (URDF convention)"},
};
constexpr Section kPose{"pose", kPoseKeys, "A fixed transform."};

constexpr Key kPayloadKeys[] = {
    {.name = "mass_kg", .unit = kKg, .min = 0, .max = 1000, .description = "payload mass"},
    {.name = "com_m", .type = Type::vec3, .unit = kMetre, .min = -10, .max = 10,
     .description = "centre of mass in the flange frame"},
    {.name = "inertia_kg_m2", .type = Type::mapping, .section = "inertia",
     .description = "about the COM, flange axes; default zero (point mass)"},
};
constexpr Section kPayload{"payload", kPayloadKeys, "Known payload at the flange."};

constexpr Key kCompKeys[] = {
    {.name = "k", .default_number = 0.9, .min = 0, .max = 1, .min_open = true,
     .description = "friction compensation ratio (paper 000 eq. 10-11, k = 0.9)"},
    {.name = "velocity_fade_start_ratio", .default_number = 0.8, .min = 0, .max = 1,
     .min_open = true, .description = "viscous fade starts at this fraction of the speed limit"},
    {.name = "tcp_speed_limit_mm_s", .unit = kMmPerS, .default_number = 250, .min = 0,
     .max = 5000, .min_open = true, .description = "TCP speed limit while hand guiding (ISO 10218-1)"},
    {.name = "tcp_damping_N_s_per_m", .unit = kNSPerM, .default_number = 200, .min = 0,
     .max = 1e5, .description = "damping beyond the TCP speed limit"},
    {.name = "torque_rate_limit_Nm_s", .unit = kNmPerS, .default_number = 1000, .min = 0,
     .max = 1e6, .min_open = true, .description = "slew-rate limit of the commanded torque"},
    {.name = "lowpass_cutoff_Hz", .unit = kHz, .default_number = 100, .min = 0, .max = 500,
     .min_open = true, .max_open = true, .description = "command low-pass, below the 1 kHz Nyquist"},
    {.name = "passivity_margin", .default_number = 0.025, .min = 0, .max = 0.5,
     .description = "eps: friction compensation <= (1 - eps)(1 - friction_uncertainty) x model"},
    {.name = "release_stop_time_ms", .unit = kMs, .default_number = 400, .min = 0, .max = 10000,
     .description = "released at the teach speed limit, a joint stops within this; 0: no damping"},
    {.name = "overspeed_time_constant_ms", .unit = kMs, .default_number = 20, .min = 0, .max = 1000,
     .min_open = true, .description = "over-speed damping = joint inertia M_jj / this"},
    {.name = "wall_force_ratio", .default_number = 3, .min = 0, .max = 20,
     .description = "virtual-wall torque at the soft limit / upper-bound Coulomb torque"},
    {.name = "wall_damping_ratio", .default_number = 1, .min = 0, .max = 5,
     .description = "virtual-wall damping / critical damping 2 sqrt(K M_jj)"},
};
constexpr Section kComp{"compensation", kCompKeys, "Arm-wide settings of the teaching law."};

constexpr Unit kNewton{"N", 1.0};
constexpr Key kContactKeys[] = {
    {.name = "force_threshold_N", .unit = kNewton, .default_number = 20, .min = 0, .max = 1000,
     .min_open = true,
     .description = "contact in playback and identify: |flange force| beyond its band by more than this "
                    "(thesis 001 9.2: 20 N)"},
    {.name = "teach_force_threshold_N", .unit = kNewton, .default_number = 500, .min = 0, .max = 2000,
     .min_open = true,
     .description = "the same while hand guiding (the hand is an external force), >= force_threshold_N"},
    {.name = "teach_joint_ratio", .default_number = 8, .min = 1, .max = 100,
     .description = "joint thresholds (contact_threshold_Nm) x this while hand guiding"},
    {.name = "max_force_N", .unit = kNewton, .default_number = 0, .min = 0, .max = 1000,
     .description = "force-limited playback: |flange force| above this stops playback; 0: no limit"},
    {.name = "confirm_ms", .unit = kMs, .default_number = 3, .min = 1, .max = 100,
     .description = "a detection must hold this long in a row, on fresh drive data (a one-cycle "
                    "measurement glitch is no contact)"},
    {.name = "hold_dither_speed_deg_s", .unit = kDegPerS, .default_number = 0, .min = 0, .max = 10,
     .description = "sensing hold: in hold every joint is dithered about its pose at this speed amplitude, "
                    "so that a push on the held arm shows in the force estimate (docs/physics.md X8); 0: a "
                    "still hold"},
    {.name = "hold_dither_frequency_Hz", .unit = kHz, .default_number = 8, .min = 1, .max = 20,
     .description = "frequency of the sensing hold's dither (amplitude speed / (2 pi f))"},
};
constexpr Section kContact{"contact", kContactKeys,
                           "Contact detection and collision reaction (daemon/contact_check.hpp): a "
                           "detection stops playback, identify and teach in hold with a contact event."};

constexpr const Section* kAllSections[] = {&kTop,    &kRobot,        &kJoint,       &kDh,
                                           &kLimits, &kDrive,        &kTemperature, &kLink,
                                           &kInertia, &kFriction,    &kFrictionSet, &kJointComp,
                                           &kPose,   &kPayload,      &kComp,        &kContact};

// ---------------------------------------------------------------------------------------
// Semantic checks and conversion.

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

Eigen::Matrix3d read_inertia(const Fields& f) {
  Eigen::Matrix3d I;
  const double xy = f.number("xy"), xz = f.number("xz"), yz = f.number("yz");
  I << f.number("xx"), xy, xz, xy, f.number("yy"), yz, xz, yz, f.number("zz");
  return I;
}

// Physical validity of an inertia tensor about the COM. The tolerance is relative
// (1e-9 trace): published parameters sit on the boundary (Panda link 2 passes the
// triangle inequality by about 1.7e-6 kg m^2), real violations are orders larger.
void check_inertial(double mass_kg, const Eigen::Matrix3d& I, const Node& at, Diagnostics& d) {
  if (mass_kg == 0.0) {
    if (I.cwiseAbs().maxCoeff() > 0.0)
      d.error(at, "a massless link (mass_kg: 0) must have zero inertia");
    return;
  }
  const double tol = 1e-9 * std::abs(I.trace());
  const Eigen::Vector3d p = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(I, Eigen::EigenvaluesOnly)
                                .eigenvalues();  // ascending principal moments
  if (p[0] < -tol) {
    d.error(at, "inertia tensor is not positive semi-definite (principal moments " + num(p[0]) +
                    ", " + num(p[1]) + ", " + num(p[2]) + " kg m^2)");
  } else if (p[0] + p[1] < p[2] - tol) {
    d.error(at, "inertia tensor violates the triangle inequality: principal moments " + num(p[0]) +
                    " + " + num(p[1]) + " < " + num(p[2]) + " kg m^2");
  }
}

Eigen::Isometry3d read_pose(const Node* n, const Node& parent, Diagnostics& d) {
  const Fields f(n, kPose, d, &parent);
  const Eigen::Vector3d rpy = f.vec3("rpy_deg");
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(rpy[2], Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(rpy[1], Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(rpy[0], Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = f.vec3("xyz_m");
  return T;
}

void read_friction(const Node* n, const Node& joint, Diagnostics& d, model::FrictionTable& t,
                   std::vector<model::EffectSpec>& effects) {
  const Fields f(n, kFriction, d, &joint);
  t.effort_unit = f.choice("effort_unit") == 0 ? model::EffortUnit::current_A
                                               : model::EffortUnit::torque_Nm;
  t.velocity_unit = f.choice("velocity_unit") == 0 ? model::VelocityUnit::deg_s
                                                   : model::VelocityUnit::rad_s;
  t.interpolation = f.choice("interpolation") == 0 ? model::TableInterpolation::linear
                                                   : model::TableInterpolation::nearest;
  if (const Node* sets = f.node("sets")) {
    if (sets->items.empty())
      d.error(*sets, "expected at least one friction set in 'sets' (omit the key for no eq. (9) term)");
    std::optional<double> previous_C;
    for (const Node& item : sets->items) {
      const Fields s(&item, kFrictionSet, d);
      model::FrictionSet fs;
      fs.temperature_C = s.number("temperature_C");
      fs.fc = s.number("fc");
      fs.fv = s.number("fv");
      fs.fb = s.number("fb");
      fs.ft = s.number("ft");
      if (s.has("temperature_C")) {
        if (previous_C && fs.temperature_C <= *previous_C)
          d.error(s.where("temperature_C"),
                  "friction sets must be sorted by strictly increasing temperature_C: " +
                      num(fs.temperature_C) + " after " + num(*previous_C));
        previous_C = fs.temperature_C;
      }
      t.sets.push_back(fs);
    }
  }
  if (const Node* list = f.node("effects")) {
    const EffectRules rules{model::EffectScope::joint, false, "a robot file"};
    for (const Node& item : list->items) {
      auto spec = read_effect_spec(item, rules, d);
      if (!spec) continue;
      // Two entries of one effect would add up silently: say which one to merge.
      const auto same = [&](const model::EffectSpec& e) { return e.effect == spec->effect; };
      if (std::any_of(effects.begin(), effects.end(), same)) {
        d.error(*item.find("effect"), "effect '" + spec->effect +
                                          "' given twice for this joint: merge the entries");
        continue;
      }
      effects.push_back(std::move(*spec));
    }
  }
}

void read_joint(const Node& jn, Diagnostics& d, JointDescription& j) {
  const Fields f(&jn, kJoint, d);
  j.name = f.text("name");

  const Fields dh(f.node("dh"), kDh, d, &jn);
  j.alpha_rad = dh.number("alpha_deg");
  j.a_m = dh.number("a_m");
  j.d_m = dh.number("d_m");
  j.theta_offset_rad = dh.number("theta_offset_deg");
  j.direction = dh.has("direction") ? static_cast<double>(dh.integer("direction")) : 1.0;

  const Fields lim(f.node("limits"), kLimits, d, &jn);
  j.pos_min_rad = lim.number("pos_min_deg");
  j.pos_max_rad = lim.number("pos_max_deg");
  j.speed_max_rad_s = lim.number("speed_max_deg_s");
  if (lim.has("pos_min_deg") && lim.has("pos_max_deg") && !(j.pos_min_rad < j.pos_max_rad))
    d.error(lim.where("pos_max_deg"), "expected pos_max_deg greater than pos_min_deg (" +
                                          num(lim.raw_number("pos_min_deg")) + "), got " +
                                          num(lim.raw_number("pos_max_deg")));

  const Fields drv(f.node("drive"), kDrive, d, &jn);
  j.node_id = static_cast<int>(drv.integer("node_id"));
  j.kt_joint_Nm_per_A = drv.number("kt_joint_Nm_per_A");
  j.rated_current_A = drv.number("rated_current_A");
  j.peak_current_A = drv.number("peak_current_A");
  j.encoder_counts_per_rev = static_cast<double>(drv.integer("encoder_counts_per_rev"));
  j.gear_ratio = drv.number("gear_ratio");
  j.rotor_inertia_kg_m2 = drv.number("rotor_inertia_kg_m2");
  j.polarity = drv.has("polarity") ? static_cast<int>(drv.integer("polarity")) : 1;
  if (drv.has("rated_current_A") && drv.has("peak_current_A") &&
      j.peak_current_A < j.rated_current_A)
    d.error(drv.where("peak_current_A"), "expected peak_current_A >= rated_current_A (" +
                                             num(j.rated_current_A) + " A), got " +
                                             num(j.peak_current_A));

  const Fields temp(f.node("temperature"), kTemperature, d, &jn);
  constexpr model::TemperatureSource kSources[] = {model::TemperatureSource::drive,
                                                   model::TemperatureSource::external,
                                                   model::TemperatureSource::none};
  j.temperature_source = kSources[temp.choice("source")];
  j.fixed_temperature_C = temp.number("fixed_C");

  const Fields link(f.node("link"), kLink, d, &jn);
  j.mass_kg = link.number("mass_kg");
  j.com_m = link.vec3("com_m");
  if (const Node* in = link.node("inertia_kg_m2")) {
    const Fields inertia(in, kInertia, d);
    j.inertia_com_kg_m2 = read_inertia(inertia);
    if (inertia.clean() && link.has("mass_kg"))
      check_inertial(j.mass_kg, j.inertia_com_kg_m2, *in, d);
  }

  read_friction(f.node("friction"), jn, d, j.friction, j.effects);

  const Fields comp(f.node("compensation"), kJointComp, d, &jn);
  constexpr model::StaticFrictionMethod kMethods[] = {model::StaticFrictionMethod::sign,
                                                      model::StaticFrictionMethod::sigmoid,
                                                      model::StaticFrictionMethod::dither};
  auto& c = j.compensation;
  c.static_friction = kMethods[comp.choice("static_friction")];
  c.sigmoid_b_s_per_rad = comp.number("sigmoid_b_s_per_rad");
  c.dither_amplitude_ratio = comp.number("dither_amplitude_ratio");
  c.dither_period_s = comp.number("dither_period_ms");
  c.dither_speed_threshold_rad_s = comp.number("dither_speed_threshold_deg_s");
  c.limit_zone_rad = comp.number("limit_zone_deg");
  c.teach_speed_limit_rad_s = comp.number("teach_speed_limit_deg_s");
  c.damping_Nm_s_per_rad = comp.number("damping_Nm_s_per_rad");
  c.friction_uncertainty = comp.number("friction_uncertainty");
  c.wall_zone_rad = comp.number("wall_zone_deg");
  c.observer_gain_per_s = comp.number("observer_gain_per_s");
  c.contact_observer_gain_per_s = comp.number("contact_observer_gain_per_s");
  c.contact_threshold_Nm = comp.is_auto("contact_threshold_Nm") ? 0.0 : comp.number("contact_threshold_Nm");
  if (lim.has("speed_max_deg_s") && c.teach_speed_limit_rad_s > j.speed_max_rad_s)
    d.error(comp.where("teach_speed_limit_deg_s"),
            "expected teach_speed_limit_deg_s <= limits.speed_max_deg_s (" +
                num(lim.raw_number("speed_max_deg_s")) + "), got " +
                num(comp.raw_number("teach_speed_limit_deg_s")) +
                (comp.has("teach_speed_limit_deg_s")
                     ? std::string()
                     : std::string(" (the default: set compensation.teach_speed_limit_deg_s)")));
}

LoadResult load(std::string_view text, const std::string& name) {
  LoadResult result;
  DomResult dom = parse_yaml(text, name);
  if (!dom.errors.empty()) {
    result.errors = std::move(dom.errors);
    return result;
  }
  Diagnostics d(name);
  if (dom.root == nullptr || dom.root->is_null()) {
    d.error(1, 1, "empty file: expected a mapping with 'robot' and 'joints' (forcefreed --help-config)");
    result.errors = std::move(d.errors());
    return result;
  }
  const Node& root = *dom.root;
  if (!root.is_mapping()) {
    d.error(root, std::string("expected a mapping with 'robot' and 'joints' at the top level, got a ") +
                      to_string(root.kind));
    result.errors = std::move(d.errors());
    return result;
  }

  std::optional<RobotDescription> robot = read_robot(root, d);
  if (robot) robot->source_file = name;
  result.errors = std::move(d.errors());
  // File order, whatever order the sections were checked in.
  std::stable_sort(result.errors.begin(), result.errors.end(),
                   [](const ConfigError& a, const ConfigError& b) {
                     return a.line != b.line ? a.line < b.line : a.col < b.col;
                   });
  if (result.errors.empty()) result.robot = std::move(robot);
  return result;
}

}  // namespace

std::optional<RobotDescription> read_robot(const Node& root, Diagnostics& d,
                                           std::span<const std::string_view> other_top_level_keys) {
  const std::size_t errors_before = d.errors().size();
  RobotDescription robot;
  const Fields top(&root, kTop, d, nullptr, other_top_level_keys);
  const Fields rb(top.node("robot"), kRobot, d, &root);
  robot.name = rb.text("name");
  robot.gravity_m_s2 = rb.vec3("gravity_m_s2");
  // Each component is in [-20, 20] (the table); the vector's length must be too.
  constexpr double kMaxGravity_m_s2 = 20.0;
  if (rb.has("gravity_m_s2") && robot.gravity_m_s2.norm() > kMaxGravity_m_s2)
    d.error(rb.where("gravity_m_s2"), "expected |gravity_m_s2| <= " + num(kMaxGravity_m_s2) +
                                          " m/s^2, got " + num(robot.gravity_m_s2.norm()));

  if (const Node* js = top.node("joints")) {
    const std::size_t n = js->items.size();
    if (n < 1 || n > static_cast<std::size_t>(model::kMaxJoints))
      d.error(*js, "expected 1 to " + std::to_string(model::kMaxJoints) + " joints, got " +
                       std::to_string(n));
    std::vector<const Node*> id_nodes;
    for (const Node& jn : js->items) {
      JointDescription& j = robot.joints.emplace_back();
      read_joint(jn, d, j);
      const Node* id_node = jn.find("drive") ? jn.find("drive")->find("node_id") : nullptr;
      for (std::size_t k = 0; k + 1 < robot.joints.size() && id_node != nullptr; ++k) {
        if (id_nodes[k] != nullptr && robot.joints[k].node_id == j.node_id && j.node_id != 0) {
          d.error(*id_node, "node_id " + std::to_string(j.node_id) + " already used by joint '" +
                                robot.joints[k].name + "' (line " +
                                std::to_string(id_nodes[k]->line) + ")");
          break;
        }
      }
      id_nodes.push_back(id_node);
      // Joint names label logs, telemetry and messages: they must tell joints apart.
      const Node* name_node = jn.find("name");
      for (std::size_t k = 0; k + 1 < robot.joints.size() && name_node && !j.name.empty(); ++k) {
        if (robot.joints[k].name == j.name) {
          d.error(*name_node, "joint name '" + j.name + "' already used by joint " +
                                  std::to_string(k + 1));
          break;
        }
      }
    }
  }

  robot.last_T_flange = read_pose(top.node("flange"), root, d);
  robot.flange_T_tcp = read_pose(top.node("tcp"), root, d);

  robot.payload = read_payload(top.node("payload"), root, d);

  const Fields comp(top.node("compensation"), kComp, d, &root);
  auto& c = robot.compensation;
  c.k = comp.number("k");
  c.velocity_fade_start_ratio = comp.number("velocity_fade_start_ratio");
  c.tcp_speed_limit_m_s = comp.number("tcp_speed_limit_mm_s");
  c.tcp_damping_N_s_per_m = comp.number("tcp_damping_N_s_per_m");
  c.torque_rate_limit_Nm_s = comp.number("torque_rate_limit_Nm_s");
  c.lowpass_cutoff_Hz = comp.number("lowpass_cutoff_Hz");
  c.passivity_margin = comp.number("passivity_margin");
  c.release_stop_time_s = comp.number("release_stop_time_ms");
  c.overspeed_time_constant_s = comp.number("overspeed_time_constant_ms");
  c.wall_force_ratio = comp.number("wall_force_ratio");
  c.wall_damping_ratio = comp.number("wall_damping_ratio");

  const Fields contact(top.node("contact"), kContact, d, &root);
  auto& ct = robot.contact;
  ct.force_threshold_N = contact.number("force_threshold_N");
  ct.teach_force_threshold_N = contact.number("teach_force_threshold_N");
  ct.teach_joint_ratio = contact.number("teach_joint_ratio");
  ct.max_force_N = contact.number("max_force_N");
  ct.confirm_s = contact.number("confirm_ms");
  ct.hold_dither_speed_rad_s = contact.number("hold_dither_speed_deg_s");
  ct.hold_dither_frequency_Hz = contact.number("hold_dither_frequency_Hz");
  if (contact.clean() && ct.teach_force_threshold_N < ct.force_threshold_N)
    d.error(contact.where("teach_force_threshold_N"),
            "expected teach_force_threshold_N >= force_threshold_N (" + num(ct.force_threshold_N) +
                " N): guiding by hand needs the higher threshold, got " + num(ct.teach_force_threshold_N));
  // The sensing hold is a hold: its dither's amplitude (model/trajectory.hpp) stays below 0.25 deg.
  const double dither_deg =
      model::hold_dither_amplitude_rad(ct.hold_dither_speed_rad_s, ct.hold_dither_frequency_Hz) * 180.0 / kPi;
  if (contact.clean() && dither_deg > 0.25)
    d.error(contact.where("hold_dither_speed_deg_s"),
            "expected a dither amplitude hold_dither_speed_deg_s / (2 pi hold_dither_frequency_Hz) <= 0.25 deg (a "
            "hold), got " + num(dither_deg) + " deg: lower the speed or raise the frequency");
  if (d.errors().size() != errors_before) return std::nullopt;
  return robot;
}

LoadResult load_robot_text(std::string_view text, const std::string& name) {
  try {
    return load(text, name);
  } catch (const std::exception& e) {  // bad_alloc and the like: report, never throw
    LoadResult r;
    r.errors.push_back({name, 0, 0, std::string("cannot load: ") + e.what()});
    return r;
  }
}

LoadResult load_robot_file(const std::string& path) {
  const auto fail = [&](const std::string& message) {
    LoadResult r;
    r.errors.push_back({path, 0, 0, message});
    return r;
  };
  std::string text, error;
  if (!read_config_file(path, text, error)) return fail(error);
  return load_robot_text(text, path);
}

bool read_config_file(const std::string& path, std::string& text, std::string& error) {
  try {
    // O_NONBLOCK: opening a FIFO with no writer returns at once instead of waiting for one
    // (then fstat refuses it); a regular file ignores the flag.
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOCTTY);
    if (fd < 0) {
      error = std::string("cannot open the file: ") + std::strerror(errno);
      return false;
    }
    struct Closer {
      int fd;
      ~Closer() { ::close(fd); }
    } closer{fd};
    struct stat st {};
    if (::fstat(fd, &st) != 0) {
      error = std::string("cannot stat the file: ") + std::strerror(errno);
      return false;
    }
    if (S_ISDIR(st.st_mode)) {
      error = "cannot read: a directory, not a file";
      return false;
    }
    if (!S_ISREG(st.st_mode)) {  // a FIFO, socket or device (/dev/zero, /dev/stdin, ...)
      error = std::string("cannot read: not a regular file (") +
              (S_ISFIFO(st.st_mode) ? "a FIFO" : S_ISSOCK(st.st_mode) ? "a socket"
                                                                      : "a device") +
              ")";
      return false;
    }
    // Bounded read: a file that grows while it is read must still fail, not fill memory.
    text.assign(kMaxConfigBytes + 1, '\0');
    std::size_t got = 0;
    while (got < text.size()) {
      const ssize_t k = ::read(fd, text.data() + got, text.size() - got);
      if (k < 0 && errno == EINTR) continue;
      if (k < 0) {
        error = std::string("cannot read the file: ") + std::strerror(errno);
        return false;
      }
      if (k == 0) break;
      got += static_cast<std::size_t>(k);
    }
    text.resize(got);
    if (text.size() > kMaxConfigBytes) {
      error = "file larger than " + std::to_string(kMaxConfigBytes >> 20) + " MiB: not a config file";
      return false;
    }
    return true;
  } catch (const std::exception& e) {
    error = std::string("cannot read the file: ") + e.what();
    return false;
  }
}

std::span<const std::string_view> robot_top_level_keys() {
  static const std::vector<std::string_view> names = [] {
    std::vector<std::string_view> v;
    for (const Key& k : kTop.keys) v.push_back(k.name);
    return v;
  }();
  return names;
}

model::PayloadDescription read_payload(const Node* node, const Node& parent, Diagnostics& d) {
  model::PayloadDescription p;
  const Fields pl(node, kPayload, d, &parent);
  p.mass_kg = pl.number("mass_kg");
  p.com_m = pl.vec3("com_m");
  if (const Node* in = pl.node("inertia_kg_m2")) {
    const Fields inertia(in, kInertia, d);
    p.inertia_com_kg_m2 = read_inertia(inertia);
    if (inertia.clean() && pl.clean()) check_inertial(p.mass_kg, p.inertia_com_kg_m2, *in, d);
  }
  return p;
}

std::string robot_schema_doc() {
  std::string out =
      "# Robot file schema (keys carry their units; the loader converts to SI)\n\n";
  for (const Section* s : kAllSections) out += describe_section(*s) + "\n";
  out += "## effects (friction.effects items)\n{effect: NAME, PARAMETER: value, ...}; NAME one of:\n";
  for (const model::EffectInfo& e : model::effect_catalog()) {
    if (e.truth_only || e.scope != model::EffectScope::joint) continue;
    // Appends, not "literal" + string: GCC 12 false -Wrestrict (PR 105329).
    out.append("  ").append(e.name).append(":");
    for (const model::EffectParamInfo& p : e.params)
      out.append(" ").append(p.name).append(p.default_value ? "" : "*").append(" ").append(range_text(
          Key{.name = p.name, .min = p.min, .max = p.max}));
    out.append(". ").append(e.physics).append("\n");
  }
  out += "  (* = required)\n";
  return out;
}

}  // namespace ff::config
