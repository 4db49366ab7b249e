// One emulated CiA 402 drive of ffsim: the CANopen device side (NMT, heartbeat producer,
// expedited SDO server over an object dictionary, RPDO/TPDO per the mapping the master writes,
// EMCY) and the CiA 402 power state machine (cia402::drive_step, the very function the master
// expects drives to follow). It knows no dynamics: per SYNC it takes the arm's measurement of
// its joint and gives back a command (brake, current); drivers/ffsim/emulator.hpp joins it
// with model::PlantSim. Written once, from the shared protocol code: canopen pack/unpack,
// tpdo_due, cia402::Scaling.
//
// Behaviour (documented here, tested in tests/ffsim):
//   NMT       boot() sends the boot-up heartbeat (0x700+id, 0x00) and enters pre-operational.
//             Start / stop / enter pre-op as CiA 301; reset node restores every object to its
//             default (factory PDO mapping = default_pdos(CST), mode 0, state Switch on
//             disabled), reset communication restores 0x1000..0x1FFF; both send a boot-up.
//             PDOs only in operational; SDO in pre-operational and operational; in stopped only
//             NMT (and the heartbeat) are served.
//   SYNC      (in pre-op and operational) 1. synchronous RPDO values received since the
//             previous SYNC take effect (CiA 301 §7.4.8: a target sent in cycle k acts from
//             SYNC k+1), 2. one step of the power state machine with the controlword in force
//             (Fault reaction active -> Fault within the same SYNC: the fault reaction is the
//             brake), 3. the command for the next period, 4. the due TPDOs with the
//             measurement taken at this SYNC. TPDO transmission types 1..240 use tpdo_due with
//             the SYNC counter (an internal count without one), 0 = at SYNC when a mapped value
//             changed, 254/255 = on change and at the event timer (0x1800+n sub 5).
//             Asynchronous RPDOs (254/255) act on reception.
//   Command   brakes engaged unless Operation enabled. CST: (target torque 0x6071 + torque
//             offset 0x60B2) per-mille of the rated torque = per-mille of the rated current
//             (rated torque = Kt_joint x I_rated), so I = Scaling::i_A(per-mille). CSP: a PD
//             position loop in the drive, tau = Kp (q_target - q) - Kd dq + offset with
//             Kp = 10 x rated torque per rad and Kd = 0.2 x rated torque per rad/s (simple,
//             soft: tracking, not stiffness, is what tests of CSP need), I = tau / Kt_joint.
//             Quick stop active: brakes engaged; the stop is done at once, so option code
//             0x605A 0..4 (default 2) goes on to Switch on disabled at the next SYNC, 5..8 stay.
//   Actuals   0x6064/0x606C from the encoder-quantised position and the velocity (user units
//             through the position factor 0x6093), 0x6078 current and 0x6077 torque per-mille
//             from the measured current (the drive knows only its nominal Kt: torque actual =
//             Kt_nominal I_measured, the same per-mille), temperature in 0.1 degC.
//   Watchdog  wall clock, separate from lockstep: in Operation enabled, no SYNC or no RPDO
//             for watchdog_timeout -> fault (quick stop by brake -> Fault), EMCY 0x8100
//             (communication; vendor byte 0 = 1 SYNC timeout, 2 RPDO timeout), error register
//             0x11. Injected faults (ctl emcy) send the given code. A fault reset (0x80 edge)
//             clears the fault and sends EMCY 0x0000 (error reset).
//   Lockstep  (counted, not enforced: the emulator reports it) each SYNC, a drive in Operation
//             enabled whose synchronous RPDOs have been received at least once since NMT start
//             checks that every valid synchronous RPDO arrived exactly once since the previous
//             SYNC: none = the master's set-point of that cycle is missing (the old one stays),
//             more than one = a set-point was overwritten before it acted (sync_check()).
//   SDO       expedited only; unknown index 0x06020000, unknown sub-index 0x06090011, write
//             to read-only 0x06010002, size mismatch 0x06070012/0x06070013, bad value
//             0x06090030, mapping change while the PDO is valid or sub 0 != 0: 0x08000022,
//             object not mappable or wrong bit length 0x06040041, mapping longer than 64 bits
//             0x06040042, segmented/block requests 0x05040001.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>

