// DriveIo over the CANopen / CiA 402 master (drivers/master.hpp): what forcefreed's cycle
// talks to when the drives are real (or ffsim: the master cannot tell them apart).
//
//   read()   Master::collect() until the deadline -> JointActual in SI (q, dq, current A,
//            temperature degC), fresh (this SYNC's data arrived in time), missed (consecutive
//            missed cycles: the drive layer's one rule, drivers::counts_as_missed: late data
//            counts as missed, so a drive that is always late faults data_lost like a silent
//            one), enabled, fault, state.
//            temp_valid: the temperature TPDO arrived within the last
//            MasterDriveIoOptions::temp_valid_cycles cycles (default 100: the default mapping
//            sends it every 40th SYNC); the count saturates (CyclesSince), so it never wraps
//            back to "valid".
//            The status: bus_error (this collect() hit a bus error), and buses_down (the
//            master's link state from this and the last cycle's bus I/O) with down_reason
//            naming the first interface that is down.
//   write()  Master::set_power(request) + send_targets() with the joint torques.
//   pop_event()  the master's event ring: EMCY, heartbeat NMT states, state changes into
//            Fault / Fault reaction active, with the code's name and text from the drivers'
//            tables (canopen::kEmcyCodes, kHeartbeatStates, cia402::kStates). Other state
//            changes and the master's communication lost / restored are skipped (status and
//            the cycle's data_lost fault report those; see to_drive_event). The cycle is the
//            ring's one consumer: nobody else may pop it while cycling.
// All three are RT (noexcept, no allocation). bring_up()/shut_down() are not RT and run before and
// after the cycle: NMT + SDO configuration + NMT start, drives left in Switch on disabled
// (Master::startup(error, false)); torque is enabled only by write() with PowerRequest::enable.
//
// make_master_drive_io(description, bus, error): one DriveConfig per joint from the robot
// description's drive block (node_id, encoder_counts_per_rev, gear_ratio, polarity,
// kt_joint_Nm_per_A, rated_current_A), mode CST, default PDO mapping.
// Bus assignment (no per-joint bus key in the description): with B interfaces
// ("socketcan:can0,can1,can2" or "sim:a,b,c") and J joints, the joints are split in joint
// order into consecutive groups of ceil(J / B): 6 joints on 3 buses = J1,J2 | J3,J4 | J5,J6
// (the 1 Mbit/s budget allows two drives per bus at 1 kHz). Node ids must be unique per bus.
// Budget: socketcan buses are checked at 1 Mbit/s (MasterDriveIoOptions::bitrate_bps);
// sim buses without a bit-rate model are not budgeted.
#pragma once

#include "daemon/drive_io.hpp"
#include "daemon/startup_faults.hpp"
#include "drivers/master.hpp"
#include "model/robot_description.hpp"

#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace ff::daemon {

// Cycles since something last happened, saturating at kNever: it never wraps back to
// "recent" (a drive that never sent a temperature stays without one, however long it runs).
struct CyclesSince {
  static constexpr std::uint32_t kNever = UINT32_MAX;
  std::uint32_t n = kNever;
  constexpr void tick(bool happened) noexcept { n = happened ? 0 : (n == kNever ? kNever : n + 1); }
  constexpr bool within(std::uint32_t cycles) const noexcept { return n <= cycles; }
};

// A drive found in Fault at start-up and what was done with it (daemon/startup_faults.hpp).
struct StartupFault {
  int joint = -1;  // 0-based
  std::uint8_t node = 0;
  std::uint16_t code = 0;  // object 0x603F (error code)
  bool known = false;      // the SDO read of 0x603F answered
  StartupFaultAction action = StartupFaultAction::keep_fault;
  bool cleared = false;    // reset_to_disabled: the drive reached Switch on disabled
};

struct MasterDriveIoOptions {
  drivers::MasterConfig master{};
  std::uint32_t bitrate_bps = 1'000'000;  // socketcan budget; sim: 0 unless sim_bitrate_bps
  std::uint32_t sim_bitrate_bps = 0;      // sim bus bit-rate model (0: frames arrive at once)
  std::uint32_t temp_valid_cycles = 100;
};

class MasterDriveIo : public DriveIo {
 public:
  // Not RT. The master must have been configured for exactly `joints` drives, in joint order.
  explicit MasterDriveIo(std::unique_ptr<drivers::Master> master, std::uint32_t temp_valid_cycles = 100);

  int joints() const noexcept override { return n_; }
  DriveIoStatus read(std::array<JointActual, kJ>& out, std::int64_t deadline_ns) noexcept override;
  DriveIoStatus write(const std::array<double, kJ>& tau_Nm, PowerRequest power) noexcept override;
  bool pop_event(DriveEvent& out) noexcept override;

  // Not RT: configure and start the drives, left disabled (Switch on disabled, or Fault).
  bool bring_up(std::string& error) { return master_->startup(error, false); }
  // Not RT, after bring_up() and before the cycle starts (never while it runs): every drive
  // in Fault, its error code (SDO 0x603F) and startup_fault_action(); the ones to reset get
  // the CiA 402 fault reset (Power::fault_reset: to Switch on disabled, never further) for
  // at most `timeout`, the others stay in Fault. The power request is `disable` afterwards.
  std::vector<StartupFault> clear_startup_faults(std::chrono::milliseconds timeout = std::chrono::milliseconds(1000));
  // Not RT: walk the drives to Switch on disabled, NMT pre-operational.
  bool shut_down(std::string& error) { return master_->shutdown(error); }

  drivers::Master& master() noexcept { return *master_; }
  const drivers::Actuals& actuals() const noexcept { return actuals_; }
  drivers::CycleResult last_result() const noexcept { return last_; }

 private:
  std::unique_ptr<drivers::Master> master_;
  int n_;
  std::uint32_t temp_valid_cycles_;
  drivers::Actuals actuals_{};
  drivers::Targets targets_{};
  std::array<CyclesSince, kJ> since_temp_{};
  drivers::CycleResult last_ = drivers::CycleResult::Ok;
  std::vector<std::string> down_text_;  // per bus: "bus_down: IFACE is down" (DriveIoStatus)
};

// A master event as the cycle sees it (name/text from the drivers' tables); kind none for
// the events pop_event() skips. RT.
DriveEvent to_drive_event(const drivers::MasterEvent& e) noexcept;

// The DriveConfig of every joint and the bus index rule above; false + error on a joint the
// drive block cannot describe. Not RT.
bool drive_configs_from_description(const model::RobotDescription& robot, std::size_t bus_count,
                                    std::vector<drivers::DriveConfig>& out, std::string& error);

// Opens the buses ("socketcan:IFACE[,IFACE...]" or "sim:NAME[,NAME...]") and configures the
// master. nullptr + error on failure. Not RT.
std::unique_ptr<MasterDriveIo> make_master_drive_io(const model::RobotDescription& robot, std::string_view bus_name,
                                                    std::string& error);
std::unique_ptr<MasterDriveIo> make_master_drive_io(const model::RobotDescription& robot, std::string_view bus_name,
                                                    const MasterDriveIoOptions& options, std::string& error);

}  // namespace ff::daemon
