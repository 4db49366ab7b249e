// The 1 kHz control cycle of forcefreed (docs/design.md "Shape"): read every drive, take the
// drive events and pending commands (and the estop flag), run the mode's control law, clamp,
// supervise (daemon/fault_monitor.hpp: every fault decision, after the law), write every
// drive, publish telemetry and status. step() is RT: noexcept, no allocation, no locks, no
// logging; it waits only inside DriveIo::read() on the bus, until the deadline it is given.
//
// Control laws (all torques about q, Nm):
//   disabled   zero torque, drives disabled (brakes hold).
//   hold       tau = G(q) + M(q) (wn^2 (q_hold - q) - 2 zeta wn dq): a stiff, critically
//              damped joint-space hold with gravity feed-forward (CST + PD + gravity).
//   teach      model/compensation.hpp (gravity + k friction, static friction, limits);
//              needs the enabling keepalive, else hold. Locked joints (ffctl lock): computed
//              torque for the locked subset given the free joints' motion,
//                tau_L = [RNEA(q, dq, a)]_L,  a_L = wn^2 (q_hold - q) - 2 zeta wn dq (locked),
//                a_F = the free joints' measured acceleration (low-passed derivative of dq),
//              so the coupling (inertial, Coriolis, gravity) of a dragged joint is fed forward
//              and no stale hold target of a free joint enters. Locks clear on fault and
//              disable (and so on reset).
//              Joints in recovery (modes.hpp "Recovery"): gravity, friction compensation only
//              while moving back towards the range, and a stiff wall at the recovery bound,
//                tau = G + [moving inward] tau_f + tau_d - s (K max(p, 0) + D max(s dq, 0)),
//                K = min(fc / recovery_wall_rad, M_jj w_max^2), D = 2 sqrt(K M_jj),
//              tau_d: the teach law's over-speed damping, s: outward sign, p = s (q - bound),
//              fc: the joint's Coulomb torque, w_max =
//              0.3 / period (stable with the drives' one-cycle delay): the joint can only be
//              moved back in. Once it is inside, teach goes on from the last command (the
//              shaper is seeded with it: no jump).
//   playback,  computed-torque tracking of a trajectory:
//   identify   tau = RNEA(q, dq, ddq_d + wn^2 e + 2 zeta wn de) + friction(dq_d); at its end,
//              hold at the last point.
//   fault      quick stop, zero torque; left only by reset once the cause is gone.
// In hold the gravity check (daemon/gravity_check.hpp) compares the measured holding torque
// with G(q); teach is refused until it has a verdict and while it finds the model
// inconsistent (a gravity_check event says so once per verdict).
// Drive events (DriveIo::pop_event(), at most kDriveEventsPerCycle a cycle) become
// drive_event events; an EMCY with an error (code != 0x0000) while torque is on (hold, teach,
// playback, identify) is a drive fault, and the fault's events and status carry that EMCY.
// External torque and contact (issue 11): every cycle, right after the read, the momentum
// observer (model/external_torque.hpp) and the flange wrench (model/wrench.hpp) from the
// measured currents; in playback, identify and teach a contact (daemon/contact_check.hpp)
// stops the motion in hold in that same cycle (the hold law runs instead of the mode's law)
// and latches a `contact` event with the estimate (also in status).
// Torque is never enabled automatically: only a command (enable/hold) leaves disabled.
#pragma once

#include "daemon/contact_check.hpp"
#include "daemon/control_api.hpp"
#include "daemon/drive_io.hpp"
#include "daemon/fault_monitor.hpp"
#include "daemon/gravity_check.hpp"
#include "daemon/reload.hpp"
#include "model/compensation.hpp"
#include "model/external_torque.hpp"
#include "model/wrench.hpp"
#include "model/robot_model.hpp"
#include "rt/seqlock.hpp"
#include "rt/spsc_ring.hpp"

#include <atomic>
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
  // Free joints' acceleration estimate for the lock law's feed-forward (low pass on the
  // derivative of dq); 0: zero acceleration.
  double lock_accel_cutoff_Hz = 20.0;
  // Recovery wall (modes.hpp "Recovery"): a push of the joint's Coulomb torque beyond its
  // friction penetrates this far, unless the stiffness is capped for stability at 1 kHz.
  double recovery_wall_rad = 0.25 * 3.14159265358979323846 / 180.0;
  // Gravity consistency in hold; teach waits for its verdict (daemon/gravity_check.hpp).
  GravityCheckSettings gravity_check{};
  // Contact detection (daemon/contact_check.hpp); off only for a plant that does not run in
  // real time (forcefreed --no-contact-detection: the QEMU guest's slow-motion plant).
  bool contact_detection = true;
};

class ControlCycle {
 public:
  // Not RT.
  ControlCycle(const model::Model& model, DriveIo& io, const CycleConfig& config, bool rt_ok);
  // Not RT. Deletes the trajectories it still owns (the last play/identify is never retired;
  // any a full replies ring could not hand back).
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
  // Any thread, wait-free: the operator's estop. No queue stands between it and the cycle:
  // the next step() reads it and faults (kFaultEstop) until reset.
  void request_estop() noexcept { estop_request_.store(true, std::memory_order_release); }
  // Not RT: before the first step(), once the RT setup's outcome is known.
  void set_rt_ok(bool ok) noexcept { rt_ok_ = ok; }
  // The model the cycle runs (a reload swaps it between two cycles: daemon/reload.hpp).
  const model::Model& model() const noexcept { return *model_; }
  // Reloads hand new models over here; the cycle takes one per step() in disabled or hold.
  ModelExchange& model_exchange() noexcept { return model_exchange_; }