#include "drivers/can_bus.hpp"
#include "drivers/canopen.hpp"
#include "drivers/cia402.hpp"
#include "drivers/pdo_config.hpp"

namespace ff::ffsim {

using Clock = drivers::Clock;

class FrameSink {
 public:
  virtual ~FrameSink() = default;
  virtual void send(const can_frame& f) noexcept = 0;
};

struct DriveSpec {
  std::string name;
  std::uint8_t node_id = 1;
  drivers::cia402::ScalingConfig scaling{};
  double heartbeat_period_ms = 100;                 // 0x1017 default; 0 = none
  std::chrono::milliseconds watchdog_timeout{10};   // 0 = off
  std::uint16_t temperature_index = drivers::cia402::obj::kDriveTemperature;
};

struct DriveMeasurement {
  double q_rad = 0, dq_rad_s = 0, current_A = 0, temp_C = 25;
};
// What on_sync() saw of the synchronous RPDOs of the period that just ended.
struct SyncCheck {
  bool counted = false;         // Operation enabled after this SYNC and armed (see Lockstep)
  std::uint8_t missing = 0;     // bit n: valid synchronous RPDO n+1 not received since the last SYNC
  std::uint8_t overwritten = 0; // bit n: received more than once
};

struct DriveCommand {
  bool brake = true;
  double current_A = 0;
};

class EmulatedDrive {
 public:
  static std::optional<EmulatedDrive> make(const DriveSpec& spec, std::string& error);

  void boot(FrameSink& tx, Clock::time_point now);
  // Any frame of the bus except SYNC (NMT, SDO requests, RPDOs; others are ignored).
  void on_frame(const can_frame& f, FrameSink& tx, Clock::time_point now);
  void on_sync(std::uint8_t counter, bool has_counter, const DriveMeasurement& m, FrameSink& tx, Clock::time_point now);
  // Heartbeat, watchdog, event-timer TPDOs. Call at least every millisecond.
  void tick(const DriveMeasurement& m, FrameSink& tx, Clock::time_point now);

  [[nodiscard]] DriveCommand command() const noexcept { return cmd_; }
  // The lockstep check of the last on_sync().
  [[nodiscard]] SyncCheck sync_check() const noexcept { return sync_check_; }

  // Control interface (ffsim ctl).
  void set_silent(bool on, Clock::time_point now) noexcept;
  void set_sdo_mute(bool on) noexcept { sdo_mute_ = on; }
  void inject_emcy(std::uint16_t code, FrameSink& tx);

  [[nodiscard]] const DriveSpec& spec() const noexcept { return spec_; }
  [[nodiscard]] drivers::cia402::State state() const noexcept { return state_; }
  [[nodiscard]] drivers::canopen::NmtState nmt() const noexcept { return nmt_; }
  [[nodiscard]] std::uint16_t statusword() const noexcept;
  [[nodiscard]] bool silent() const noexcept { return silent_; }
  [[nodiscard]] bool sdo_mute() const noexcept { return sdo_mute_; }
  [[nodiscard]] std::int8_t mode() const noexcept { return mode_; }
  [[nodiscard]] std::uint16_t last_emcy() const noexcept { return last_emcy_; }
  [[nodiscard]] std::uint64_t watchdog_trips() const noexcept { return watchdog_trips_; }
  [[nodiscard]] const drivers::cia402::Scaling& scaling() const noexcept { return scaling_; }

  struct Pdo {
    std::uint32_t cob_id = drivers::canopen::kCobIdInvalid;
    std::uint8_t trans_type = 1;
    std::uint8_t sync_start = 0;
    std::uint16_t inhibit_100us = 0;
    std::uint16_t event_timer_ms = 0;
    std::array<std::uint32_t, drivers::canopen::kMaxMapped> entry{};  // as written
    drivers::canopen::PdoMapping mapping{};  // count = sub 0
    // TPDO runtime
    std::uint32_t sync_count = 0;
    bool have_last = false;
    can_frame last{};
    Clock::time_point last_sent{};
    [[nodiscard]] bool valid() const noexcept { return (cob_id & drivers::canopen::kCobIdInvalid) == 0U; }
  };
  [[nodiscard]] const Pdo& rpdo(unsigned n) const noexcept { return rpdo_[n]; }
  [[nodiscard]] const Pdo& tpdo(unsigned n) const noexcept { return tpdo_[n]; }

