// What crosses between the RT cycle and the non-RT threads of forcefreed. All of it is
// trivially copyable and travels through SPSC rings or a seqlock (rt/):
//
//   pendant server --Command-->  [ring]  --> cycle --CommandReply--> [ring] --> server
//   cycle --TelemetrySample--> [ring] --> recorder (log v1, flight recorder)
//   cycle --Event--> [ring] --> server (events command, stderr/journal)
//   DriveIo --DriveEvent--> cycle (pop_event() inside step(): EMCY, NMT, ...) --> Event
//   cycle --Status--> [seqlock] --> server (status, subscribe, watch), notifier (watchdog)
//
// Units: SI (rad, rad/s, A, Nm, degC); times in ns of CLOCK_MONOTONIC.
#pragma once

#include "daemon/modes.hpp"
#include "model/robot_description.hpp"

#include <array>
#include <cstdint>
#include <string_view>

namespace ff::daemon {

inline constexpr int kJ = model::kMaxJoints;

// A set of joints, one bit per joint (locks, recovery): as wide as the joint arrays.
using JointMask = std::uint32_t;
static_assert(kJ <= 32, "JointMask has one bit per joint");
constexpr JointMask joint_bit(int j) noexcept { return JointMask{1} << static_cast<unsigned>(j); }

// A joint trajectory the cycle can follow (playback paths, identification experiments).
// Built and destroyed by non-RT threads; sample() is RT-safe.
class JointTrajectory {
 public:
  virtual ~JointTrajectory() = default;
  virtual double duration_s() const noexcept = 0;
  // Writes n joint positions, velocities and accelerations at time t since the start.
  virtual void sample(double t_s, double* q, double* dq, double* ddq, int n) const noexcept = 0;
};

enum class CommandKind : std::uint8_t {
  set_mode,         // mode
  keepalive,        // enabling device held by `client` (>= 20 Hz)
  release,          // enabling device released by `client` (or the client vanished)
  estop,
  reset,
  set_k,            // value
  set_speed_scale,  // value in (0, 1]
  set_static_friction,  // joint (-1: all), ivalue = model::StaticFrictionMethod
  lock_joint,       // joint, ivalue 1 = lock, 0 = free
  capture_pose,     // reply carries the current q (waypoint add)
  play,             // trajectory (ownership passes to the cycle)
  identify,         // trajectory
};

struct Command {
  CommandKind kind = CommandKind::set_mode;
  std::uint32_t seq = 0;      // echoed in the reply
  std::uint64_t client = 0;   // pendant connection id
  Mode mode = Mode::disabled;
  int joint = -1;
  std::int32_t ivalue = 0;
  double value = 0.0;
  JointTrajectory* trajectory = nullptr;
  // CLOCK_MONOTONIC ns after which the cycle refuses the command unexecuted (0: never), so a
  // request its sender already answered `busy` is never acted on late.
  std::int64_t expires_ns = 0;
};

// The gravity check's evidence (daemon/gravity_check.hpp, docs/teaching.md section 5): the
// joint it names (the worst inconsistent joint; for consistent / cannot tell the joint with
// the largest |G|), its mean measured and model torque and the band (GC1).
enum class GravityVerdict : std::uint8_t { none, pending, probing, consistent, cannot_tell, inconsistent };

constexpr std::string_view gravity_verdict_name(GravityVerdict v) noexcept {
  switch (v) {
    case GravityVerdict::none: return "none";
    case GravityVerdict::pending: return "pending";
    case GravityVerdict::probing: return "probing";
    case GravityVerdict::consistent: return "consistent";
    case GravityVerdict::cannot_tell: return "cannot_tell";
    case GravityVerdict::inconsistent: return "inconsistent";
  }
  return "?";
}

struct GravityReport {
  GravityVerdict verdict = GravityVerdict::none;
  int joint = -1;  // 0-based
  double tau_meas_Nm = 0.0, tau_model_Nm = 0.0, band_Nm = 0.0;
};

// A contact detection (daemon/contact_check.hpp (CD1)-(CD3)): what fired, the joint with the
// largest excess over its threshold and the estimated flange wrench with its band.
enum class ContactKind : std::uint8_t { none, joint, force, force_limit };

constexpr std::string_view contact_kind_name(ContactKind k) noexcept {
  switch (k) {
    case ContactKind::none: return "none";
    case ContactKind::joint: return "joint";
    case ContactKind::force: return "force";
    case ContactKind::force_limit: return "force_limit";
  }
  return "?";
}

struct ContactReport {
  ContactKind kind = ContactKind::none;
  int joint = -1;                       // 0-based
  double tau_ext_Nm = 0.0, tau_band_Nm = 0.0;  // that joint's estimate and band
  double threshold = 0.0;               // of the test that fired: Nm (joint) or N (force, force_limit)
  std::array<double, 3> F_N{}, M_Nm{}, F_band_N{};  // flange wrench, base frame (model/wrench.hpp)
  double force_N = 0.0, force_band_N = 0.0;          // |F|, |band_F|
};

struct CommandReply {
  std::uint32_t seq = 0;
  bool ok = false;
  std::string_view reason;  // static storage (transition table, cycle's literals)
  std::array<double, kJ> q{};  // capture_pose: the pose
  JointTrajectory* retired = nullptr;  // a trajectory the cycle no longer uses: delete it
  GravityReport gravity{};  // teach refused by the gravity check: its numbers (else verdict none)
};

// Per joint flags in telemetry.
enum JointFlag : std::uint16_t {
  kJointFresh = 1 << 0,
  kJointLocked = 1 << 1,
  kJointEnabled = 1 << 2,   // drive in Operation enabled
  kJointDriveFault = 1 << 3,
  kJointRecovery = 1 << 4,  // outside its range: may only be moved back in (modes.hpp "Recovery")
  // bits 8..15: model::TeachFlag of the teaching law
};

struct TelemetrySample {
  std::uint64_t seq = 0;   // cycle counter
  std::int64_t t_ns = 0;   // CLOCK_MONOTONIC at the cycle's wake-up
  Mode mode = Mode::disabled;
  std::uint8_t joints = 0;
  std::uint32_t fault = 0;  // FaultCause bits
  std::array<double, kJ> q{}, dq{}, current_A{}, temp_C{}, tau_cmd_Nm{}, current_model_A{};
  // External torque on the arm, momentum observer (model/external_torque.hpp), and its +- band.
  std::array<double, kJ> tau_ext_est_Nm{}, tau_ext_band_Nm{};
  // The wrench at the flange that explains it (model/wrench.hpp, damped least squares): Fx, Fy,
  // Fz [N], Mx, My, Mz [Nm], base frame, moments about the flange; its +- band, and the
  // condition number of the flange Jacobian (inf at a singularity).
  std::array<double, 6> wrench_est{}, wrench_band{};
  double wrench_condition = 0.0;
  std::array<std::uint16_t, kJ> flags{};
  std::array<std::uint8_t, kJ> drive_state{};  // drivers::cia402::State
};

// What a drive reported (EMCY, heartbeat, ...), as the DriveIo hands it to the cycle.
enum class DriveEventKind : std::uint8_t {
  none,
  emcy,           // code: EMCY error code (0x0000: error reset / no error), error_register, vendor
  nmt,            // code: NMT state from the heartbeat (changes and every boot-up)
  state,          // code: drivers::cia402::State the drive entered (Fault, Fault reaction active)
  comm,           // code: 1 = no data for --max-missed cycles in a row, 0 = data again
};

struct DriveEvent {
  DriveEventKind kind = DriveEventKind::none;
  int joint = -1;  // 0-based
  std::uint8_t node = 0;
  std::uint8_t error_register = 0;  // emcy: object 0x1001
  std::uint16_t code = 0;
  std::array<std::uint8_t, 5> vendor{};  // emcy: manufacturer-specific bytes
  std::string_view name, text;  // the code's entry in the drivers' tables (static storage)
};

enum class EventKind : std::uint8_t {
  mode_changed,     // from, to
  refused,          // a request the state machine refused (reason)
  fault,            // cause bits in `code`, joint if one is to blame
  keepalive_lost,   // teach -> hold after the enabling timeout
  overrun,          // code = missed deadlines
  drive_event,      // DriveEvent from the drives (code = drive.code, joint)
  trajectory_done,
  gravity_check,    // the hold torque contradicts the model's gravity (gravity: the numbers)
  contact,          // a contact / collision stopped the motion in hold (contact: the estimate)
};

struct Event {
  EventKind kind = EventKind::mode_changed;
  std::uint64_t cycle = 0;
  std::int64_t t_ns = 0;
  Mode from = Mode::disabled, to = Mode::disabled;
  std::uint32_t code = 0;
  int joint = -1;
  std::string_view reason;
  // drive_event: what the drive sent; fault / mode_changed into fault: the EMCY that caused it.
  DriveEvent drive{};
  GravityReport gravity{};  // gravity_check, and refused by it
  ContactReport contact{};  // contact (kind none otherwise)
};

// The latest state for status queries, written by the cycle every cycle.
struct Status {
  TelemetrySample last;
  std::uint32_t fault_causes = 0;      // present causes (fault mode)
  std::uint32_t fault_latched = 0;     // causes that entered fault
  std::string_view fault_reason;       // present causes in words (FaultMonitor::present_reason; DriveIo storage)
  DriveEvent fault_emcy{};             // the first EMCY with an error since entering fault (kind none: none)
  std::uint64_t enabling_client = 0;   // 0: nobody holds the enabling device
  std::int64_t last_keepalive_ns = 0;
  double k = 0.0, speed_scale = 1.0;
  JointMask locked_mask = 0;    // locked joints (cleared on fault and disable)
  JointMask recovery_mask = 0;  // joints in recovery (modes.hpp "Recovery")
  bool sensing_hold = false;    // hold dithers the joints (contact.hold_dither_speed_deg_s; docs/physics.md X8)
  std::array<std::uint8_t, kJ> static_friction{};
  double trajectory_t_s = 0.0, trajectory_duration_s = 0.0;
  std::uint64_t overruns = 0, missed_deadlines = 0;
  std::array<double, kJ> pos_min_rad{}, pos_max_rad{};
  std::array<std::uint32_t, kJ> consecutive_missed{};
  GravityReport gravity{};  // the gravity check's latest verdict (daemon/gravity_check.hpp)
  ContactReport contact{};  // the latest contact detection since start (kind none: none)
  std::uint64_t contact_cycle = 0;  // its cycle
  bool rt_ok = false;
};

}  // namespace ff::daemon
