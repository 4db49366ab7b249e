// ffsim's emulator: the plant's drives (EmulatedDrive, one per joint, node ids from the drive
// blocks) on one or more CAN buses, and the arm behind them (model::PlantSim: the one plant
// simulation of model/, no second copy of any physics).
//
// Lockstep: the plant advances exactly one period (EmulatorOptions::period, not measured) per
// master cycle, i.e. once every bus has delivered its SYNC of the cycle (with several buses the
// master sends one SYNC per bus). At each SYNC the drives on that bus act on the RPDOs of the
// previous cycle and send TPDOs with the measurement of the state at this SYNC; once all buses
// had their SYNC the commands are applied and the plant steps.
//
// Strict lockstep (what makes a run independent of host load). The plant step of period k+1
// uses the set-points the master computed in cycle k from the measurement of SYNC k. ffsim
// checks this for every drive in Operation enabled, at every SYNC, and counts each breach
// (lockstep(); ctl "lockstep" and "state"):
//   rpdo_missing      no synchronous RPDO of the drive since the previous SYNC: the master
//                     skipped a cycle's set-point (the previous one stays in force);
//   rpdo_overwritten  more than one: a set-point was replaced before it acted (a SYNC lost);
//   stale_inputs      an RPDO reached the bus before this SYNC's TPDOs did: the master computed
//                     it without the measurement of this SYNC (it ran on, late or ahead). Seen
//                     through our own frames (BusOptions::receive_own): the bus keeps one order,
//                     so an RPDO read before the echo of our TPDO was sent before it;
//   frames_dropped    frames the bus lost before we read them (a slow reader).
// With EmulatorOptions::strict_lockstep the first breach stops run() (failed() is true and
// lockstep().first says why): the run fails loudly instead of giving load-dependent figures.
// The drive-side watchdog stays on the wall clock (a master that stops sending still trips it).
//
// Drives on several buses: the same rule as the master (drivers::joint_bus_index): joints in
// order, ceil(J / B) per bus.
//
// Threads: run() (or poll()) on one thread; ctl() from any thread (one mutex guards the
// emulator's state; run() holds it while it handles a frame or a step, never while it waits).
// The mutex inherits priority: a ctl thread preempted while holding it runs at the emulation
// thread's SCHED_FIFO priority until it lets go (no priority inversion on a loaded host).
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <array>
#include <atomic>
#include <cstdio>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "config/plant_loader.hpp"
#include "drivers/can_bus.hpp"
#include "drivers/capture.hpp"
#include "drivers/ffsim/emulated_drive.hpp"
#include "log/log_v1.hpp"
#include "model/plant.hpp"
#include "rt/pi_mutex.hpp"

namespace ff::ffsim {


struct EmulatorOptions {
  std::string bus = "sim:ffsim";            // socketcan:IFACE[,IFACE...] | sim:NAME[,NAME...]
  std::chrono::microseconds period{1000};   // plant time per master cycle
  std::string capture_path;                 // .pcap | .log, empty = none
  std::string truth_log_path;               // log v1 from the start, empty = none
  drivers::BusOptions bus_options{};        // receive_own is forced on (lockstep echo)
  bool strict_lockstep = false;             // the first lockstep breach stops run()
  std::vector<double> initial_q_rad;        // start pose (joint order), empty = all zero
};

// Lockstep breaches counted so far (see the header comment).
struct LockstepCounts {
  std::uint64_t checked = 0;  // drive-SYNCs checked (drive in Operation enabled)
  std::uint64_t rpdo_missing = 0, rpdo_overwritten = 0, stale_inputs = 0, frames_dropped = 0;
  std::string first;          // the first breach, in words; empty = none
  [[nodiscard]] std::uint64_t violations() const noexcept {
    return rpdo_missing + rpdo_overwritten + stale_inputs + frames_dropped;
  }
};

class Emulator {
 public:
  // Not RT. Builds the plant and the drives, opens the buses (and the capture). nullptr + error.
  static std::unique_ptr<Emulator> make(const config::PlantDescription& plant, const EmulatorOptions& options,
                                        std::string& error);
  ~Emulator();
  Emulator(const Emulator&) = delete;
  Emulator& operator=(const Emulator&) = delete;

  // Boot-up messages of every drive: after this the drives are on the bus.
  void boot();
  // Serve the bus until `stop` is set (checked at least every millisecond).
  void run(const std::atomic<bool>& stop);
  // Serve the bus until `until`. Returns the number of frames handled.
  std::size_t poll(Clock::time_point until);

  // One ctl request (a JSON object, see ctl.hpp), one JSON reply line without newline.
  std::string ctl(const std::string& request);

  // Flush and close the truth log and the capture; false + error if a write failed.
  bool close(std::string& error);