 private:
  struct ObjInfo {
    std::uint8_t size = 0;  // bytes
    bool is_signed = false;
    bool writable = false;
    bool readable = true;
  };
  struct Staged {
    std::uint8_t set = 0;  // bits: 1 cw, 2 torque, 4 pos, 8 offset, 16 mode
    std::uint16_t cw = 0;
    std::int16_t torque = 0, offset = 0;
    std::int32_t pos = 0;
    std::int8_t mode = 0;
  };
  EmulatedDrive() = default;
  void reset_application();
  void reset_communication();
  std::uint32_t object_info(std::uint16_t index, std::uint8_t sub, ObjInfo& info) const noexcept;
  [[nodiscard]] std::int64_t read_object(std::uint16_t index, std::uint8_t sub) const noexcept;
  std::uint32_t write_object(std::uint16_t index, std::uint8_t sub, std::uint32_t raw, std::uint8_t size, FrameSink& tx,
                             Clock::time_point now);
  std::uint32_t write_pdo_object(bool rx, unsigned n, bool map, std::uint8_t sub, std::uint32_t v);
  [[nodiscard]] bool mappable(bool rx, const drivers::canopen::MappedObject& o) const noexcept;
  void sdo(const can_frame& f, FrameSink& tx, Clock::time_point now);
  void rpdo(unsigned n, const can_frame& f, FrameSink& tx, Clock::time_point now);
  void apply(const Staged& s, FrameSink& tx, Clock::time_point now);
  void step_state(FrameSink& tx, bool at_sync);
  void update_command() noexcept;
  void send_tpdos(bool at_sync, std::uint8_t counter, bool has_counter, FrameSink& tx, Clock::time_point now);
  can_frame tpdo_frame(unsigned n) const noexcept;
  void emcy(std::uint16_t code, std::uint8_t reg_bits, std::uint8_t vendor0, FrameSink& tx);
  void send(FrameSink& tx, const can_frame& f) const {
    if (!silent_) tx.send(f);
  }
  [[nodiscard]] std::int32_t to_user(std::int32_t counts) const noexcept;
  [[nodiscard]] std::int32_t from_user(std::int32_t user) const noexcept;

  DriveSpec spec_;
  drivers::cia402::Scaling scaling_;
  drivers::canopen::NmtState nmt_ = drivers::canopen::NmtState::PreOperational;
  drivers::cia402::State state_ = drivers::cia402::State::NotReadyToSwitchOn;
  std::uint16_t heartbeat_ms_ = 0;
  std::array<Pdo, 4> rpdo_{}, tpdo_{};
  Staged staged_{};
  std::uint16_t cw_ = 0, cw_prev_ = 0;
  std::int16_t target_torque_ = 0, torque_offset_ = 0, quick_stop_option_ = 2;
  std::int32_t target_pos_ = 0;
  std::int8_t mode_ = 0;
  std::uint32_t pos_num_ = 1, pos_div_ = 1;
  std::uint8_t error_register_ = 0;
  bool fault_pending_ = false;  // a fault occurred, the state machine takes transition 13
  std::uint16_t last_emcy_ = 0;
  std::uint64_t watchdog_trips_ = 0;
  bool silent_ = false, sdo_mute_ = false, bad_rpdo_reported_ = false;
  DriveMeasurement meas_{};
  DriveCommand cmd_{};
  std::array<std::uint16_t, 4> rx_since_sync_{};  // synchronous RPDOs received since the last SYNC
  bool rpdo_armed_ = false;                       // a synchronous RPDO arrived since NMT start
  SyncCheck sync_check_{};
  Clock::time_point last_sync_{}, last_rpdo_{}, next_heartbeat_{};
};

}  // namespace ff::ffsim
