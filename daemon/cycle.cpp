#include "daemon/cycle.hpp"

#include "model/rnea.hpp"
#include "model/trajectory.hpp"

#include <algorithm>
#include <cmath>

namespace ff::daemon {
namespace {
constexpr double kTwoPi = 6.28318530717958647692;
}

namespace {
FaultLimits fault_limits(const CycleConfig& c) noexcept {
  FaultLimits l;
  l.max_missed_cycles = c.max_missed_cycles;
  l.hard_limit_margin_rad = c.hard_limit_margin_rad;
  l.overspeed_ratio = c.overspeed_ratio;
  l.overrun_budget = c.overrun_budget;
  l.enable_timeout_ns = c.enable_timeout.count();
  return l;
}
}  // namespace

ControlCycle::ControlCycle(const model::Model& model, DriveIo& io, const CycleConfig& config, bool rt_ok)
    : model_(&model), io_(io), cfg_(config), rt_ok_(rt_ok), n_(model.joints()), ws_(model),
      faults_(model, fault_limits(config)), gravity_(model, config.gravity_check, config.period), observer_(model),
      wrench_ws_(model) {
  q_ = model::VecJ::Zero(n_);
  dq_ = model::VecJ::Zero(n_);
  ddq_est_ = model::VecJ::Zero(n_);
  temp_ = model::VecJ::Zero(n_);
  q_hold_ = model::VecJ::Zero(n_);
  probe_target_ = model::VecJ::Zero(n_);
  dq_ref_ = model::VecJ::Zero(n_);
  tau_ = model::VecJ::Zero(n_);
  teach_ = model::TeachSettings::from_model(model);
  teach_out_.tau_Nm = model::VecJ::Zero(n_);
  teach_out_.limit_Nm = model::VecJ::Zero(n_);  // read by update_recovery() before the first teach cycle
  ext_in_.q_rad = ext_in_.dq_rad_s = ext_in_.tau_motor_Nm = ext_in_.temp_C = model::VecJ::Zero(n_);
  ext_est_.tau_ext_Nm = ext_est_.band_Nm = model::VecJ::Zero(n_);
  ext_detect_ = ext_est_;
  set_contact_confirmation();
}

// contact.confirm_ms in cycles of the configured period (daemon/contact_check.hpp).
void ControlCycle::set_contact_confirmation() noexcept {
  const double period_s = std::chrono::duration<double>(cfg_.period).count();
  contact_confirm_.set_cycles(static_cast<int>(std::lround(model_->contact().confirm_s / period_s)));
}

ControlCycle::~ControlCycle() {
  delete trajectory_;
  for (int i = 0; i < orphan_count_; ++i) delete orphans_[static_cast<std::size_t>(i)];
  delete loaded_;
}

// Every drive has answered at least once, has not been silent for long, and has no fault:
// one late or missing cycle on a loaded bus does not refuse an enable.
bool ControlCycle::drives_ready() const noexcept {
  for (int j = 0; j < n_; ++j)
    if (!seen_[j] || act_[j].missed >= cfg_.max_missed_cycles || act_[j].fault) return false;
  return true;
}

void ControlCycle::reply(const Command& c, bool ok, std::string_view reason, JointTrajectory* retired,
                         const GravityReport* gravity) noexcept {
  CommandReply r;
  r.seq = c.seq;
  r.ok = ok;
  r.reason = reason;
  r.retired = retired;
  if (gravity) r.gravity = *gravity;
  for (int j = 0; j < n_; ++j) r.q[j] = q_[j];
  if (replies_.push(r) || retired == nullptr) return;  // a full ring means the server is gone: the cycle goes on
  // ... but the trajectory must not leak: it goes back in a reply of its own later.
  if (orphan_count_ < kMaxOrphans) orphans_[static_cast<std::size_t>(orphan_count_++)] = retired;
}

// Replies with seq 0 (no request) that only hand back a trajectory for the server to delete.
void ControlCycle::flush_orphans() noexcept {
  while (orphan_count_ > 0) {
    CommandReply r;
    r.retired = orphans_[static_cast<std::size_t>(orphan_count_ - 1)];
    if (!replies_.push(r)) return;
    --orphan_count_;
  }
}

void ControlCycle::event(EventKind k, std::string_view reason, std::uint32_t code, int joint,
                         const DriveEvent* drive, const GravityReport* gravity,
                         const ContactReport* contact) noexcept {
  Event e;
  e.kind = k;
  e.cycle = cycle_;
  e.t_ns = now_ns_;
  e.from = e.to = mode_;
  e.code = code;
  e.joint = joint;
  e.reason = reason;
  if (drive) e.drive = *drive;
  if (gravity) e.gravity = *gravity;
  if (contact) e.contact = *contact;
  events_.push(e);
}

namespace {
constexpr std::string_view drive_event_reason(DriveEventKind k) noexcept {
  switch (k) {
    case DriveEventKind::emcy: return "EMCY";
    case DriveEventKind::nmt: return "NMT state";
    case DriveEventKind::state: return "drive state";
    case DriveEventKind::comm: return "drive communication";
    case DriveEventKind::none: break;
  }
  return "drive event";
}
}  // namespace

// Every drive event into the ring; the fault monitor sees the EMCYs.
void ControlCycle::drive_events() noexcept {
  faults_.begin_cycle();
  DriveEvent d;
  for (int k = 0; k < kDriveEventsPerCycle && io_.pop_event(d); ++k) {
    event(EventKind::drive_event, drive_event_reason(d.kind), d.code, d.joint, &d);
    faults_.note_drive_event(d, torque_on(mode_));
  }
}

void ControlCycle::enter(Mode to, std::string_view reason) noexcept {
  if (to == mode_) return;
  Event e;
  e.kind = EventKind::mode_changed;
  e.cycle = cycle_;
  e.t_ns = now_ns_;
  e.from = mode_;
  e.to = to;
  e.reason = reason;
  e.code = faults_.latched();
  if (to == Mode::fault) e.drive = faults_.fault_emcy();
  events_.push(e);
  const Mode from = mode_;
  mode_ = to;
  dither_start_ns_ = -1;     // a sensing hold ramps its dither in afresh
  sensing_allowed_ = false;  // a reaction's hold stays still (sensing_hold())
  switch (to) {
    case Mode::hold: q_hold_ = q_; break;
    case Mode::teach:
      // No jump on entry: the shaper starts from the torque the hold law was commanding.
      shaper_.tau_Nm = tau_;
      shaper_.primed = (from == Mode::hold);
      teach_start_ns_ = now_ns_;
      break;
    case Mode::fault:
      // Nothing of the faulted cycle survives into the next teach (a NaN in the shaper would).
      shaper_.tau_Nm.setZero();
      shaper_.primed = false;
      locked_mask_ = 0;
      gravity_.forget_probe();
      break;
    case Mode::disabled:
      enable_started_ns_ = 0;
      locked_mask_ = 0;
      gravity_.forget_probe();  // the next enable probes again
      break;
    default: break;
  }
  if (from == Mode::disabled && to == Mode::hold) enable_started_ns_ = now_ns_;
  if (to == Mode::playback || to == Mode::identify) dq_ref_.setZero();  // no reference yet
}

void ControlCycle::request_mode(Mode to, const Command* c) noexcept {
  TransitionConditions tc;
  tc.drives_ready = drives_ready();
  tc.rt_ok = rt_ok_;
  tc.enabling_held = enabling_client_ != 0 && now_ns_ - last_keepalive_ns_ <= cfg_.keepalive_timeout.count();
  tc.has_path = trajectory_ != nullptr;
  tc.fault_cause_gone = faults_.present() == 0;
  // The first teach request after enable starts the probe (gravity_check.hpp, GC2).
  if (to == Mode::teach && mode_ == Mode::hold && gravity_.probe_needed()) gravity_.start_probe();
  tc.gravity_settling = gravity_.verdict() == GravityVerdict::pending;
  tc.gravity_probing = gravity_.probing();
  tc.gravity_inconsistent = gravity_.verdict() == GravityVerdict::inconsistent;
  const TransitionResult r = check_transition(mode_, to, tc);
  if (!r.allowed) {
    // A refusal by the gravity check carries its numbers (the server words them); a reset
    // refused for a cause with its own words (the bus that is down) says which.
    const bool by_gravity = r.reason == kGravitySettlingReason || r.reason == kGravityProbingReason ||
                            r.reason == kGravityInconsistentReason;
    const bool named = mode_ == Mode::fault && to == Mode::disabled && !faults_.present_reason().empty();
    const std::string_view why = named ? faults_.present_reason() : r.reason;
    event(EventKind::refused, why, 0, -1, nullptr, by_gravity ? &gravity_.report() : nullptr);
    if (c) reply(*c, false, why, nullptr, by_gravity ? &gravity_.report() : nullptr);
    return;
  }
  if (mode_ == Mode::fault && to == Mode::disabled) faults_.clear_latched();
  if (to == Mode::teach && gravity_.verdict() == GravityVerdict::cannot_tell)
    gravity_event("gravity check cannot tell at this pose (gravity too small on every joint): teach unchecked");
  enter(to, r.name);
  if (to == Mode::hold) sensing_allowed_ = true;  // the operator asked for this hold
  if (c) reply(*c, true, r.name);
}

void ControlCycle::handle(const Command& c) noexcept {
  if (c.expires_ns != 0 && now_ns_ > c.expires_ns) {
    reply(c, false, "expired before the cycle could take it", c.trajectory);
    return;
  }
  switch (c.kind) {
    case CommandKind::set_mode:
      if (c.mode == Mode::playback || c.mode == Mode::identify) {
        reply(c, false, "use the play or identify command, which brings the trajectory");
        return;
      }
      request_mode(c.mode, &c);
      return;
    case CommandKind::keepalive:
      if (enabling_client_ != 0 && enabling_client_ != c.client &&
          now_ns_ - last_keepalive_ns_ <= cfg_.keepalive_timeout.count()) {
        reply(c, false, "another pendant holds the enabling device");
        return;
      }
      // Taken anew (after a release or a lapse): an inconsistent probe may be retried.
      if (enabling_client_ != c.client || now_ns_ - last_keepalive_ns_ > cfg_.keepalive_timeout.count())
        gravity_.new_enabling_session();
      enabling_client_ = c.client;
      last_keepalive_ns_ = now_ns_;
      reply(c, true, "");
      return;
    case CommandKind::release:
      if (c.client == enabling_client_) {
        enabling_client_ = 0;
        gravity_.new_enabling_session();
        if (mode_ == Mode::teach) enter(Mode::hold, "enabling device released");
      }
      reply(c, true, "");
      return;
    case CommandKind::estop:  // also request_estop(), which no queue can delay
      estop_ = true;
      reply(c, true, "");
      return;
    case CommandKind::reset:
      if (mode_ != Mode::fault) {
        reply(c, false, "not in fault");
        return;
      }
      estop_ = false;
      faults_.acknowledge_estop();
      if ((faults_.present() & ~static_cast<std::uint32_t>(kFaultDrive)) == 0 && (faults_.present() & kFaultDrive)) {
        // Drive faults are cleared by a CiA 402 fault reset; the reply waits for the drives.
        resetting_ = true;
        reset_cmd_ = c;
        reset_started_ns_ = now_ns_;
        return;
      }
      request_mode(Mode::disabled, &c);
      return;
    case CommandKind::set_k:
      if (!(c.value > 0.0 && c.value <= 1.0)) {
        reply(c, false, "k must be in (0, 1]");
        return;
      }
      teach_.k = c.value;
      reply(c, true, "");
      return;
    case CommandKind::set_speed_scale:
      if (!(c.value > 0.0 && c.value <= 1.0)) {
        reply(c, false, "speed scale must be in (0, 1]");
        return;
      }
      teach_.speed_limit_scale = c.value;
      reply(c, true, "");
      return;
    case CommandKind::set_static_friction:
      if (c.ivalue < 0 || c.ivalue > 2 || c.joint >= n_) {
        reply(c, false, "static friction method or joint out of range");
        return;
      }
      for (int j = 0; j < n_; ++j)
        if (c.joint < 0 || c.joint == j) teach_.static_friction[j] = static_cast<model::StaticFrictionMethod>(c.ivalue);
      reply(c, true, "");
      return;
    case CommandKind::lock_joint:
      if (c.joint < 0 || c.joint >= n_) {
        reply(c, false, "joint out of range");
        return;
      }
      if (mode_ == Mode::fault) {
        reply(c, false, "locks clear on fault: reset first");
        return;
      }
      if (c.ivalue) {
        locked_mask_ |= joint_bit(c.joint);
        q_hold_[c.joint] = q_[c.joint];
      } else {
        locked_mask_ &= ~joint_bit(c.joint);
      }
      reply(c, true, "");
      return;
    case CommandKind::capture_pose: reply(c, true, ""); return;
    case CommandKind::play:
    case CommandKind::identify: {
      JointTrajectory* t = c.trajectory;
      if (t == nullptr) {
        reply(c, false, "no trajectory");
        return;
      }
      if (mode_ != Mode::hold) {
        reply(c, false, "change to hold first", t);
        return;
      }
      if (recovery_ != 0) {
        reply(c, false, "a joint is outside its range (recovery): teach it back in first", t);
        return;
      }
      std::array<double, kJ> q0{}, dq0{}, ddq0{};
      t->sample(0.0, q0.data(), dq0.data(), ddq0.data(), n_);
      for (int j = 0; j < n_; ++j) {
        if (!(std::abs(q0[j] - q_[j]) <= cfg_.trajectory_start_tolerance_rad)) {
          reply(c, false, "the trajectory does not start at the current pose", t);
          return;
        }
      }
      JointTrajectory* old = trajectory_;
      trajectory_ = t;
      traj_t_s_ = 0.0;
      enter(c.kind == CommandKind::play ? Mode::playback : Mode::identify, c.kind == CommandKind::play ? "play" : "identify");
      reply(c, true, "", old);
      return;
    }
  }
}

// Computed torque to q_hold, moving at dq_hold on every joint (the gravity probe) or still.
void ControlCycle::hold_law(const model::VecJ& q_hold, double dq_hold_rad_s, model::VecJ& tau) noexcept {
  const double wn = kTwoPi * cfg_.hold_bandwidth_Hz, z = cfg_.hold_damping_ratio;
  model::mass_matrix(*model_, ws_, q_);
  const model::VecJ a = wn * wn * (q_hold - q_) - 2.0 * z * wn * (dq_.array() - dq_hold_rad_s).matrix();
  tau = ws_.M * a;
  model::gravity_torque(*model_, ws_, q_);
  tau += ws_.tau;
}

// Computed torque for the locked subset given the free joints' motion (cycle.hpp): writes
// only the locked joints' rows of tau.
void ControlCycle::lock_law(model::VecJ& tau) noexcept {
  const double wn = kTwoPi * cfg_.hold_bandwidth_Hz, z = cfg_.hold_damping_ratio;
  model::VecJ a(n_);
  for (int j = 0; j < n_; ++j)
    a[j] = (locked_mask_ & joint_bit(j)) ? wn * wn * (q_hold_[j] - q_[j]) - 2.0 * z * wn * dq_[j] : ddq_est_[j];
  model::inverse_dynamics(*model_, ws_, q_, dq_, a);
  for (int j = 0; j < n_; ++j)
    if (locked_mask_ & joint_bit(j)) tau[j] = ws_.tau[j];
}

// Joints in recovery in teach (cycle.hpp): they can only be moved back towards their range.
void ControlCycle::recovery_law(model::VecJ& tau) noexcept {
  const double w_max = 0.3 / std::chrono::duration<double>(cfg_.period).count();
  model::mass_matrix(*model_, ws_, q_);
  for (int j = 0; j < n_; ++j) {
    if (!(recovery_ & joint_bit(j)) || (locked_mask_ & joint_bit(j))) continue;
    const double s = recovery_bound_[j] > model_->joint(j).pos_max_rad ? 1.0 : -1.0;  // outward
    const double v_out = s * dq_[j], p = s * (q_[j] - recovery_bound_[j]);
    model::EffectInput ei;
    ei.q_rad = q_[j];
    ei.dq_rad_s = 0.1;  // the Coulomb level, whatever the direction
    ei.temp_C = temp_[j];
    const double fc = std::abs(model_->friction(j).terms(ei, {}).coulomb_Nm);
    const double m = ws_.M(j, j);
    const double K = std::min(fc / cfg_.recovery_wall_rad, m * w_max * w_max), D = 2.0 * std::sqrt(K * m);
    const double inward_compensation = v_out < 0.0 ? teach_out_.friction_Nm[j] : 0.0;
    tau[j] = teach_out_.gravity_Nm[j] + inward_compensation + teach_out_.damping_Nm[j] -
             s * (K * std::max(p, 0.0) + D * std::max(v_out, 0.0));
  }
}

void ControlCycle::tracking_law(model::VecJ& tau) noexcept {
  std::array<double, kJ> qd{}, dqd{}, ddqd{};
  trajectory_->sample(traj_t_s_, qd.data(), dqd.data(), ddqd.data(), n_);
  reference_law(qd, dqd, ddqd, tau);
  traj_t_s_ += std::chrono::duration<double>(cfg_.period).count();
  if (traj_t_s_ > trajectory_->duration_s()) {
    event(EventKind::trajectory_done, mode_ == Mode::playback ? "playback done" : "identification done");
    enter(Mode::hold, "trajectory done");
    sensing_allowed_ = true;  // the motion's normal end, as the operator's own hold
    for (int j = 0; j < n_; ++j) q_hold_[j] = qd[j];
  }
}

// Computed torque along a reference: M (ddqd + wn^2 (qd - q) + 2 z wn (dqd - dq)) + C dq + G,
// plus the model's friction at the reference velocity, which is also the next cycle's Coulomb
// sign for the estimate (dq_ref_).
void ControlCycle::reference_law(const std::array<double, kJ>& qd, const std::array<double, kJ>& dqd,
                                 const std::array<double, kJ>& ddqd, model::VecJ& tau) noexcept {
  const double wn = kTwoPi * cfg_.hold_bandwidth_Hz, z = cfg_.hold_damping_ratio;
  model::VecJ a(n_), v(n_);
  for (int j = 0; j < n_; ++j) {
    a[j] = ddqd[j] + wn * wn * (qd[j] - q_[j]) + 2.0 * z * wn * (dqd[j] - dq_[j]);
    v[j] = dqd[j];
  }
  dq_ref_ = v;  // the next cycle's estimate reads it
  model::inverse_dynamics(*model_, ws_, q_, dq_, a);
  tau = ws_.tau;
  for (int j = 0; j < n_; ++j) {
    model::EffectInput in;
    in.q_rad = q_[j];
    in.dq_rad_s = v[j];
    in.temp_C = temp_[j];
    tau[j] += model_->friction(j).torque_Nm(in, {});
  }
}

// The sensing hold (contact.hold_dither_speed_deg_s > 0; docs/physics.md X8): every joint
// dithered about the hold pose, so that its friction slides and a push shows in the
// estimate. Only in a hold the operator asked for (enable, `mode hold`) or a motion's end: a
// hold entered as a reaction (contact, force limit, the enabling device released or its
// keepalive lost, the gravity window) stays still until the operator asks for hold again.
// Only once the gravity check has its verdict, since it weighs a still arm (a pending check
// keeps the hold still), and never during its probe (control_law()).
bool ControlCycle::sensing_hold() const noexcept {
  return sensing_allowed_ && model_->contact().hold_dither_speed_rad_s > 0.0 &&
         gravity_.verdict() != GravityVerdict::pending;
}

void ControlCycle::sensing_hold_law(model::VecJ& tau) noexcept {
  if (dither_start_ns_ < 0) dither_start_ns_ = now_ns_;
  const double t = 1e-9 * static_cast<double>(now_ns_ - dither_start_ns_);
  const model::ContactSettings& ct = model_->contact();
  // A joint held within 2a (the dither's reach) of a position limit is not dithered: it holds.
  const double reach = 2.0 * model::hold_dither_amplitude_rad(ct.hold_dither_speed_rad_s, ct.hold_dither_frequency_Hz);
  std::array<double, kJ> qd{}, dqd{}, ddqd{};
  for (int j = 0; j < n_; ++j) {
    const model::JointModel& jm = model_->joint(j);
    const bool clear = q_hold_[j] - reach > jm.pos_min_rad && q_hold_[j] + reach < jm.pos_max_rad;
    const model::MotionSample d =
        clear ? model::hold_dither(ct.hold_dither_speed_rad_s, ct.hold_dither_frequency_Hz, j, t)
              : model::MotionSample{};
    qd[j] = q_hold_[j] + d.q;
    dqd[j] = d.dq;
    ddqd[j] = d.ddq;
  }
  reference_law(qd, dqd, ddqd, tau);
}

DriveIoStatus ControlCycle::read_drives(std::int64_t deadline_ns) noexcept {
  const DriveIoStatus rs = io_.read(act_, deadline_ns);
  const double dt = std::chrono::duration<double>(cfg_.period).count();
  const double alpha = cfg_.lock_accel_cutoff_Hz > 0.0 ? 1.0 - std::exp(-kTwoPi * cfg_.lock_accel_cutoff_Hz * dt) : 0.0;
  for (int j = 0; j < n_; ++j) {
    seen_[j] = seen_[j] || act_[j].fresh;
    q_[j] = act_[j].q_rad;
    dq_[j] = act_[j].dq_rad_s;
    temp_[j] = model::friction_temperature_C(*model_, j, act_[j].temp_C, act_[j].temp_valid);
    // Low-passed derivative of dq (the lock law's feed-forward); a non-finite dq is a fault
    // and must not stay in the filter.
    const double raw = (dq_[j] - dq_prev_[j]) / dt;
    ddq_est_[j] = std::isfinite(raw) ? ddq_est_[j] + alpha * (raw - ddq_est_[j]) : 0.0;
    if (!std::isfinite(ddq_est_[j])) ddq_est_[j] = 0.0;
    dq_prev_[j] = std::isfinite(dq_[j]) ? dq_[j] : 0.0;
  }
  return rs;
}

void ControlCycle::count_overruns(std::int64_t missed) noexcept {
  if (missed <= 0) return;
  ++overruns_;
  missed_total_ += static_cast<std::uint64_t>(missed);
  event(EventKind::overrun, "deadlines missed", static_cast<std::uint32_t>(missed));
}

void ControlCycle::take_commands() noexcept {
  flush_orphans();
  Command c;
  while (commands_.pop(c)) handle(c);
  // After the commands: a reset in this batch cannot swallow an estop that came with it.
  if (estop_request_.exchange(false, std::memory_order_acq_rel)) estop_ = true;
  if (LoadedModel* next = model_exchange_.take()) adopt_model(next);
}

void ControlCycle::check_keepalive() noexcept {
  if (mode_ != Mode::teach || now_ns_ - last_keepalive_ns_ <= cfg_.keepalive_timeout.count()) return;
  event(EventKind::keepalive_lost, "enabling keepalive lost: hold");
  enabling_client_ = 0;
  enter(Mode::hold, "enabling keepalive lost");
}

// Recovery (modes.hpp): with torque off, every joint outside its range is in recovery, its
// bound where it rests; with torque on, the bound follows the joint only inwards, and the
// recovery ends once the joint is inside its range.
void ControlCycle::update_recovery() noexcept {
  const bool on = torque_on(mode_);
  for (int j = 0; j < n_; ++j) {
    const model::JointModel& jm = model_->joint(j);
    const double q = q_[j];
    if (!std::isfinite(q)) continue;
    const bool outside = q < jm.pos_min_rad || q > jm.pos_max_rad;
    const JointMask bit = joint_bit(j);
    // In teach the recovery ends only where the teach law's wall no longer acts: handing a
    // joint to the wall inside its zone would kick it inwards with the full wall torque.
    const bool in_wall = mode_ == Mode::teach && (recovery_ & bit) && teach_out_.limit_Nm[j] != 0.0;
    if (!outside && !in_wall) {
      // Back in range: teach goes on from the torque the recovery law commanded, no jump.
      if ((recovery_ & bit) && mode_ == Mode::teach && shaper_.primed) shaper_.tau_Nm[j] = tau_[j];
      recovery_ &= ~bit;
    } else if (!on) {
      recovery_ |= bit;
      recovery_bound_[j] = q;
    } else if (recovery_ & bit) {
      recovery_bound_[j] = q > jm.pos_max_rad ? std::min(recovery_bound_[j], q) : std::max(recovery_bound_[j], q);
    }
  }
}

// External torque from the measured currents (model/external_torque.hpp; it is meaningful
// while the drives hold the arm: brakes and disabled drives are external torques too), and
// the flange wrench that explains it (model/wrench.hpp). The observer starts afresh in every
// mode.
void ControlCycle::estimate_external() noexcept {
  if (mode_ != observer_mode_) observer_.reset();
  observer_mode_ = mode_;
  for (int j = 0; j < n_; ++j) {
    ext_in_.q_rad[j] = act_[j].q_rad;
    ext_in_.dq_rad_s[j] = act_[j].dq_rad_s;
    ext_in_.tau_motor_Nm[j] = model::motor_torque_from_current_Nm(*model_, j, act_[j].current_A);
    ext_in_.temp_C[j] = temp_[j];
  }
  // The reference velocity the tracking law commanded for the interval just measured: the
  // Coulomb sign where a stuck joint's measured velocity gives none (external_torque.hpp).
  const bool tracking = mode_ == Mode::playback || mode_ == Mode::identify || dithering();  // or the sensing hold
  ext_in_.dq_ref_rad_s.resize(tracking ? n_ : 0);  // fixed capacity: no allocation
  if (tracking) ext_in_.dq_ref_rad_s = dq_ref_;
  observer_.update(*model_, ext_in_, cfg_.period, ext_est_, &ext_detect_);
  model::wrench_map(*model_, wrench_ws_, ext_in_.q_rad, model::WrenchPoint::flange, wrench_settings_, wrench_map_);
  model::apply_wrench_map(wrench_map_, ext_est_.tau_ext_Nm, ext_est_.band_Nm, wrench_);
  model::apply_wrench_map(wrench_map_, ext_detect_.tau_ext_Nm, ext_detect_.band_Nm, wrench_detect_);
}

// Contact detection (daemon/contact_check.hpp) in playback, identify and teach: the motion
// stops in hold this very cycle, with a contact event carrying the estimate.
void ControlCycle::check_contact() noexcept {
  if (!cfg_.contact_detection || (mode_ != Mode::playback && mode_ != Mode::identify && mode_ != Mode::teach)) {
    contact_confirm_.reset();
    return;
  }
  const ContactReport r = judge_contact(*model_, mode_, ext_detect_, wrench_detect_, &wrench_);
  bool fresh = true;
  for (int j = 0; j < n_; ++j) fresh = fresh && act_[j].fresh;
  if (!contact_confirm_.update(r, fresh)) return;
  contact_confirm_.reset();
  contact_ = r;
  contact_cycle_ = cycle_;
  const std::string_view why = r.kind == ContactKind::joint ? "contact: external joint torque beyond its threshold"
                               : r.kind == ContactKind::force ? "contact: flange force beyond its threshold"
                                                              : "force limit: flange force above contact.max_force_N";
  event(EventKind::contact, why, 0, r.joint, nullptr, nullptr, &contact_);
  enter(Mode::hold, r.kind == ContactKind::force_limit ? "force limit" : "contact");
}

void ControlCycle::control_law() noexcept {
  switch (mode_) {
    case Mode::disabled:
    case Mode::fault: tau_.setZero(); break;
    case Mode::hold:
      if (gravity_.probing()) {
        dither_start_ns_ = -1;
        probe_target_ = (q_hold_.array() + gravity_.probe_offset_rad()).matrix();
        hold_law(probe_target_, gravity_.probe_velocity_rad_s(), tau_);
      } else if (sensing_hold()) {
        sensing_hold_law(tau_);
      } else {
        dither_start_ns_ = -1;
        hold_law(q_hold_, 0.0, tau_);
      }
      break;
    case Mode::teach: {
      model::TeachInput in;
      in.q_rad = q_;
      in.dq_rad_s = dq_;
      in.temp_C = temp_;
      in.t = std::chrono::nanoseconds(now_ns_ - teach_start_ns_);
      model::teach_torque(*model_, ws_, teach_, in, cfg_.period, shaper_, teach_out_);
      tau_ = teach_out_.tau_Nm;
      if (recovery_ != 0) recovery_law(tau_);
      if (locked_mask_ != 0) lock_law(tau_);
      break;
    }
    case Mode::playback:
    case Mode::identify: tracking_law(tau_); break;
  }
}

// Saturation at Kt * I_peak; a non-finite command stays non-finite here, for the monitor.
void ControlCycle::clamp_torque() noexcept {
  for (int j = 0; j < n_; ++j) {
    const model::JointModel& jm = model_->joint(j);
    const double peak = jm.kt_joint_Nm_per_A * jm.peak_current_A;
    if (std::isfinite(tau_[j])) tau_[j] = std::clamp(tau_[j], -peak, peak);
  }
}

void ControlCycle::supervise(const DriveIoStatus& rs, std::int64_t missed) noexcept {
  FaultInputs in;
  in.mode = mode_;
  in.now_ns = now_ns_;
  in.enable_started_ns = enable_started_ns_;
  in.act = &act_;
  in.tau_cmd_Nm = &tau_;
  in.missed_deadlines = missed;
  in.bus_error = rs.bus_error;
  in.buses_down = rs.buses_down;
  in.bus_down_reason = rs.down_reason;
  in.estop = estop_;
  in.recovery = recovery_;
  in.recovery_bound_rad = &recovery_bound_;
  if (!faults_.evaluate(in)) return;
  const bool emcy = faults_.has_emcy();
  const std::string_view why = faults_.present_reason().empty() ? std::string_view("fault") : faults_.present_reason();
  event(EventKind::fault, emcy ? "drive EMCY" : why, faults_.present(), faults_.blamed_joint(),
        emcy ? &faults_.fault_emcy() : nullptr);
  enter(Mode::fault, emcy ? "drive EMCY" : "fault");
}

// The gravity check (gravity_check.hpp) on this cycle's measurement, in hold only; one event
// when it finds the model inconsistent (again only after the arm moved or left hold).
void ControlCycle::check_gravity() noexcept {
  const bool was_probing = gravity_.probing();
  // The sensing hold's dither (sensing_hold()) keeps the arm within 2a of the pose the check
  // weighed still: its verdict stands while the dither runs (on the motion the check would
  // restart and pend, which would stop the dither it let start).
  if (!dithering()) gravity_.update(mode_ == Mode::hold, act_, temp_, ws_);
  // The probe is over: hold where the arm came to rest (friction leaves it a fraction of a
  // degree off the start), so that teach starts without the hold law's spring torque.
  if (was_probing && !gravity_.probing() && mode_ == Mode::hold) q_hold_ = q_;
  const GravityVerdict v = gravity_.verdict();
  if (v == GravityVerdict::pending) gravity_reported_ = false;
  if (v != GravityVerdict::inconsistent || gravity_reported_) return;
  gravity_reported_ = true;
  gravity_event(kGravityInconsistentReason);
}

// (GC3, gravity_check.hpp) In teach, a joint the probe could not verify leaves the pose range
// where its gravity stays below what the probe tells: hold this very cycle, and the next
// teach request probes where the arm now is.
void ControlCycle::check_gravity_window() noexcept {
  if (mode_ != Mode::teach) return;
  const int j = gravity_.outside_window(act_);
  if (j < 0) return;
  gravity_.forget_probe();
  event(EventKind::gravity_check, kGravityWindowReason, 0, j);
  enter(Mode::hold, "gravity window");
}

void ControlCycle::gravity_event(std::string_view reason) noexcept {
  event(EventKind::gravity_check, reason, 0, gravity_.report().joint, nullptr, &gravity_.report());
}

void ControlCycle::progress_reset() noexcept {
  if (!resetting_) return;
  const std::uint32_t present = faults_.present();
  if (mode_ != Mode::fault || present == 0) {
    resetting_ = false;
    request_mode(Mode::disabled, &reset_cmd_);
  } else if ((present & ~static_cast<std::uint32_t>(kFaultDrive)) != 0 ||
             now_ns_ - reset_started_ns_ > cfg_.enable_timeout.count()) {
    resetting_ = false;
    reply(reset_cmd_, false, "the drives stay in fault after a fault reset");
  }
}

// What goes to the drives: the law's torque only in a torque mode, and never a non-finite one.
PowerRequest ControlCycle::output_for_mode() noexcept {
  PowerRequest power = PowerRequest::enable;
  if (mode_ == Mode::disabled) power = PowerRequest::disable;
  if (mode_ == Mode::fault) power = resetting_ ? PowerRequest::fault_reset : PowerRequest::quick_stop;
  const bool on = power == PowerRequest::enable;
  for (int j = 0; j < n_; ++j) tau_out_[j] = on && std::isfinite(tau_[j]) ? tau_[j] : 0.0;
  return power;
}

void ControlCycle::step(std::int64_t now_ns, std::int64_t deadline_ns, std::int64_t missed) noexcept {
  now_ns_ = now_ns;
  ++cycle_;
  const DriveIoStatus rs = read_drives(deadline_ns);
  count_overruns(missed);
  drive_events();
  take_commands();
  check_keepalive();
  update_recovery();
  estimate_external();
  check_contact();
  check_gravity_window();
  control_law();
  clamp_torque();
  supervise(rs, missed);
  check_gravity();
  progress_reset();
  const PowerRequest power = output_for_mode();
  io_.write(tau_out_, power);
  publish(now_ns);
}

// A reload's model (daemon/reload.hpp), taken only in disabled or hold; the replaced one goes
// back to the reloading thread, which frees it.
void ControlCycle::adopt_model(LoadedModel* next) noexcept {
  if (mode_ != Mode::disabled && mode_ != Mode::hold) {
    model_exchange_.answer(ModelExchange::Outcome::refused_mode, next);
    return;
  }
  LoadedModel* replaced = loaded_;
  loaded_ = next;
  model_ = &next->model;
  faults_.set_model(*model_);
  gravity_.set_model(*model_);
  observer_.rebind(*model_);
  set_contact_confirmation();
  teach_ = next->teach;
  model_exchange_.answer(ModelExchange::Outcome::accepted, replaced);
}

void ControlCycle::publish(std::int64_t now_ns) noexcept {
  TelemetrySample& s = sample_;
  s.seq = cycle_;
  s.t_ns = now_ns;
  s.mode = mode_;
  s.joints = static_cast<std::uint8_t>(n_);
  s.fault = faults_.latched();
  for (int i = 0; i < 6; ++i) {
    s.wrench_est[static_cast<std::size_t>(i)] = wrench_.wrench[i];
    s.wrench_band[static_cast<std::size_t>(i)] = wrench_.band[i];
  }
  s.wrench_condition = wrench_.condition;
  // Model current for the live table: rigid body at zero acceleration + friction.
  model::inverse_dynamics(*model_, ws_, q_, dq_, model::VecJ::Zero(n_));
  for (int j = 0; j < n_; ++j) {
    const JointActual& a = act_[j];
    s.q[j] = a.q_rad;
    s.dq[j] = a.dq_rad_s;
    s.current_A[j] = a.current_A;
    s.temp_C[j] = a.temp_C;
    s.tau_cmd_Nm[j] = tau_out_[j];
    s.tau_ext_est_Nm[j] = ext_est_.tau_ext_Nm[j];
    s.tau_ext_band_Nm[j] = ext_est_.band_Nm[j];
    model::EffectInput in;
    in.q_rad = a.q_rad;
    in.dq_rad_s = a.dq_rad_s;
    in.temp_C = temp_[j];
    // Friction is indeterminate at rest: the display uses a smooth Coulomb sign (tanh over
    // ~0.5 deg/s) instead of letting velocity noise flip the model current by +-fc.
    const model::JointFriction::Terms ft = model_->friction(j).terms(in, {});
    const double friction = ft.coulomb_Nm * model::sigmoid_sign(a.dq_rad_s, 200.0) + ft.viscous_Nm + ft.other_Nm;
    s.current_model_A[j] = model_->friction(j).current_from_torque_A(ws_.tau[j] + friction);
    std::uint16_t f = 0;
    if (a.fresh) f |= kJointFresh;
    if (locked_mask_ & joint_bit(j)) f |= kJointLocked;
    if (recovery_ & joint_bit(j)) f |= kJointRecovery;
    if (a.enabled) f |= kJointEnabled;
    if (a.fault) f |= kJointDriveFault;
    if (mode_ == Mode::teach) f |= static_cast<std::uint16_t>(teach_out_.flags[j] << 8);
    s.flags[j] = f;
    s.drive_state[j] = a.state;
  }
  telemetry_.push(s);  // drops are counted by the ring; the recorder reports them

  Status& st = snapshot_;
  st.last = s;
  st.fault_causes = faults_.present();
  st.fault_latched = faults_.latched();
  st.fault_reason = faults_.present_reason();
  st.fault_emcy = faults_.fault_emcy();
  st.enabling_client = enabling_client_;
  st.last_keepalive_ns = last_keepalive_ns_;
  st.k = teach_.k;
  st.speed_scale = teach_.speed_limit_scale;
  st.locked_mask = locked_mask_;
  st.sensing_hold = dithering();
  st.recovery_mask = recovery_;
  for (int j = 0; j < n_; ++j) {
    st.static_friction[j] = static_cast<std::uint8_t>(teach_.static_friction[j]);
    st.pos_min_rad[j] = model_->joint(j).pos_min_rad;
    st.pos_max_rad[j] = model_->joint(j).pos_max_rad;
    st.consecutive_missed[j] = act_[j].missed;
  }
  st.gravity = gravity_.report();
  st.contact = contact_;
  st.contact_cycle = contact_cycle_;
  st.trajectory_t_s = traj_t_s_;
  st.trajectory_duration_s = trajectory_ ? trajectory_->duration_s() : 0.0;
  st.rt_ok = rt_ok_;
  st.overruns = overruns_;
  st.missed_deadlines = missed_total_;
  status_.store(st);
}

}  // namespace ff::daemon