  [[nodiscard]] std::uint64_t steps() const noexcept { return steps_.load(std::memory_order_relaxed); }
  [[nodiscard]] std::size_t drive_count() const noexcept { return drives_.size(); }
  [[nodiscard]] std::string bus_spec() const { return options_.bus; }
  [[nodiscard]] const std::vector<std::string>& bus_names() const noexcept { return bus_names_; }
  // A copy of the true state (under the lock).
  [[nodiscard]] model::PlantState state();
  [[nodiscard]] std::uint64_t bus_send_failures() const noexcept { return send_failures_.load(std::memory_order_relaxed); }
  // A copy of the lockstep counts (under the lock).
  [[nodiscard]] LockstepCounts lockstep();
  // strict_lockstep and a breach happened: run() has returned.
  [[nodiscard]] bool failed() const noexcept { return failed_.load(std::memory_order_relaxed); }

  // Per bus: our TPDOs sent and their echoes read (both only grow; see the header comment).
  struct Echo {
    std::atomic<std::uint64_t> tpdo_echoed{0};
    std::uint64_t tpdo_sent = 0;
    std::uint64_t dropped_seen = 0;
    std::array<bool, 128> ours{};  // node ids of our drives on this bus
  };

 private:
  struct BusSink final : FrameSink {
    drivers::CanBus* bus = nullptr;
    std::atomic<std::uint64_t>* failures = nullptr;
    Echo* echo = nullptr;
    void send(const can_frame& f) noexcept override {
      if (bus->send(f) != drivers::SendStatus::Ok) {
        failures->fetch_add(1, std::memory_order_relaxed);
      } else if (drivers::canopen::classify(f.can_id).kind == drivers::canopen::CobKind::Tpdo) {
        ++echo->tpdo_sent;
      }
    }
  };
  struct Ramp {
    bool active = false;
    double from = 0, to = 0, t0 = 0, duration = 0;
  };
  // A hand that lets go on simulated time (`torque J NM --until-speed V --for S`): the torque
  // is removed at the first plant step where |dq_j| >= until_speed or t >= t0 + for_s.
  struct Release {
    bool armed = false;
    double until_speed_rad_s = 0, t_end_s = 0;
    double released_t_s = -1, released_dq_rad_s = 0;  // for `state`
  };
  // A wall (ctl "wall"): the plane through `point` with unit `normal` (pointing to the free
  // side, base frame). Where the flange has penetrated it by d = -normal . (p - point) > 0 it
  // pushes the flange out with
  //   F = max(0, k d - c normal . v) normal                                           (W1)
  // (spring-damper, never pulling), applied through the plant's flange-wrench path on top of
  // the ctl wrench, updated once per plant step (k up to a few 1e5 N/m is stable at 1 kHz for
  // the arms here). The largest penetration and force since the wall was set are kept (state).
  struct Wall {
    bool active = false;
    Eigen::Vector3d point_m = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::UnitZ();
    double stiffness_N_per_m = 1e4, damping_N_s_per_m = 100.0;
    double penetration_m = 0.0, max_penetration_m = 0.0, max_force_N = 0.0;
    Eigen::Vector3d force_N = Eigen::Vector3d::Zero();
  };
  Emulator(const model::Model& truth, const model::PlantOptions& options);
  void apply_wall();
  void handle(std::size_t bus, const can_frame& f, Clock::time_point now);
  void housekeeping(Clock::time_point now);
  void step_plant();
  void check_lockstep(std::size_t bus);
  void breach(std::uint64_t& counter, const std::string& what);
  [[nodiscard]] nlohmann::json lockstep_json() const;
  void apply_commands();
  void update_measurements();
  void write_truth_row();
  bool start_truth_log(const std::string& path, std::string& error);
  void stop_truth_log();
  std::string state_json();

  EmulatorOptions options_;
  config::DriveSimSettings drive_settings_;
  model::PlantSim plant_;
  model::Workspace ws_;
  std::vector<std::unique_ptr<drivers::CanBus>> buses_;
  std::vector<std::string> bus_names_;
  std::vector<BusSink> sinks_;
  std::unique_ptr<drivers::Capture> capture_;
  std::vector<EmulatedDrive> drives_;
  std::vector<std::size_t> drive_bus_;
  std::vector<DriveMeasurement> meas_;
  std::uint32_t sync_seen_ = 0, all_buses_ = 0;
  model::VecJ ext_tau_;
  std::vector<Ramp> ramps_;
  std::vector<Release> releases_;
  model::HandSpring hand_;
  Eigen::Matrix<double, 6, 1> wrench_ = Eigen::Matrix<double, 6, 1>::Zero();
  Wall wall_;
  std::FILE* truth_file_ = nullptr;
  std::unique_ptr<log::LogWriter> truth_log_;
  std::string truth_log_path_, truth_log_error_;
  std::vector<double> row_[8];
  std::vector<std::unique_ptr<Echo>> echo_;
  std::vector<std::uint8_t> stale_;  // per drive: an RPDO of this period came before our TPDOs
  LockstepCounts lockstep_;
  std::atomic<bool> failed_{false};
  rt::PiMutex mu_;
  std::atomic<std::uint64_t> steps_{0}, send_failures_{0};
  std::uint64_t syncs_ = 0;
  std::size_t rr_ = 0;
  Clock::time_point last_tick_{};
};

}  // namespace ff::ffsim
