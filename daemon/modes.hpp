// Operating modes of forcefreed and the named transitions between them: one table, a pure
// function, every refusal with its reason. RT-safe (constexpr data, no allocation).
//
//   disabled --enable--> hold --teach--> teach          (teach needs the enabling device
//                                                        and the gravity check's verdict:
//                                                        daemon/gravity_check.hpp)
//   hold --play--> playback, hold --identify--> identify (need a path / an experiment)
//   teach|playback|identify --hold--> hold               (also: enabling released, path done)
//   hold|teach|playback|identify --disable--> disabled
//   any --fault--> fault (drive fault, EMCY, lost data, limit, non-finite, overrun, estop;
//                  daemon/fault_monitor.hpp decides, after the control law, so a non-finite
//                  command faults like a non-finite measurement)
//   fault --reset--> disabled                            (only once the cause is gone)
// Torque is never enabled automatically: disabled is the state after start and after reset.
// Locks (ffctl lock) clear on entering fault and disabled (so reset clears them too).
//
// Recovery (as UR's and Franka's controllers): a joint outside its position range
// [pos_min, pos_max] while torque is off (disabled or fault: at start-up, after a fault) is
// in recovery; its bound is where it rests. It is never a dead end:
//   - resting there is no hard-limit fault (reset is allowed, enable and hold are allowed);
//   - with torque on, the bound follows the joint only inwards, and a hard-limit fault comes
//     only if the joint goes more than hard_limit_margin_rad beyond its bound;
//   - teach moves it only back towards its range: gravity, friction compensation only while
//     it moves inwards, and a stiff wall (spring-damper) at the bound outwards (cycle.hpp);
//   - play and identify are refused while any joint is in recovery;
//   - the recovery ends once the joint is inside its range; the normal limits apply again.
#pragma once

#include <cstdint>
#include <string_view>

namespace ff::daemon {

enum class Mode : std::uint8_t { disabled, hold, teach, playback, identify, fault };

constexpr std::string_view mode_name(Mode m) noexcept {
  switch (m) {
    case Mode::disabled: return "disabled";
    case Mode::hold: return "hold";
    case Mode::teach: return "teach";
    case Mode::playback: return "playback";
    case Mode::identify: return "identify";
    case Mode::fault: return "fault";
  }
  return "?";
}

constexpr bool parse_mode(std::string_view s, Mode& out) noexcept {
  for (Mode m : {Mode::disabled, Mode::hold, Mode::teach, Mode::playback, Mode::identify, Mode::fault})
    if (mode_name(m) == s) {
      out = m;
      return true;
    }
  return false;
}

// What the state machine needs to know besides the modes.
struct TransitionConditions {
  bool drives_ready = false;    // every drive present, fresh and fault-free
  bool rt_ok = false;           // real-time setup succeeded, or --no-rt given
  bool enabling_held = false;   // a pendant's enabling keepalive is fresh
  bool has_path = false;        // waypoints or a recording to play
  bool fault_cause_gone = false;
  // The gravity check in hold (daemon/gravity_check.hpp, docs/teaching.md section 5):
  bool gravity_settling = false;      // no verdict yet: the arm has not rested long enough
  bool gravity_probing = false;       // the probe (GC2) moves the arm: teach waits for it
  bool gravity_inconsistent = false;  // the holding torque contradicts the model's gravity
};

// The refusal while the gravity check has no verdict yet; clients may retry on it (ffctl teach).
inline constexpr std::string_view kGravitySettlingReason =
    "gravity check pending: the arm must rest in hold (drives enabled, still) for a moment first; try again";

// The refusal while the probe (GC2) runs; clients may retry on it too.
inline constexpr std::string_view kGravityProbingReason =
    "gravity check probing: each joint moves 1 deg up and down in hold (2 s) to weigh the arm; try again";
// A teach refusal a client should answer by asking again shortly (ffctl teach does, up to 8 s).
constexpr bool teach_retry_reason(std::string_view reason) noexcept {
  return reason.find(kGravitySettlingReason) != std::string_view::npos ||
         reason.find(kGravityProbingReason) != std::string_view::npos;
}
// Teach ended in hold by the unverified window (gravity_check.hpp, GC3).
inline constexpr std::string_view kGravityWindowReason =
    "gravity window: a joint the gravity probe could not verify at the teach start (its gravity too small there) "
    "left the range where a wrong kt or mass cannot drop it; hold. Teach again: the probe weighs the arm here";
inline constexpr std::string_view kGravityInconsistentReason =
    "the torque holding the arm does not match the model's gravity: check kt / mass / payload in the robot file "
    "(or let go of the arm)";

struct TransitionResult {
  bool allowed;
  std::string_view name;    // the transition's name, e.g. "enable"
  std::string_view reason;  // why it was refused (empty when allowed)
};

constexpr TransitionResult check_transition(Mode from, Mode to, const TransitionConditions& c) noexcept {
  if (from == to) return {true, "stay", ""};
  if (to == Mode::fault) return {true, "fault", ""};
  if (from == Mode::fault) {
    if (to != Mode::disabled) return {false, "reset", "a fault is left only by reset, to disabled"};
    if (!c.fault_cause_gone) return {false, "reset", "the fault's cause is still present"};
    return {true, "reset", ""};
  }
  if (to == Mode::disabled) return {true, "disable", ""};
  if (from == Mode::disabled) {
    if (to != Mode::hold) return {false, "enable", "from disabled only hold can be entered (enable first)"};
    if (!c.rt_ok) return {false, "enable", "real-time setup failed; restart with --no-rt to enable drives anyway"};
    if (!c.drives_ready) return {false, "enable", "not every drive is present, fresh and fault-free"};
    return {true, "enable", ""};
  }
  if (to == Mode::hold) return {true, "hold", ""};
  if (from != Mode::hold) return {false, "switch", "change to hold first"};
  switch (to) {
    case Mode::teach:
      if (!c.enabling_held) return {false, "teach", "teach needs the enabling device held (ffctl teach, or enable keepalives at >= 20 Hz)"};
      if (c.gravity_settling) return {false, "teach", kGravitySettlingReason};
      if (c.gravity_probing) return {false, "teach", kGravityProbingReason};
      if (c.gravity_inconsistent) return {false, "teach", kGravityInconsistentReason};
      return {true, "teach", ""};
    case Mode::playback:
      if (!c.has_path) return {false, "play", "no waypoints or recording loaded"};
      return {true, "play", ""};
    case Mode::identify: return {true, "identify", ""};
    default: return {false, "switch", "not a reachable mode"};
  }
}

// Why the daemon is in fault: a bit set, so several causes can be present at once.
enum FaultCause : std::uint32_t {
  kFaultNone = 0,
  kFaultDrive = 1u << 0,        // a drive reports Fault / sent an EMCY
  kFaultDataLost = 1u << 1,     // N consecutive cycles without fresh data
  kFaultHardLimit = 1u << 2,    // position beyond the hard limit
  kFaultNonFinite = 1u << 3,    // NaN/inf in measurements or commands
  kFaultOverrun = 1u << 4,      // loop overrun beyond the budget
  kFaultEstop = 1u << 5,        // operator estop
  kFaultSpeed = 1u << 6,        // speed beyond the joint maximum
  kFaultBus = 1u << 7,          // the bus reported an error (down, syscall failure)
  kFaultBusDown = 1u << 8,      // a bus's link is down (present until it is up again)
};

}  // namespace ff::daemon
