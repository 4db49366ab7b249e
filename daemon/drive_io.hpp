// The seam between the cycle and the drives: the CiA 402 master over a CAN bus (ffsim or
// real drives: the cycle cannot tell them apart), or an in-process plant in unit tests.
// read() and write() are RT: noexcept, no allocation, blocking only in bus I/O until the
// deadline. SI units.
#pragma once

#include "daemon/control_api.hpp"

#include <array>
#include <cstdint>
#include <string_view>

namespace ff::daemon {

struct JointActual {
  double q_rad = 0.0, dq_rad_s = 0.0, current_A = 0.0, temp_C = 0.0;
  bool fresh = false;        // this cycle's data arrived in time
  bool temp_valid = false;
  bool enabled = false;      // drive in Operation enabled
  bool fault = false;        // drive in Fault / Fault reaction active
  std::uint8_t state = 0;    // drivers::cia402::State
  std::uint32_t missed = 0;  // consecutive cycles without fresh data
};

// fault_reset: clear drive faults (CiA 402 fault reset) and leave the drives disabled.
enum class PowerRequest : std::uint8_t { disable, enable, quick_stop, fault_reset };

struct DriveIoStatus {
  bool bus_error = false;
  // Bit b: bus b's link is down (drivers::Master::buses_down()); down_reason names the first
  // one, e.g. "bus_down: vcan0 is down" (storage of the DriveIo, valid while it lives).
  std::uint32_t buses_down = 0;
  std::string_view down_reason;
};

class DriveIo {
 public:
  virtual ~DriveIo() = default;
  virtual int joints() const noexcept = 0;
  virtual DriveIoStatus read(std::array<JointActual, kJ>& out, std::int64_t deadline_ns) noexcept = 0;
  // Torque targets [Nm, q coordinates] and what the drives' power state machines should do.
  virtual DriveIoStatus write(const std::array<double, kJ>& tau_Nm, PowerRequest power) noexcept = 0;
  // RT. The next thing a drive reported (EMCY, NMT, ...) since the last call; false: none.
  // Called by the cycle after read(), and by nobody else while the cycle runs.
  virtual bool pop_event(DriveEvent& out) noexcept {
    (void)out;
    return false;
  }
};

}  // namespace ff::daemon
