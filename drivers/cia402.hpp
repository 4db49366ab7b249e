#pragma once
// CiA 402 (IEC 61800-7-201) drive profile: objects, controlword commands, statusword decoding,
// the drive-side power state machine (one pure function shared by the master's expectations
// and the emulator), modes of operation and per-drive scaling between drive units (counts,
// per-mille) and SI at the joint (rad, rad/s, A, Nm, degC).
// Everything is constexpr/noexcept; RT-safe.
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <string_view>

#include "drivers/canopen.hpp"

namespace ff::drivers::cia402 {

// ---- Object dictionary entries used by forcefree (CiA 402-2) --------------------------------
namespace obj {
inline constexpr std::uint16_t kControlword = 0x6040;        // u16
inline constexpr std::uint16_t kStatusword = 0x6041;         // u16
inline constexpr std::uint16_t kQuickStopOption = 0x605A;    // i16
inline constexpr std::uint16_t kModesOfOperation = 0x6060;   // i8
inline constexpr std::uint16_t kModesDisplay = 0x6061;       // i8
inline constexpr std::uint16_t kPositionActual = 0x6064;     // i32, user units (see Scaling)
inline constexpr std::uint16_t kVelocityActual = 0x606C;     // i32, user units / s
inline constexpr std::uint16_t kTargetTorque = 0x6071;       // i16, per-mille of 0x6076
inline constexpr std::uint16_t kMotorRatedCurrent = 0x6075;  // u32, mA
inline constexpr std::uint16_t kMotorRatedTorque = 0x6076;   // u32, mNm
inline constexpr std::uint16_t kTorqueActual = 0x6077;       // i16, per-mille of 0x6076
inline constexpr std::uint16_t kCurrentActual = 0x6078;      // i16, per-mille of 0x6075
inline constexpr std::uint16_t kTargetPosition = 0x607A;     // i32, user units
inline constexpr std::uint16_t kPositionFactor = 0x6093;     // u32[2]: numerator, divisor
inline constexpr std::uint16_t kTorqueOffset = 0x60B2;       // i16, per-mille of 0x6076
// Manufacturer-specific (0x2000..0x5FFF): drive temperature, i16, 0.1 degC. Vendors differ;
// configurable through the PDO mapping table, this is forcefree's default.
inline constexpr std::uint16_t kDriveTemperature = 0x2100;
}  // namespace obj

// The mapped-object descriptions (bit length and signedness) used in PDO mappings.
namespace mapped {
using canopen::MappedObject;
inline constexpr MappedObject kControlword{obj::kControlword, 0, 16, false};
inline constexpr MappedObject kStatusword{obj::kStatusword, 0, 16, false};
inline constexpr MappedObject kPositionActual{obj::kPositionActual, 0, 32, true};
inline constexpr MappedObject kVelocityActual{obj::kVelocityActual, 0, 32, true};
inline constexpr MappedObject kTargetTorque{obj::kTargetTorque, 0, 16, true};
inline constexpr MappedObject kTorqueActual{obj::kTorqueActual, 0, 16, true};
inline constexpr MappedObject kCurrentActual{obj::kCurrentActual, 0, 16, true};
inline constexpr MappedObject kTargetPosition{obj::kTargetPosition, 0, 32, true};
inline constexpr MappedObject kTorqueOffset{obj::kTorqueOffset, 0, 16, true};
inline constexpr MappedObject kModesDisplay{obj::kModesDisplay, 0, 8, true};
inline constexpr MappedObject kDriveTemperature{obj::kDriveTemperature, 0, 16, true};
}  // namespace mapped

// ---- Modes of operation 0x6060 / display 0x6061 (CiA 402-2 §6.3) ----------------------------
enum class Mode : std::int8_t {
  None = 0,
  ProfilePosition = 1,
  ProfileVelocity = 3,
  ProfileTorque = 4,
  Homing = 6,
  CyclicSyncPosition = 8,  // CSP
  CyclicSyncVelocity = 9,  // CSV
  CyclicSyncTorque = 10,   // CST
};

// ---- Controlword 0x6040 (CiA 402-2 §6.2.1, Table "command coding") --------------------------
// Bits: 0 switch on, 1 enable voltage, 2 quick stop (active low), 3 enable operation,
// 7 fault reset (rising edge).
namespace cw {
inline constexpr std::uint16_t kSwitchOn = 1U << 0;
inline constexpr std::uint16_t kEnableVoltage = 1U << 1;
inline constexpr std::uint16_t kQuickStop = 1U << 2;  // 0 = quick stop requested
inline constexpr std::uint16_t kEnableOperation = 1U << 3;
inline constexpr std::uint16_t kFaultReset = 1U << 7;
inline constexpr std::uint16_t kHalt = 1U << 8;
}  // namespace cw

enum class Command : std::uint8_t {
  Shutdown, SwitchOn /* = disable operation: same coding */, EnableOperation, DisableVoltage, QuickStop, FaultReset, None
};
struct CommandEntry {
  Command command;
  std::uint16_t mask;   // bits that define the command
  std::uint16_t value;  // their value; this is also the word the master sends
  std::string_view name;
  std::string_view text;
};
// Order matters for decoding: first match wins (fault reset edge is handled separately).
inline constexpr std::array<CommandEntry, 6> kCommands{{
    {Command::DisableVoltage, 0x0082, 0x0000, "disable_voltage", "Disable voltage (xxxx xx0x)"},
    {Command::QuickStop, 0x0086, 0x0002, "quick_stop", "Quick stop (xxxx x01x)"},
    {Command::Shutdown, 0x0087, 0x0006, "shutdown", "Shutdown (xxxx x110)"},
    {Command::SwitchOn, 0x008F, 0x0007, "switch_on", "Switch on / disable operation (xxxx 0111)"},
    {Command::EnableOperation, 0x008F, 0x000F, "enable_operation", "Switch on + enable operation (xxxx 1111)"},
    {Command::FaultReset, 0x0080, 0x0080, "fault_reset", "Fault reset (0 -> 1 edge of bit 7)"},
}};
inline constexpr std::uint16_t kCwShutdown = 0x0006;
inline constexpr std::uint16_t kCwSwitchOn = 0x0007;
inline constexpr std::uint16_t kCwDisableOperation = 0x0007;
inline constexpr std::uint16_t kCwEnableOperation = 0x000F;
inline constexpr std::uint16_t kCwDisableVoltage = 0x0000;
inline constexpr std::uint16_t kCwQuickStop = 0x0002;
inline constexpr std::uint16_t kCwFaultReset = 0x0080;

// Command carried by a controlword, bit 7 ignored (the fault-reset edge is the caller's
// comparison with the previous word). "Disable operation" decodes as SwitchOn (same coding).
[[nodiscard]] constexpr Command decode_command(std::uint16_t word) noexcept {
  const auto w = static_cast<std::uint16_t>(word & ~cw::kFaultReset);
  for (const auto& e : kCommands) {
    if (e.command != Command::FaultReset && (w & e.mask & 0x7FU) == (e.value & 0x7FU)) return e.command;
  }
  return Command::None;
}

// ---- Statusword 0x6041 (CiA 402-2 §6.2.2) -----------------------------------------------------
namespace sw {
inline constexpr std::uint16_t kReadyToSwitchOn = 1U << 0;
inline constexpr std::uint16_t kSwitchedOn = 1U << 1;
inline constexpr std::uint16_t kOperationEnabled = 1U << 2;
inline constexpr std::uint16_t kFault = 1U << 3;
inline constexpr std::uint16_t kVoltageEnabled = 1U << 4;
inline constexpr std::uint16_t kQuickStop = 1U << 5;  // 0 = quick stop active
inline constexpr std::uint16_t kSwitchOnDisabled = 1U << 6;
inline constexpr std::uint16_t kWarning = 1U << 7;
inline constexpr std::uint16_t kRemote = 1U << 9;
inline constexpr std::uint16_t kTargetReached = 1U << 10;
inline constexpr std::uint16_t kInternalLimit = 1U << 11;
}  // namespace sw

enum class State : std::uint8_t {
  NotReadyToSwitchOn, SwitchOnDisabled, ReadyToSwitchOn, SwitchedOn, OperationEnabled,
  QuickStopActive, FaultReactionActive, Fault, Unknown
};
struct StateEntry {
  State state;
  std::uint16_t mask;
  std::uint16_t value;  // also the canonical statusword (low byte) for encode
  std::string_view name;
  std::string_view text;
};
// CiA 402-2 Table "state coding" (x = don't care).
inline constexpr std::array<StateEntry, 8> kStates{{
    {State::NotReadyToSwitchOn, 0x004F, 0x0000, "not_ready_to_switch_on", "Not ready to switch on (x0xx 0000)"},
    {State::SwitchOnDisabled, 0x004F, 0x0040, "switch_on_disabled", "Switch on disabled (x1xx 0000)"},
    {State::ReadyToSwitchOn, 0x006F, 0x0021, "ready_to_switch_on", "Ready to switch on (x01x 0001)"},
    {State::SwitchedOn, 0x006F, 0x0023, "switched_on", "Switched on (x01x 0011)"},
    {State::OperationEnabled, 0x006F, 0x0027, "operation_enabled", "Operation enabled (x01x 0111)"},
    {State::QuickStopActive, 0x006F, 0x0007, "quick_stop_active", "Quick stop active (x00x 0111)"},
    {State::FaultReactionActive, 0x004F, 0x000F, "fault_reaction_active", "Fault reaction active (x0xx 1111)"},
    {State::Fault, 0x004F, 0x0008, "fault", "Fault (x0xx 1000)"},
}};
[[nodiscard]] constexpr State decode_state(std::uint16_t statusword) noexcept {
  for (const auto& e : kStates) {
    if ((statusword & e.mask) == e.value) return e.state;
  }
  return State::Unknown;
}
[[nodiscard]] constexpr std::string_view state_name(State s) noexcept {
  for (const auto& e : kStates) {
    if (e.state == s) return e.name;
  }
  return "unknown";
}
// Statusword a drive reports in a state: the table's value, plus "voltage enabled" (bit 4)
// where the power stage is on, plus "remote" (bit 9: controlled over the bus).
[[nodiscard]] constexpr std::uint16_t encode_statusword(State s, std::uint16_t extra_bits = sw::kRemote) noexcept {
  std::uint16_t w = 0;
  for (const auto& e : kStates) {
    if (e.state == s) w = e.value;
  }
  const bool voltage = s == State::ReadyToSwitchOn || s == State::SwitchedOn || s == State::OperationEnabled ||
                       s == State::QuickStopActive || s == State::FaultReactionActive;
  return static_cast<std::uint16_t>(w | (voltage ? sw::kVoltageEnabled : 0U) | extra_bits);
}

// ---- Drive-side state machine (CiA 402-2 §6.2.3, Figure "state machine", transitions 0..16) --
struct DriveInputs {
  State state = State::NotReadyToSwitchOn;
  std::uint16_t controlword = 0;
  std::uint16_t previous_controlword = 0;  // for the fault-reset rising edge
  bool fault_present = false;       // a fault condition exists in the drive now
  bool initialised = true;          // self-test done (transition 1 from Not ready)
  bool fault_reaction_done = true;  // fault reaction finished (transition 14)
  bool quick_stop_done = false;     // quick-stop ramp finished (transition 12 by option code)
};
struct DriveStep {
  State state;
  std::uint8_t transition;  // CiA 402 transition number, 0 = no transition
};
// What a drive does with one controlword in one state. Pure function: the master uses it to
// know what to expect, the emulator to behave. One transition per call; 0x0F in "Ready to
// switch on" takes 3 then (next call) 4, as drives that implement the shortcut do internally.
[[nodiscard]] constexpr DriveStep drive_step(const DriveInputs& in) noexcept {
  const State s = in.state;
  // 13: fault occurs in any state except Fault / Fault reaction active.
  if (in.fault_present && s != State::Fault && s != State::FaultReactionActive) {
    return {State::FaultReactionActive, 13};
  }
  const Command c = decode_command(in.controlword);
  const bool reset_edge = (in.controlword & cw::kFaultReset) != 0U && (in.previous_controlword & cw::kFaultReset) == 0U;
  switch (s) {
    case State::NotReadyToSwitchOn:
      return in.initialised ? DriveStep{State::SwitchOnDisabled, 1} : DriveStep{s, 0};
    case State::SwitchOnDisabled:
      if (c == Command::Shutdown) return {State::ReadyToSwitchOn, 2};
      return {s, 0};
    case State::ReadyToSwitchOn:
      if (c == Command::SwitchOn || c == Command::EnableOperation) return {State::SwitchedOn, 3};
      if (c == Command::DisableVoltage || c == Command::QuickStop) return {State::SwitchOnDisabled, 7};
      return {s, 0};
    case State::SwitchedOn:
      if (c == Command::EnableOperation) return {State::OperationEnabled, 4};
      if (c == Command::Shutdown) return {State::ReadyToSwitchOn, 6};
      if (c == Command::DisableVoltage || c == Command::QuickStop) return {State::SwitchOnDisabled, 10};
      return {s, 0};
    case State::OperationEnabled:
      if (c == Command::SwitchOn) return {State::SwitchedOn, 5};  // disable operation
      if (c == Command::Shutdown) return {State::ReadyToSwitchOn, 8};
      if (c == Command::DisableVoltage) return {State::SwitchOnDisabled, 9};
      if (c == Command::QuickStop) return {State::QuickStopActive, 11};
      return {s, 0};
    case State::QuickStopActive:
      if (c == Command::DisableVoltage || in.quick_stop_done) return {State::SwitchOnDisabled, 12};
      if (c == Command::EnableOperation) return {State::OperationEnabled, 16};  // option codes 5..8
      return {s, 0};
    case State::FaultReactionActive:
      return in.fault_reaction_done ? DriveStep{State::Fault, 14} : DriveStep{s, 0};
    case State::Fault:
      if (reset_edge && !in.fault_present) return {State::SwitchOnDisabled, 15};
      return {s, 0};
    case State::Unknown: break;
  }
  return {s, 0};
}

// Master side: the controlword that moves a drive in state `s` one step towards Operation
// enabled (`enable` true) or towards Switch on disabled (`enable` false). Fault: fault reset is
// an edge, so the master alternates 0x00 / 0x80 (`toggle` = cycle parity).
[[nodiscard]] constexpr std::uint16_t controlword_towards(State s, bool enable, bool toggle) noexcept {
  if (s == State::Fault) return toggle ? kCwFaultReset : kCwDisableVoltage;
  if (!enable) {
    if (s == State::OperationEnabled) return kCwDisableOperation;  // 5, then 10
    return kCwDisableVoltage;                                      // 7 / 10 / 12
  }
  switch (s) {
    case State::SwitchOnDisabled: return kCwShutdown;          // 2
    case State::ReadyToSwitchOn: return kCwSwitchOn;           // 3
    case State::SwitchedOn: return kCwEnableOperation;         // 4
    case State::OperationEnabled: return kCwEnableOperation;   // hold
    case State::QuickStopActive: return kCwDisableVoltage;     // 12, then up again
    default: return kCwDisableVoltage;
  }
}

// ---- Scaling: drive units <-> SI at the joint -------------------------------------------------
// Convention (documented once, here):
//  * Position 0x6064 / 0x607A and velocity 0x606C are in "user units". forcefree configures the
//    position factor 0x6093 = 1/1 so that one user unit = one encoder increment on the MOTOR
//    shaft (the drive reports counts). Joint angle q_rad = polarity * counts * 2 pi / (cpr * gear).
//  * Current 0x6078 is in per-mille of the motor rated current 0x6075.
//  * Torque 0x6071 / 0x6077 / 0x60B2 are in per-mille of the rated torque 0x6076. For a drive
//    rated in current (the torque loop is a current loop), rated torque at the JOINT is
//    Kt_joint * I_rated, so torque_permille = 1000 tau_Nm / (Kt_joint * I_rated).
//  * Temperature 0x2100: 0.1 degC.
//  * Polarity (+1/-1) flips position, velocity, current and torque. It is applied here only.
struct ScalingConfig {
  double encoder_counts_per_motor_rev = 0;  // counts per motor revolution (after quadrature)
  double gear_ratio = 0;                    // motor revs per joint rev (> 0)
  int polarity = 1;                         // +1 or -1
  double kt_joint_Nm_per_A = 0;             // joint-side torque constant (motor Kt * gear * efficiency)
  double rated_current_A = 0;               // 0x6075 / 1000
};

class Scaling {
 public:
  Scaling() = default;
  // Not RT: validates. Returns nullopt and `error` on nonsense values.
  static std::optional<Scaling> make(const ScalingConfig& c, std::string& error) {
    auto finite_pos = [](double v) { return std::isfinite(v) && v > 0; };
    if (!finite_pos(c.encoder_counts_per_motor_rev)) { error = "encoder counts per motor rev must be > 0"; return std::nullopt; }
    if (!finite_pos(c.gear_ratio)) { error = "gear ratio must be > 0"; return std::nullopt; }
    if (c.polarity != 1 && c.polarity != -1) { error = "polarity must be +1 or -1"; return std::nullopt; }
    if (!finite_pos(c.kt_joint_Nm_per_A)) { error = "joint-side Kt [Nm/A] must be > 0"; return std::nullopt; }
    if (!finite_pos(c.rated_current_A)) { error = "rated current [A] must be > 0"; return std::nullopt; }
    Scaling s;
    s.cfg_ = c;
    s.rad_per_count_ = 2.0 * std::numbers::pi / (c.encoder_counts_per_motor_rev * c.gear_ratio);
    s.pol_ = static_cast<double>(c.polarity);
    s.rated_torque_Nm_ = c.kt_joint_Nm_per_A * c.rated_current_A;
    return s;
  }
  [[nodiscard]] const ScalingConfig& config() const noexcept { return cfg_; }
  [[nodiscard]] double rated_joint_torque_Nm() const noexcept { return rated_torque_Nm_; }

