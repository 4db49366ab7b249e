// The teach-pendant protocol of forcefreed: THE one place its grammar is written (mirrored
// in daemon/PROTOCOL.md). The server (daemon/pendant_server.*) and ffctl (tools/ffctl/)
// both include this header; nothing else defines a wire name.
//
// Transport. Unix stream sockets, line-delimited JSON (RFC 8259), UTF-8, '\n' ends a line
// (a trailing '\r' is ignored). Two sockets:
//   pendant  /run/forcefree/pendant.sock  0660 root:<control group>: every command
//   status   /run/forcefree/status.sock   0666: read-only commands only
// Requests. One JSON object per line, at most kMaxLineBytes bytes (without the '\n'):
//   {"id": <number|string>, "cmd": "<command>", <arguments as further keys>}
// `id` is the client's sequence number, echoed verbatim in the reply. Unknown keys are
// bad_argument (a misspelt key never silently does nothing).
// Replies. Exactly one per request line, in no guaranteed order across requests of one
// connection (commands that go through the cycle answer when the cycle has answered):
//   {"id": .., "ok": true, <result keys>}
//   {"id": .., "ok": false, "error": {"code": "<code>", "message": "<text>"}}
// A line that is not a JSON object, or has no usable id, is answered with "id": null.
// A line longer than kMaxLineBytes: one line_too_long reply ("id": null), the rest of the
// line up to its '\n' is discarded, the connection stays open.
// Pushed lines. Have "event" instead of "id" and are never replies:
//   {"event": "telemetry", <the status result keys>}   while subscribed
//   {"event": "cycle_event", <one events entry>}        while subscribed
// busy: the cycle's ring was full, 16 requests were in flight on the connection, or the cycle
// did not answer within 200 ms; commands carry an expiry the cycle enforces, so a busy
// request was not executed and never will be (safe to retry).
// Units are in key names (q_rad, dq_rad_s, current_A, temp_C, tau_cmd_Nm, t_ns, age_ms);
// SI inside, the *_deg keys are for display only.
//
// Commands (access: R read-only, any socket; S stop, anyone on the pendant socket; C
// control: pendant socket and peer uid 0, the daemon's own uid, or a member of the control
// group, checked by SO_PEERCRED + the peer's groups):
//   status                          R  -> mode, fault_causes, fault_latched, fault_reason, fault_emcy, k,
//                                        speed_scale, enabling, trajectory, drives[], rt, recorder, server
//   version                         R  -> version, protocol, robot, joints
//   events      [n]                 R  -> events[] (last n <= kEventsKept, oldest first); a
//                                        drive_event, and a fault an EMCY caused, carry
//                                        "drive": {event, joint, node, code, code_hex, name,
//                                        text, error_register, vendor}
//   subscribe   [rate_hz]           R  -> telemetry lines at rate_hz in (0, 100], default 10
//   unsubscribe                     R
//   estop                           S  -> fault (estop); left by reset
//   mode        mode                C  mode: "disabled"|"hold"|"teach"
//   set         one of              C  k: (0,1] | speed_scale: (0,1] |
//                                        static_friction: {"joint": J|"all", "method":
//                                        "sign"|"sigmoid"|"dither"} |
//                                        lock: {"joint": J, "locked": bool}
//   reset                           C
//   enable                          C  enabling-device keepalive (send at >= 20 Hz, 50 Hz
//                                        recommended); the connection holds the device
//   release                         C  releases it (closing the connection does too)
//   record      action              C  action: "start"|"stop" -> path (start), stats
//   waypoint    action [file]       C  action: "add"|"clear"|"save"|"load" (control),
//                                        "list" (read-only) -> waypoints[]; file: a name in
//                                        the daemon's waypoint directory ([A-Za-z0-9._-],
//                                        no leading '.', ".json" appended without a '.')
//   play        [speed_scale]       C  path current pose -> waypoints; speed_scale (0, 1]
//   identify    experiment joints   C  experiment: "steps"|"sine"|"chirp"; joints: [J..];
//                                        steps: range_rad, speeds_rad_s[], accel_rad_s2
//                                        sine: amplitude_rad, growth_rad_s, omega_rad_s,
//                                              duration_s
//                                        chirp: amplitude_rad, omega0_rad_s, sweep_rad_s2,
//                                               duration_s
//   reload                          C  re-read the daemon's --config file (as --check does),
//                                        swap the model between two cycles; disabled or hold
//                                        only -> message; refused (the running model kept)
//                                        with the reason, FILE:LINE:COL for a bad file
// Joints are numbered from 1 on the wire. estop is S because a stop is always allowed: it
// can only take torque away (it is not allowed on the status socket, which is 0666 and
// reachable by every local user, and so is no place for a button that halts production).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string_view>

