#pragma once
// CANopen / CiA 402 cyclic master over one or more CAN buses (EtherCAT-style: process image
// in, process image out, once per period).
//
// Threads (see docs/design.md "Shape"):
//   configure(), startup(), shutdown(), sdo_*()  -- non-RT, may fail with a rich error, may
//                                                  allocate; never concurrently with cycle().
//   cycle() / collect() / send_targets()         -- RT thread only: noexcept, no allocation,
//                                                  no locks; blocks only in bus I/O until the
//                                                  caller's deadline. Returns a CycleResult.
//   set_power(), power_state()                   -- RT-safe (noexcept, atomics/plain reads).
//
// Power control (the daemon's way, startup(error, false)): the drives come up configured,
// NMT operational and cycling, in Switch on disabled; torque is never enabled by the master
// on its own. set_power() says what the drives' CiA 402 state machines should do from the next
// send_targets() on:
//   enable      an enable REQUEST starts at the transition to `enable` (from disable/quick stop,
//               or the first request after startup): every drive is walked one transition per
//               cycle towards Operation enabled (controlword_towards; a drive in Fault gets the
//               fault-reset edge 0x00/0x80). A drive that has reached Operation enabled and
//               then leaves it (fault, drive-side quick stop) is NOT re-enabled while the request
//               stays: it gets disable voltage until the next request (disable, then enable).
//   disable     walk to Switch on disabled (disable operation, then disable voltage); a drive
//               in Fault gets disable voltage, never a fault reset.
//   quick_stop  controlword quick stop (0x0002) to every drive (no fault reset either).
// Targets (torque, torque offset) are forced to zero and target position to the actual one
// unless the drive reports Operation enabled AND its power request is `enable`.
// startup(error) / startup(error, true) keeps the older all-in-one behaviour: the drives are
// walked to Operation enabled inside startup() and the power request is `enable` afterwards.
//   pop_event()                                  -- ONE consumer thread (SPSC ring, wait-free:
//                                                  RT-safe; forcefreed's cycle drains it).
//   health(), actual state accessors, counters() -- the RT thread, or anyone once cycling stops.
//
// Per cycle (cycle() = collect() then send_targets()):
//   1. drain frames that arrived after the previous deadline (TPDOs there are "late"),
//   2. SYNC (with counter 1..sync_overflow) on every bus,
//   3. collect every due TPDO of every drive until all are in or the deadline passes,
//   4. convert to SI (Scaling), freshness + health per drive, EMCY/heartbeat/state events,
//   5. send each drive's RPDOs. Synchronous RPDOs act at the NEXT SYNC (CiA 301 §7.4.8), so
//      a target passed to cycle k acts from SYNC k+1: one cycle of delay. A caller that wants
//      its law between reading and writing calls collect(), computes, then send_targets().
// MasterConfig::sync_last (the EtherCAT-style schedule) moves the SYNC to the end:
//   collect()       drains the frames that arrived since the last SYNC: the TPDOs that SYNC
//                   triggered are this cycle's data (Fresh); no SYNC, no wait (deadline unused),
//   send_targets()  the RPDOs, then the SYNC, at which the drives act on them and sample.
//   The inputs are one period old at the wake-up (sampled at the previous SYNC) and the
//   targets act at once: the same one period from sample to action as above, but the cycle
//   never blocks on the bus, so a late wake-up costs only its lateness, not the TPDO wait.
//   A TPDO that arrives after the next wake-up counts for the following cycle.
#include <array>
#include <atomic>
#include <bitset>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "drivers/can_bus.hpp"
#include "drivers/cia402.hpp"
#include "drivers/pdo_config.hpp"
#include "rt/spsc_ring.hpp"