 private:
  // step()'s parts, in order.
  DriveIoStatus read_drives(std::int64_t deadline_ns) noexcept;
  void count_overruns(std::int64_t missed) noexcept;
  void drive_events() noexcept;
  void take_commands() noexcept;
  void check_keepalive() noexcept;
  void update_recovery() noexcept;
  void estimate_external() noexcept;
  void check_contact() noexcept;
  void set_contact_confirmation() noexcept;
  void check_gravity_window() noexcept;
  void control_law() noexcept;
  void clamp_torque() noexcept;
  void supervise(const DriveIoStatus& rs, std::int64_t missed) noexcept;
  void check_gravity() noexcept;
  void progress_reset() noexcept;
  PowerRequest output_for_mode() noexcept;
  void publish(std::int64_t now_ns) noexcept;

  void handle(const Command& c) noexcept;
  void request_mode(Mode to, const Command* c) noexcept;
  void enter(Mode to, std::string_view reason) noexcept;
  void hold_law(const model::VecJ& q_hold, double dq_hold_rad_s, model::VecJ& tau) noexcept;
  void lock_law(model::VecJ& tau) noexcept;
  void recovery_law(model::VecJ& tau) noexcept;
  void tracking_law(model::VecJ& tau) noexcept;
  void reference_law(const std::array<double, kJ>& qd, const std::array<double, kJ>& dqd,
                     const std::array<double, kJ>& ddqd, model::VecJ& tau) noexcept;
  bool sensing_hold() const noexcept;
  // This hold's law dithered (enter() clears dither_start_ns_, so only a hold sets it).
  bool dithering() const noexcept { return dither_start_ns_ >= 0; }
  void sensing_hold_law(model::VecJ& tau) noexcept;
  void reply(const Command& c, bool ok, std::string_view reason, JointTrajectory* retired = nullptr,
             const GravityReport* gravity = nullptr) noexcept;
  void gravity_event(std::string_view reason) noexcept;
  void flush_orphans() noexcept;
  void event(EventKind k, std::string_view reason, std::uint32_t code = 0, int joint = -1,
             const DriveEvent* drive = nullptr, const GravityReport* gravity = nullptr,
             const ContactReport* contact = nullptr) noexcept;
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
  FaultMonitor faults_;
  GravityCheck gravity_;
  bool gravity_reported_ = false;  // this verdict's gravity_check event is out

  Mode mode_ = Mode::disabled;
  std::uint64_t cycle_ = 0;
  std::int64_t now_ns_ = 0;
  std::int64_t enable_started_ns_ = 0;
  std::array<JointActual, kJ> act_{};
  std::array<bool, kJ> seen_{};  // the drive has sent data at least once
  model::VecJ q_, dq_, ddq_est_, temp_, q_hold_, probe_target_, tau_;
  model::VecJ dq_ref_;  // the tracking law's last reference velocity (the estimator's sign)
  std::int64_t dither_start_ns_ = -1;  // the sensing hold's dither started (-1: not dithering)
  bool sensing_allowed_ = false;       // this hold may dither (sensing_hold())
  std::array<double, kJ> dq_prev_{};
  std::array<double, kJ> tau_out_{};
  std::atomic<bool> estop_request_{false};
  bool estop_ = false;      // latched estop: a present cause until reset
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
  JointMask locked_mask_ = 0;

  // recovery (modes.hpp): joints outside their range, and how far out each may be
  JointMask recovery_ = 0;
  std::array<double, kJ> recovery_bound_{};

  // playback / identify
  JointTrajectory* trajectory_ = nullptr;
  double traj_t_s_ = 0.0;
  // Trajectories a full replies ring could not hand back: sent (seq 0) when there is room.
  static constexpr int kMaxOrphans = 128;
  std::array<JointTrajectory*, kMaxOrphans> orphans_{};
  int orphan_count_ = 0;

  rt::SpscRing<Command, 64> commands_;
  rt::SpscRing<CommandReply, 64> replies_;
  rt::SpscRing<TelemetrySample, 8192> telemetry_;
  rt::SpscRing<Event, 256> events_;
  rt::SeqLock<Status> status_;
  TelemetrySample sample_{};
  Status snapshot_{};

  // External torque estimate (model/external_torque.hpp), restarted on every mode change.
  model::MomentumObserver observer_;
  model::ExternalTorqueInput ext_in_;
  model::ExternalTorqueEstimate ext_est_;
  Mode observer_mode_ = Mode::disabled;
  // Flange wrench of that estimate (its own workspace: the laws' kinematics stay untouched).
  model::Workspace wrench_ws_;
  model::WrenchSettings wrench_settings_{};
  model::WrenchEstimate wrench_{};
  // The observer's detection residual and its wrench: what contact detection judges.
  model::ExternalTorqueEstimate ext_detect_;
  model::WrenchMap wrench_map_{};
  model::WrenchEstimate wrench_detect_{};
  ContactConfirmation contact_confirm_;
  ContactReport contact_{};  // the latest detection
  std::uint64_t contact_cycle_ = 0;
};

}  // namespace ff::daemon