namespace ff::daemon::protocol {

inline constexpr int kVersion = 1;
inline constexpr std::size_t kMaxLineBytes = 4096;
inline constexpr double kMaxSubscribeRate_Hz = 100.0;
inline constexpr double kDefaultSubscribeRate_Hz = 10.0;
inline constexpr std::size_t kEventsKept = 256;
inline constexpr std::string_view kDefaultPendantSocket = "/run/forcefree/pendant.sock";
inline constexpr std::string_view kDefaultStatusSocket = "/run/forcefree/status.sock";

// Error codes: wire name, text. One table (STYLE.md "protocol codes in one constexpr table").
enum class Error : std::uint8_t {
  parse_error,
  line_too_long,
  unknown_command,
  bad_argument,
  permission_denied,
  refused,
  busy,
  internal,
};

struct ErrorInfo {
  Error code;
  std::string_view wire;
  std::string_view text;
};

inline constexpr std::array<ErrorInfo, 8> kErrors{{
    {Error::parse_error, "parse_error", "the line is not a JSON object"},
    {Error::line_too_long, "line_too_long", "the line exceeds 4096 bytes; it was discarded"},
    {Error::unknown_command, "unknown_command", "no such command"},
    {Error::bad_argument, "bad_argument", "a missing, unknown or ill-typed argument"},
    {Error::permission_denied, "permission_denied", "this peer or socket may not send this command"},
    {Error::refused, "refused", "the state machine refused the request (the message says why)"},
    {Error::busy, "busy", "the control cycle did not take the request in time; it was not executed"},
    {Error::internal, "internal", "an internal error (a bug, or the host ran out of a resource)"},
}};

constexpr const ErrorInfo& error_info(Error e) noexcept { return kErrors[static_cast<std::size_t>(e)]; }
constexpr std::string_view error_name(Error e) noexcept { return error_info(e).wire; }
constexpr bool parse_error_name(std::string_view s, Error& out) noexcept {
  for (const ErrorInfo& i : kErrors)
    if (i.wire == s) {
      out = i.code;
      return true;
    }
  return false;
}

// Commands and who may send them.
enum class Access : std::uint8_t { read_only, stop, control };

struct CommandInfo {
  std::string_view name;
  Access access;
  std::string_view args;  // for help texts
  std::string_view help;
};

inline constexpr std::array<CommandInfo, 16> kCommands{{
    {"status", Access::read_only, "", "mode, faults, settings, every drive, RT counters"},
    {"version", Access::read_only, "", "daemon and protocol version, robot"},
    {"events", Access::read_only, "[n]", "the last n events of the control cycle"},
    {"subscribe", Access::read_only, "[rate_hz]", "push telemetry lines at rate_hz (<= 100)"},
    {"unsubscribe", Access::read_only, "", "stop telemetry lines"},
    {"estop", Access::stop, "", "emergency stop: fault, zero torque; left by reset"},
    {"mode", Access::control, "mode", "request disabled|hold|teach"},
    {"set", Access::control, "k|speed_scale|static_friction|lock", "change a teaching parameter"},
    {"reset", Access::control, "", "leave fault (to disabled) once the cause is gone"},
    {"enable", Access::control, "", "enabling-device keepalive (>= 20 Hz)"},
    {"release", Access::control, "", "release the enabling device"},
    {"record", Access::control, "action", "recorder start|stop"},
    {"waypoint", Access::control, "action [file]", "add|list|clear|save|load (list: read-only)"},
    {"play", Access::control, "[speed_scale]", "play current pose -> waypoints"},
    {"identify", Access::control, "experiment joints ...", "run an identification experiment"},
    {"reload", Access::control, "", "re-read the robot file (disabled/hold only)"},
}};

constexpr const CommandInfo* find_command(std::string_view name) noexcept {
  for (const CommandInfo& c : kCommands)
    if (c.name == name) return &c;
  return nullptr;
}

// Names of bit sets and enums that appear on the wire.
struct BitName {
  std::uint32_t bit;
  std::string_view name;
};

// daemon/modes.hpp FaultCause.
inline constexpr std::array<BitName, 9> kFaultNames{{
    {1u << 0, "drive"},
    {1u << 1, "data_lost"},
    {1u << 2, "hard_limit"},
    {1u << 3, "non_finite"},
    {1u << 4, "overrun"},
    {1u << 5, "estop"},
    {1u << 6, "speed"},
    {1u << 7, "bus"},
    {1u << 8, "bus_down"},
}};

// daemon/control_api.hpp JointFlag (low byte) and model::TeachFlag (high byte).
inline constexpr std::array<BitName, 10> kJointFlagNames{{
    {1u << 0, "fresh"},
    {1u << 1, "locked"},
    {1u << 2, "enabled"},
    {1u << 3, "drive_fault"},
    {1u << 4, "recovery"},
    {1u << 8, "in_limit_zone"},
    {1u << 9, "at_limit"},
    {1u << 10, "over_speed"},
    {1u << 11, "tcp_limited"},
    {1u << 12, "saturated"},
}};

// model::StaticFrictionMethod, in enum order.
inline constexpr std::array<std::string_view, 3> kStaticFrictionNames{{"sign", "sigmoid", "dither"}};

// daemon/control_api.hpp EventKind, in enum order.
inline constexpr std::array<std::string_view, 9> kEventKindNames{
    {"mode_changed", "refused", "fault", "keepalive_lost", "overrun", "drive_event", "trajectory_done", "gravity_check",
     "contact"}};

// daemon/control_api.hpp DriveEventKind, in enum order (the "event" key of a "drive" object).
inline constexpr std::array<std::string_view, 5> kDriveEventNames{
    {"none", "emcy", "nmt", "state", "comm"}};

// ffctl's exit codes (docs/design.md "Contracts").
inline constexpr int kExitOk = 0, kExitRuntime = 1, kExitInvalid = 2, kExitRefused = 3;

}  // namespace ff::daemon::protocol