namespace ff::drivers {

inline constexpr std::size_t kMaxDrives = 16;
inline constexpr std::size_t kMaxBuses = 8;

struct DriveConfig {
  std::string name;            // for messages, e.g. "J1"
  std::uint8_t node_id = 0;    // 1..127, unique per bus
  std::uint8_t bus_index = 0;  // index into the master's buses
  cia402::ScalingConfig scaling{};
  cia402::Mode mode = cia402::Mode::CyclicSyncTorque;
  DrivePdos pdos = default_pdos(cia402::Mode::CyclicSyncTorque);
  std::uint16_t temperature_index = cia402::obj::kDriveTemperature;  // vendor object, 0.1 degC
};

// forcefree's rule for drives on several buses when the configuration names no bus per drive
// (the robot description has none): the J drives are split in order into consecutive groups
// of ceil(J / B), one group per bus: 6 drives on 3 buses = 1,2 | 3,4 | 5,6. The master's users
// (daemon/master_drive_io) and ffsim use this one function, so they agree.
[[nodiscard]] constexpr std::size_t joint_bus_index(std::size_t joint, std::size_t joints, std::size_t buses) noexcept {
  if (buses == 0 || joints == 0) return 0;
  const std::size_t per_bus = (joints + buses - 1) / buses;
  return joint / per_bus;
}

struct BusConfig {
  std::uint32_t bitrate_bps = 1'000'000;  // for the budget; 0 = unbudgeted (sim without bit rate)
};

struct MasterConfig {
  std::chrono::microseconds period{1000};
  std::uint8_t sync_overflow = kDefaultSyncOverflow;  // SYNC counter 1..N; multiple of trans. types
  double max_bus_load = 0.70;                         // refuse configurations above this
  bool stagger_sync_starts = true;                    // reassign TPDO sync starts per bus
  std::uint32_t stop_after_missed = 3;                // consecutive non-fresh cycles -> CommLost
  bool sync_last = false;                             // SYNC after the RPDOs (header comment)
  // Velocity when 0x606C is not fresh this cycle: position difference over the elapsed cycles,
  // first-order low pass  v += a (dq_diff - v),  a = 1 - exp(-2 pi fc T)  (T = period). When the
  // drive's 0x606C arrives, v is reset to it.
  double velocity_cutoff_Hz = 100.0;
  bool configure_pdos = true;       // write the PDO configuration by SDO in startup()
  bool set_position_factor = true;  // write 0x6093 = 1/1 (user unit = encoder increment)
  // Read 0x6075 (motor rated current, mA) and refuse to start when it differs from the
  // scaling's rated_current_A by more than 1 %: current/torque per-mille would be misread.
  bool verify_rated_current = true;
  std::chrono::milliseconds sdo_timeout{100};
  std::chrono::milliseconds state_timeout{2000};  // startup/shutdown state machine
};

enum class Freshness : std::uint8_t {
  Fresh,    // TPDO1 of this SYNC arrived before the deadline
  Late,     // this SYNC's TPDO1 missed the deadline but the previous one arrived late (1 cycle old)
  Missing,  // no TPDO1 since the previous cycle: values are older (see age_cycles)
};
// forcefree's one rule for "missed data", used by the master (DriveHealth::consecutive_missed,
// CommLost after stop_after_missed) and by forcefreed's data_lost fault (daemon/
// master_drive_io: JointActual::missed = DriveActual::age_cycles): a cycle whose TPDO1 did
// not arrive before the deadline. Late data is missed too: a drive that is always late is
// lost, not healthy.
[[nodiscard]] constexpr bool counts_as_missed(Freshness f) noexcept { return f != Freshness::Fresh; }

struct DriveActual {
  double q_rad = 0;
  double dq_rad_s = 0;
  double i_A = 0;
  double tau_Nm = 0;    // 0x6077 at the joint
  double temp_C = 0;
  std::uint16_t statusword = 0;
  cia402::State state = cia402::State::Unknown;
  Freshness freshness = Freshness::Missing;
  bool dq_from_drive = false;  // dq_rad_s is 0x606C of this cycle (else the filtered estimate)
  bool tau_fresh = false;
  bool temp_fresh = false;
  std::uint32_t age_cycles = 0;  // consecutive missed cycles (counts_as_missed), saturating
};
struct Actuals {
  std::array<DriveActual, kMaxDrives> drive{};
  std::uint64_t cycle = 0;
  std::uint8_t sync_counter = 0;
};

struct DriveTarget {
  double tau_Nm = 0;         // joint torque (CST: 0x6071)
  double q_rad = 0;          // CSP: 0x607A
  double tau_offset_Nm = 0;  // CSP/CSV feed-forward: 0x60B2
};
struct Targets {
  std::array<DriveTarget, kMaxDrives> drive{};
  bool quick_stop = false;  // controlword quick stop to every drive
};

enum class CycleResult : std::uint8_t {
  Ok,
  Degraded,    // some drive late or missing, below stop_after_missed
  DriveFault,  // some drive in Fault / Fault reaction active (running phase)
  CommLost,    // some drive missed stop_after_missed cycles in a row
  BusError,    // a SYNC or RPDO could not be sent
};
[[nodiscard]] constexpr std::string_view to_string(CycleResult r) noexcept {
  switch (r) {
    case CycleResult::Ok: return "ok";
    case CycleResult::Degraded: return "degraded";
    case CycleResult::DriveFault: return "drive_fault";
    case CycleResult::CommLost: return "comm_lost";
    case CycleResult::BusError: return "bus_error";
  }
  return "?";
}

struct DriveHealth {
  std::bitset<100> window;    // ring of the last 100 cycles: 1 = fresh
  std::uint8_t window_pos = 0;
  std::uint8_t window_fill = 0;
  std::uint32_t consecutive_missed = 0;
  std::uint32_t max_consecutive_missed = 0;
  std::uint64_t fresh = 0, late = 0, missing = 0;
  std::uint64_t late_frames = 0;  // TPDOs that arrived after their cycle's deadline
  std::chrono::microseconds max_late{0};  // upper bound: arrival seen by next cycle's drain
  std::uint64_t emcy = 0, heartbeats = 0;
  bool lost = false;
  [[nodiscard]] double success_rate() const noexcept {
    return window_fill == 0 ? 0.0 : static_cast<double>(window.count()) / window_fill;
  }
};

struct MasterEvent {
  enum class Kind : std::uint8_t { Emcy, Heartbeat, StateChange, CommLost, CommRestored };
  Kind kind{};
  std::uint8_t drive = 0;
  std::uint8_t node = 0;
  std::uint8_t bus = 0;
  std::uint16_t code = 0;  // EMCY code / NMT state / new cia402::State
  std::uint8_t error_register = 0;
  std::array<std::uint8_t, 5> vendor{};
  std::uint64_t cycle = 0;
};

// fault_reset: a drive in Fault gets the controlword fault-reset edge (CiA 402 transition 15)
// and ends in Switch on disabled; other drives are disabled. Never enables.
enum class Power : std::uint8_t { disable, enable, quick_stop, fault_reset };
[[nodiscard]] constexpr std::string_view to_string(Power p) noexcept {
  switch (p) {
    case Power::disable: return "disable";
    case Power::enable: return "enable";
    case Power::quick_stop: return "quick_stop";
    case Power::fault_reset: return "fault_reset";
  }
  return "?";
}

struct MasterCounters {
  std::uint64_t cycles = 0;
  std::uint64_t malformed_frames = 0;  // wrong DLC for a known COB-ID
  std::uint64_t unknown_cob_ids = 0;   // COB-ID of no configured drive/PDO
  std::uint64_t foreign_frames = 0;    // SYNC/RPDO/NMT/SDO requests from another master
  std::uint64_t unexpected_sdo = 0;    // SDO responses inside the cycle
  std::uint64_t late_frames = 0;
  std::uint64_t send_failures = 0;
  std::uint64_t events_dropped = 0;
};

class Master {
 public:
  // Validate and resolve everything (node ids, mappings, transmission types vs sync overflow,
  // scaling, bus load <= max_bus_load per bus). nullptr + error on failure. Not RT.
  static std::unique_ptr<Master> configure(std::vector<std::unique_ptr<CanBus>> buses,
                                           std::vector<BusConfig> bus_configs, MasterConfig config,
                                           std::vector<DriveConfig> drives, std::string& error);

