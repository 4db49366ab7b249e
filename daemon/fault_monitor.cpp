#include "daemon/fault_monitor.hpp"

#include <cmath>

namespace ff::daemon {

void FaultMonitor::note_drive_event(const DriveEvent& d, bool torque_is_on) noexcept {
  if (d.kind != DriveEventKind::emcy || d.code == 0x0000 || cycle_emcy_.kind != DriveEventKind::none) return;
  cycle_emcy_ = d;
  emcy_trip_ = torque_is_on;
}

bool FaultMonitor::evaluate(const FaultInputs& in) noexcept {
  std::uint32_t causes = 0;
  joint_ = -1;
  const bool on = torque_on(in.mode);
  if (!on) enabled_seen_ = 0;  // the next enable request starts afresh
  const bool enable_late = in.enable_started_ns != 0 && in.now_ns - in.enable_started_ns > lim_.enable_timeout_ns;
  for (int j = 0; j < model_->joints(); ++j) {
    const std::uint32_t before = causes;
    const JointActual& a = (*in.act)[static_cast<std::size_t>(j)];
    const model::JointModel& jm = model_->joint(j);
    const JointMask bit = joint_bit(j);
    if (a.fault) causes |= kFaultDrive;
    if (on) {
      if (a.enabled) enabled_seen_ |= bit;
      else if ((enabled_seen_ & bit) != 0 || enable_late) causes |= kFaultDrive;  // left, or never reached, Operation enabled
    }
    if (a.missed >= lim_.max_missed_cycles) causes |= kFaultDataLost;
    if (!std::isfinite(a.q_rad) || !std::isfinite(a.dq_rad_s) || !std::isfinite(a.current_A)) causes |= kFaultNonFinite;
    if (in.tau_cmd_Nm && !std::isfinite((*in.tau_cmd_Nm)[j])) causes |= kFaultNonFinite;
    const double m = lim_.hard_limit_margin_rad;
    if ((in.recovery & bit) != 0 && in.recovery_bound_rad) {
      // Recovery: the joint may rest outside its range; only motion further out than its
      // bound (plus the margin) is a hard-limit fault.
      const double b = (*in.recovery_bound_rad)[static_cast<std::size_t>(j)];
      if (b > jm.pos_max_rad ? a.q_rad > b + m : a.q_rad < b - m) causes |= kFaultHardLimit;
    } else if (a.q_rad < jm.pos_min_rad - m || a.q_rad > jm.pos_max_rad + m) {
      causes |= kFaultHardLimit;
    }
    if (std::abs(a.dq_rad_s) > lim_.overspeed_ratio * jm.speed_max_rad_s) causes |= kFaultSpeed;
    if (causes != before && joint_ < 0) joint_ = j;
  }
  if (in.missed_deadlines > lim_.overrun_budget) causes |= kFaultOverrun;
  if (in.estop) causes |= kFaultEstop;
  if (in.bus_error) causes |= kFaultBus;
  if (in.buses_down != 0) causes |= kFaultBusDown;
  present_reason_ = in.buses_down != 0 ? in.bus_down_reason : std::string_view{};
  if (emcy_trip_) {
    causes |= kFaultDrive;  // for this cycle: reset needs only the drive's own fault gone
    if (joint_ < 0) joint_ = cycle_emcy_.joint;
  }
  present_ = causes;
  if (present_ != 0 && in.mode != Mode::fault) {
    latched_ = present_;
    fault_emcy_ = cycle_emcy_;
    return true;
  }
  if (in.mode == Mode::fault && fault_emcy_.kind == DriveEventKind::none) fault_emcy_ = cycle_emcy_;  // a late EMCY explains it
  return false;
}

}  // namespace ff::daemon