  [[nodiscard]] double q_rad(std::int32_t pos_counts) const noexcept { return pol_ * pos_counts * rad_per_count_; }
  [[nodiscard]] std::int32_t pos_counts(double q_rad) const noexcept { return sat32(pol_ * q_rad / rad_per_count_); }
  [[nodiscard]] double dq_rad_s(std::int32_t vel_counts_s) const noexcept { return pol_ * vel_counts_s * rad_per_count_; }
  [[nodiscard]] std::int32_t vel_counts_s(double dq_rad_s) const noexcept { return sat32(pol_ * dq_rad_s / rad_per_count_); }
  [[nodiscard]] double i_A(std::int16_t current_permille) const noexcept { return pol_ * current_permille * cfg_.rated_current_A / 1000.0; }
  [[nodiscard]] std::int16_t current_permille(double i_A) const noexcept { return sat16(pol_ * 1000.0 * i_A / cfg_.rated_current_A); }
  [[nodiscard]] double tau_Nm(std::int16_t torque_permille) const noexcept { return pol_ * torque_permille * rated_torque_Nm_ / 1000.0; }
  [[nodiscard]] std::int16_t torque_permille(double tau_Nm) const noexcept { return sat16(pol_ * 1000.0 * tau_Nm / rated_torque_Nm_); }
  [[nodiscard]] static double temp_C(std::int16_t temp_decidegC) noexcept { return temp_decidegC / 10.0; }
  [[nodiscard]] static std::int16_t temp_decidegC(double temp_C) noexcept { return sat16(temp_C * 10.0); }

 private:
  // Round to nearest and saturate (NaN -> 0): the cycle must not hit UB on a bad command.
  static std::int32_t sat32(double v) noexcept {
    if (!(v == v)) return 0;
    constexpr double lo = std::numeric_limits<std::int32_t>::min(), hi = std::numeric_limits<std::int32_t>::max();
    return static_cast<std::int32_t>(std::lround(v < lo ? lo : (v > hi ? hi : v)));
  }
  static std::int16_t sat16(double v) noexcept {
    if (!(v == v)) return 0;
    constexpr double lo = std::numeric_limits<std::int16_t>::min(), hi = std::numeric_limits<std::int16_t>::max();
    return static_cast<std::int16_t>(std::lround(v < lo ? lo : (v > hi ? hi : v)));
  }
  ScalingConfig cfg_{};
  double rad_per_count_ = 0;
  double pol_ = 1;
  double rated_torque_Nm_ = 0;
};

}  // namespace ff::drivers::cia402