  // Not RT. NMT pre-operational, SDO configuration (PDOs, 0x6093, 0x6060 checked via 0x6061),
  // NMT start, then cycles at the period
  //   enable = true:  driving every drive to Operation enabled (fault reset included);
  //   enable = false: until every drive reports (fresh TPDO1) Switch on disabled or Fault
  //                   (a Fault is left to the caller: reset only on an explicit enable
  //                   request); power request `disable` afterwards.
  // false + error naming the drive and what it did on failure/timeout.
  bool startup(std::string& error, bool enable);
  bool startup(std::string& error) { return startup(error, true); }
  // Not RT. Cycles driving every drive to Switch on disabled, then NMT pre-operational.
  bool shutdown(std::string& error);

  // RT. See the header comment.
  CycleResult cycle(const Targets& in, Actuals& out, Clock::time_point deadline) noexcept;
  CycleResult collect(Actuals& out, Clock::time_point deadline) noexcept;
  CycleResult send_targets(const Targets& in) noexcept;

  // RT-safe. Power request for every drive / one drive, used from the next send_targets().
  void set_power(Power p) noexcept;
  void set_power(std::size_t drive, Power p) noexcept;
  [[nodiscard]] Power power_request(std::size_t drive) const noexcept {
    return power_[drive].load(std::memory_order_relaxed);
  }
  // RT-safe. CiA 402 state from the drive's last statusword (Unknown before the first one).
  [[nodiscard]] cia402::State power_state(std::size_t drive) const noexcept {
    return drives_[drive].statusword_seen ? cia402::decode_state(drives_[drive].statusword) : cia402::State::Unknown;
  }
  // True once the running phase started (startup() succeeded) and until shutdown().
  [[nodiscard]] bool running() const noexcept { return phase_ == Phase::Running; }

  // The one consumer of EMCY / heartbeat / state / communication events (RT-safe).
  bool pop_event(MasterEvent& out) noexcept { return events_.pop(out); }

  // Non-RT SDO client (expedited). On failure error says timeout or the abort code and text.
  bool sdo_write(std::size_t drive, std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                 std::uint8_t size, std::string& error);
  bool sdo_read(std::size_t drive, std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                std::string& error);

