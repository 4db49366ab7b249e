// Every fault decision of the control cycle in one place (daemon/modes.hpp FaultCause):
// the causes present this cycle, the causes that latched the fault, the joint to blame and
// the EMCY that explains it. The cycle calls evaluate() once a cycle AFTER its control law
// and torque clamp, so a non-finite command is a cause like any other and latches the fault
// in the same cycle (it is never merely zeroed). RT: noexcept, no allocation.
//
// Causes, per joint j (first joint with a cause is blamed):
//   drive       the drive reports Fault / Fault reaction active; or, with torque on (hold,
//               teach, playback, identify), a drive that reached Operation enabled and left it
//               (drive-side quick stop, disable), or one that did not reach it within
//               enable_timeout of the enable request; or an EMCY with an error while torque is
//               on (for that cycle only: reset then waits only for the drive's own fault).
//   data_lost   act.missed >= max_missed_cycles (the drive layer's one rule for "missed":
//               a cycle without in-time data, late or missing; drivers/master.hpp).
//   non_finite  NaN/inf in a measurement (q, dq, current) or in the torque command.
//   hard_limit  q beyond the soft limits by more than hard_limit_margin_rad; for a joint in
//               recovery (daemon/modes.hpp "Recovery"), beyond its recovery bound by more than
//               the margin (it may rest outside its range and move back in).
//   speed       |dq| > overspeed_ratio * the joint's maximum speed.
//   overrun     more than overrun_budget deadlines missed in one go.
//   estop       the operator's estop (until reset).
//   bus         the bus reported an error.
//   bus_down    a bus's link is down (DriveIoStatus::buses_down): present while it stays
//               down, so reset is refused until it is up; present_reason() names it.
#pragma once

#include "daemon/drive_io.hpp"
#include "model/robot_model.hpp"

#include <array>
#include <cstdint>
#include <string_view>

namespace ff::daemon {

struct FaultLimits {
  std::uint32_t max_missed_cycles = 3;
  double hard_limit_margin_rad = 0.05;
  double overspeed_ratio = 1.2;
  std::int64_t overrun_budget = 5;
  std::int64_t enable_timeout_ns = 3'000'000'000;
};

struct FaultInputs {
  Mode mode = Mode::disabled;
  std::int64_t now_ns = 0;
  std::int64_t enable_started_ns = 0;  // when the enable request began (0: none)
  const std::array<JointActual, kJ>* act = nullptr;
  const model::VecJ* tau_cmd_Nm = nullptr;  // the law's command after the clamp
  std::int64_t missed_deadlines = 0;
  bool bus_error = false;
  std::uint32_t buses_down = 0;       // bit per bus whose link is down
  std::string_view bus_down_reason;   // e.g. "bus_down: vcan0 is down" (the DriveIo's storage)
  bool estop = false;
  JointMask recovery = 0;                                 // joints in recovery
  const std::array<double, kJ>* recovery_bound_rad = nullptr;  // their bound (see modes.hpp)
};

class FaultMonitor {
 public:
  FaultMonitor(const model::Model& model, const FaultLimits& limits) noexcept : model_(&model), lim_(limits) {}
  // RT: after a reload swapped the cycle's model (same joints and limits: daemon/reload.hpp).
  void set_model(const model::Model& model) noexcept { model_ = &model; }

  // Before the cycle's drive events: forgets last cycle's EMCY.
  void begin_cycle() noexcept {
    cycle_emcy_ = DriveEvent{};
    emcy_trip_ = false;
  }
  // Every drive event of the cycle; the first EMCY with an error counts (torque_on: it trips).
  void note_drive_event(const DriveEvent& d, bool torque_on) noexcept;
  // After the law and clamp. Returns true when this cycle enters fault (the caller switches to
  // fault and commands zero torque this very cycle); present() has this cycle's causes.
  bool evaluate(const FaultInputs& in) noexcept;
  // reset: the estop is no longer a present cause (the operator's acknowledgement).
  void acknowledge_estop() noexcept { present_ &= ~static_cast<std::uint32_t>(kFaultEstop); }
  // Leaving fault by reset: the latched causes and their EMCY are forgotten.
  void clear_latched() noexcept {
    latched_ = 0;
    fault_emcy_ = DriveEvent{};
  }

  std::uint32_t present() const noexcept { return present_; }
  // What is still present, in words, where a cause's name alone does not say it (the bus
  // that is down); empty otherwise. The reason a reset is refused with.
  std::string_view present_reason() const noexcept { return present_reason_; }
  std::uint32_t latched() const noexcept { return latched_; }
  int blamed_joint() const noexcept { return joint_; }
  const DriveEvent& fault_emcy() const noexcept { return fault_emcy_; }
  bool has_emcy() const noexcept { return fault_emcy_.kind != DriveEventKind::none; }
  // Joints that reached Operation enabled since the last enable request (for tests/status).
  JointMask enabled_seen() const noexcept { return enabled_seen_; }

 private:
  const model::Model* model_;
  FaultLimits lim_;
  std::uint32_t present_ = 0, latched_ = 0;
  std::string_view present_reason_;
  int joint_ = -1;
  DriveEvent cycle_emcy_{};  // the first EMCY with an error this cycle (kind none: none)
  bool emcy_trip_ = false;   // ... and it came while torque was on
  DriveEvent fault_emcy_{};  // the first EMCY with an error since entering fault
  JointMask enabled_seen_ = 0;
};

constexpr bool torque_on(Mode m) noexcept { return m != Mode::disabled && m != Mode::fault; }

}  // namespace ff::daemon
