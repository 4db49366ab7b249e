// The 1 kHz control cycle of forcefreed (DESIGN.md "Shape"): read every drive, pop the
// pending commands, supervise, run the mode's control law, write every drive, publish
// telemetry and status. step() is RT: noexcept, no allocation, no locks, no logging; it
// waits only inside DriveIo::read() on the bus, until the deadline it is given.
//
// Control laws (all torques about q, Nm):
//   disabled   zero torque, drives disabled (brakes hold).
//   hold       tau = G(q) + M(q) (wn^2 (q_hold - q) - 2 zeta wn dq): a stiff, critically
//              damped joint-space hold with gravity feed-forward (CST + PD + gravity).
//   teach      model/compensation.hpp (gravity + k friction, static friction, limits);
//              locked joints use the hold law; needs the enabling keepalive, else hold.
//   playback,  computed-torque tracking of a trajectory:
//   identify   tau = RNEA(q, dq, ddq_d + wn^2 e + 2 zeta wn de) + friction(dq_d); at its end,
//              hold at the last point.
//   fault      quick stop, zero torque; left only by reset once the cause is gone.
// Drive events (DriveIo::pop_event(), at most kDriveEventsPerCycle a cycle) become
// drive_event events; an EMCY with an error (code != 0x0000) while torque is on (hold, teach,
// playback, identify) is a drive fault, and the fault's events and status carry that EMCY.
// Torque is never enabled automatically: only a command (enable/hold) leaves disabled.
#pragma once

#include "daemon/control_api.hpp"
#include "daemon/drive_io.hpp"
#include "daemon/reload.hpp"
#include "model/compensation.hpp"
#include "model/robot_model.hpp"
#include "rt/seqlock.hpp"
#include "rt/spsc_ring.hpp"

#include <chrono>

namespace ff::daemon {

struct CycleConfig {
  std::chrono::nanoseconds period{std::chrono::milliseconds(1)};
  std::uint32_t max_missed_cycles = 3;           // consecutive cycles without fresh data -> fault
  double hard_limit_margin_rad = 0.05;           // beyond the soft limits -> fault
  double overspeed_ratio = 1.2;                  // |dq| > ratio * max speed -> fault
  std::chrono::nanoseconds keepalive_timeout{std::chrono::milliseconds(200)};
  std::int64_t overrun_budget = 5;               // missed deadlines in one go -> fault
  std::chrono::nanoseconds enable_timeout{std::chrono::seconds(3)};
  double hold_bandwidth_Hz = 4.0;                // wn of the hold/tracking law
  double hold_damping_ratio = 1.0;
  double trajectory_start_tolerance_rad = 0.05;  // a trajectory must start at the current pose
};

class ControlCycle {
 public:
  // Not RT.
  ControlCycle(const model::Model& model, DriveIo& io, const CycleConfig& config, bool rt_ok);
  // Not RT. Deletes the trajectory it still owns (the last play/identify is never retired).
  ~ControlCycle();
  ControlCycle(const ControlCycle&) = delete;
  ControlCycle& operator=(const ControlCycle&) = delete;

  // RT. now_ns: this cycle's wake-up (CLOCK_MONOTONIC); deadline_ns: until when read() may
  // wait for the drives; missed: deadlines the periodic clock skipped before this cycle.
  void step(std::int64_t now_ns, std::int64_t deadline_ns, std::int64_t missed) noexcept;

  // Rings and the status seqlock, one producer and one consumer each (see control_api.hpp).
  rt::SpscRing<Command, 64>& commands() noexcept { return commands_; }
  rt::SpscRing<CommandReply, 64>& replies() noexcept { return replies_; }
  rt::SpscRing<TelemetrySample, 8192>& telemetry() noexcept { return telemetry_; }
  rt::SpscRing<Event, 256>& events() noexcept { return events_; }
  const rt::SeqLock<Status>& status() const noexcept { return status_; }
  Mode mode() const noexcept { return mode_; }
  static constexpr int kDriveEventsPerCycle = 16;  // the rest waits in the DriveIo for the next cycle
  // Not RT: before the first step(), once the RT setup's outcome is known.
  void set_rt_ok(bool ok) noexcept { rt_ok_ = ok; }
  // The model the cycle runs (a reload swaps it between two cycles: daemon/reload.hpp).
  const model::Model& model() const noexcept { return *model_; }
  // Reloads hand new models over here; the cycle takes one per step() in disabled or hold.
  ModelExchange& model_exchange() noexcept { return model_exchange_; }

 private:
  void handle(const Command& c) noexcept;
  void request_mode(Mode to, const Command* c) noexcept;
  void enter(Mode to, std::string_view reason) noexcept;
  void drive_events() noexcept;
  std::uint32_t supervise(std::int64_t missed) noexcept;
  void hold_law(const model::VecJ& q_hold, model::VecJ& tau) noexcept;
  void tracking_law(model::VecJ& tau) noexcept;
  void reply(const Command& c, bool ok, std::string_view reason, JointTrajectory* retired = nullptr) noexcept;
  void event(EventKind k, std::string_view reason, std::uint32_t code = 0, int joint = -1,
             const DriveEvent* drive = nullptr) noexcept;
  void publish(std::int64_t now_ns) noexcept;
  void adopt_model(LoadedModel* next) noexcept;
  bool drives_ready() const noexcept;

  const model::Model* model_;
  LoadedModel* loaded_ = nullptr;  // owner of *model_ after a reload (null: the constructor's)
  ModelExchange model_exchange_;
  DriveIo& io_;
  CycleConfig cfg_;
  bool rt_ok_;
  int n_;
  model::Workspace ws_;

  Mode mode_ = Mode::disabled;
  std::uint64_t cycle_ = 0;
  std::int64_t now_ns_ = 0;
  std::int64_t enable_started_ns_ = 0;
  std::array<JointActual, kJ> act_{};
  std::array<bool, kJ> seen_{};  // the drive has sent data at least once
  model::VecJ q_, dq_, temp_, q_hold_, tau_;
  std::array<double, kJ> tau_out_{};
  std::uint32_t fault_latched_ = 0, fault_present_ = 0;
  int fault_joint_ = -1;  // first joint to blame in the last supervise(), -1: none
  DriveEvent cycle_emcy_{};  // the first EMCY with an error this cycle (kind none: none)
  bool emcy_trip_ = false;   // ... and it came while torque was on
  DriveEvent fault_emcy_{};  // the first EMCY with an error since entering fault
  bool estop_ = false;
  bool resetting_ = false;  // a reset waiting for the drives' fault reset
  Command reset_cmd_{};
  std::int64_t reset_started_ns_ = 0;
  std::uint64_t overruns_ = 0, missed_total_ = 0;

  // teach
  model::TeachSettings teach_;
  model::ShaperState shaper_;
  model::TeachOutput teach_out_;
  std::int64_t teach_start_ns_ = 0;
  std::uint64_t enabling_client_ = 0;
  std::int64_t last_keepalive_ns_ = 0;
  std::uint8_t locked_mask_ = 0;

  // playback / identify
  JointTrajectory* trajectory_ = nullptr;
  double traj_t_s_ = 0.0;

  rt::SpscRing<Command, 64> commands_;
  rt::SpscRing<CommandReply, 64> replies_;
  rt::SpscRing<TelemetrySample, 8192> telemetry_;
  rt::SpscRing<Event, 256> events_;
  rt::SeqLock<Status> status_;
  TelemetrySample sample_{};
  Status snapshot_{};
};

}  // namespace ff::daemon