  [[nodiscard]] std::size_t drive_count() const noexcept { return drives_.size(); }
  [[nodiscard]] const DriveConfig& drive_config(std::size_t i) const noexcept { return drives_[i].cfg; }
  [[nodiscard]] const DriveHealth& health(std::size_t i) const noexcept { return drives_[i].health; }
  [[nodiscard]] const MasterCounters& counters() const noexcept { return counters_; }
  [[nodiscard]] CanBus& bus(std::size_t i) noexcept { return *buses_[i]; }
  [[nodiscard]] std::size_t bus_count() const noexcept { return buses_.size(); }
  [[nodiscard]] const MasterConfig& config() const noexcept { return cfg_; }
  // RT-safe. Bit b: bus b's link is down. Learnt from the bus I/O the cycle does anyway (no
  // syscall of its own): a send or receive that reports Down (ENETDOWN: `ip link set ... down`)
  // sets it, a frame sent clears it. Not a frame received: the socket's queue still holds
  // frames from before the down. Every cycle sends a SYNC on every bus, so it is at most one
  // cycle old.
  [[nodiscard]] std::uint32_t buses_down() const noexcept { return link_down_; }

 private:
  enum class Phase : std::uint8_t { Idle, Enabling, Running, Disabling };
  struct DriveRt {
    DriveConfig cfg;
    cia402::Scaling scaling;
    CanBus* bus = nullptr;
    std::array<canid_t, 4> rpdo_id{};
    // Raw process image (drive units) and what arrived in this cycle.
    std::uint16_t statusword = 0;
    std::int32_t pos_counts = 0;
    std::int32_t vel_counts_s = 0;
    std::int16_t current_permille = 0;
    std::int16_t torque_permille = 0;
    std::int16_t temp_decidegC = 0;
    std::uint8_t got = 0;       // bit n: TPDO n arrived in time this cycle
    std::uint8_t due = 0;       // bit n: TPDO n due this cycle
    std::uint8_t fresh_obj = 0; // kObj* bits refreshed this cycle (in time or late)
    bool late_primary = false;  // TPDO1 of the previous SYNC arrived late (seen this cycle)
    bool have_pos = false;
    double q_prev_rad = 0;
    std::uint32_t cycles_since_pos = 0;
    double v_filt_rad_s = 0;
    std::uint16_t last_cw = 0;
    cia402::State last_state = cia402::State::Unknown;
    std::uint8_t nmt_state = 0xFF;
    bool statusword_seen = false;
    // Power control (see the header comment); written only by send_targets().
    Power power_seen = Power::disable;  // last request send_targets() acted on
    bool walking = false;                // an enable request is walking this drive up
    DriveHealth health;
    std::uint32_t age_cycles = 0;
  };
  Master() = default;
  void handle_frame(std::size_t bus, const can_frame& f, bool late) noexcept;
  void store_object(DriveRt& d, const canopen::MappedObject& o, std::int64_t v) noexcept;
  std::int64_t rpdo_value(const DriveRt& d, const canopen::MappedObject& o, const DriveTarget& t,
                          std::uint16_t cw) const noexcept;
  std::uint16_t choose_controlword(DriveRt& d, bool quick_stop) noexcept;
  [[nodiscard]] bool targets_active(const DriveRt& d) const noexcept;
  void push_event(const MasterEvent& e) noexcept;
  CycleResult send_sync() noexcept;  // the next SYNC on every bus; which TPDOs it makes due
  void note_link(std::size_t bus, bool down) noexcept {
    link_down_ = down ? link_down_ | (1U << bus) : link_down_ & ~(1U << bus);
  }
  enum class Goal : std::uint8_t { Enabled, Disabled, DisabledOrFault };
  bool run_state_machine(Goal goal, std::string& error);
  bool configure_drive(std::size_t i, std::string& error);
  bool sdo_transfer(std::size_t drive, const can_frame& request, std::uint32_t* value, std::string& error);
  std::string drive_label(std::size_t i) const;

  MasterConfig cfg_;
  std::vector<std::unique_ptr<CanBus>> buses_;
  std::vector<BusConfig> bus_cfg_;
  std::vector<DriveRt> drives_;
  std::array<std::array<std::int8_t, 128>, kMaxBuses> drive_of_node_{};
  std::array<std::uint16_t, kMaxBuses> pending_{};
  std::array<std::atomic<Power>, kMaxDrives> power_{};  // set_power() (any thread) -> send_targets()  // due TPDOs not yet received, per bus
  rt::SpscRing<MasterEvent, 256> events_;
  MasterCounters counters_;
  Phase phase_ = Phase::Idle;
  std::uint8_t sync_counter_ = 0;
  std::uint64_t cycle_ = 0;
  Clock::time_point last_deadline_{};
  double velocity_alpha_ = 1.0;
  double period_s_ = 1e-3;
  bool toggle_ = false;
  std::uint32_t link_down_ = 0;  // buses_down()
};

}  // namespace ff::drivers
