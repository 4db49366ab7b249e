// What forcefreed does, at start-up only, with a drive it finds in Fault (issue 12: "after a
// restart the daemon starts disabled"). A master that died (SIGKILL, crash, power loss of
// the PC) leaves every drive to its own communication watchdog: the drives quick-stop and
// latch a communication fault (CiA 301 EMCY 0x81xx, e.g. ffsim's 0x8100; 0x8130 life guard
// / heartbeat; 0x8250 RPDO timeout). That fault says only that the previous master went
// away, so the new master clears it: a CiA 402 fault reset to Switch on disabled (torque
// stays off: never enabled), with a journal line naming the joint and the code. Any other
// code (over current, temperature, encoder, ...) or a code that cannot be read (SDO 0x603F)
// stays a fault the operator resets (`ffctl reset`) once they know why. Never in the cycle
// while running: a communication fault then is the cycle's own data_lost (fault_monitor.hpp).
#pragma once

#include <cstdint>
#include <string_view>

namespace ff::daemon {

enum class StartupFaultAction : std::uint8_t { reset_to_disabled, keep_fault };

// code: the drive's error code (CiA 402 object 0x603F, the EMCY code it latched);
// known: false when it could not be read.
constexpr StartupFaultAction startup_fault_action(std::uint16_t code, bool known) noexcept {
  if (!known) return StartupFaultAction::keep_fault;
  const bool communication = (code & 0xFF00u) == 0x8100u;  // 0x8100 .. 0x81FF, 0x8130 heartbeat among them
  const bool rpdo_timeout = code == 0x8250u;
  return communication || rpdo_timeout ? StartupFaultAction::reset_to_disabled : StartupFaultAction::keep_fault;
}

constexpr std::string_view startup_fault_action_name(StartupFaultAction a) noexcept {
  return a == StartupFaultAction::reset_to_disabled ? "fault reset to switch on disabled (previous master gone)"
                                                    : "kept: reset it once the cause is known (ffctl reset)";
}

}  // namespace ff::daemon
