#include "daemon/cycle.hpp"

#include "model/rnea.hpp"

#include <algorithm>
#include <cmath>

namespace ff::daemon {
namespace {
constexpr double kTwoPi = 6.28318530717958647692;
}

ControlCycle::ControlCycle(const model::Model& model, DriveIo& io, const CycleConfig& config, bool rt_ok)
    : model_(&model), io_(io), cfg_(config), rt_ok_(rt_ok), n_(model.joints()), ws_(model) {
  q_ = model::VecJ::Zero(n_);
  dq_ = model::VecJ::Zero(n_);
  temp_ = model::VecJ::Zero(n_);
  q_hold_ = model::VecJ::Zero(n_);
  tau_ = model::VecJ::Zero(n_);
  teach_ = model::TeachSettings::from_model(model);
  teach_out_.tau_Nm = model::VecJ::Zero(n_);
}

ControlCycle::~ControlCycle() {
  delete trajectory_;
  delete loaded_;
}

// Every drive has answered at least once, has not been silent for long, and has no fault:
// one late or missing cycle on a loaded bus does not refuse an enable.
bool ControlCycle::drives_ready() const noexcept {
  for (int j = 0; j < n_; ++j)
    if (!seen_[j] || act_[j].missed >= cfg_.max_missed_cycles || act_[j].fault) return false;
  return true;
}

void ControlCycle::reply(const Command& c, bool ok, std::string_view reason, JointTrajectory* retired) noexcept {
  CommandReply r;
  r.seq = c.seq;
  r.ok = ok;
  r.reason = reason;
  r.retired = retired;
  for (int j = 0; j < n_; ++j) r.q[j] = q_[j];
  replies_.push(r);  // a full ring means the server is gone: the cycle goes on
}

void ControlCycle::event(EventKind k, std::string_view reason, std::uint32_t code, int joint,
                         const DriveEvent* drive) noexcept {
  Event e;
  e.kind = k;
  e.cycle = cycle_;
  e.t_ns = now_ns_;
  e.from = e.to = mode_;
  e.code = code;
  e.joint = joint;
  e.reason = reason;
  if (drive) e.drive = *drive;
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

// Every drive event into the ring; remembers the first EMCY with an error for supervision.
void ControlCycle::drive_events() noexcept {
  cycle_emcy_ = DriveEvent{};
  emcy_trip_ = false;
  DriveEvent d;
  for (int k = 0; k < kDriveEventsPerCycle && io_.pop_event(d); ++k) {
    event(EventKind::drive_event, drive_event_reason(d.kind), d.code, d.joint, &d);
    if (d.kind != DriveEventKind::emcy || d.code == 0x0000 || cycle_emcy_.kind != DriveEventKind::none) continue;
    cycle_emcy_ = d;
    emcy_trip_ = mode_ != Mode::disabled && mode_ != Mode::fault;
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
  e.code = fault_latched_;
  if (to == Mode::fault) e.drive = fault_emcy_;
  events_.push(e);
  const Mode from = mode_;
  mode_ = to;
  switch (to) {
    case Mode::hold: q_hold_ = q_; break;
    case Mode::teach:
      // No jump on entry: the shaper starts from the torque the hold law was commanding.
      shaper_.tau_Nm = tau_;
      shaper_.primed = (from == Mode::hold);
      teach_start_ns_ = now_ns_;
      break;
    case Mode::disabled: enable_started_ns_ = 0; break;
    default: break;
  }
  if (from == Mode::disabled && to == Mode::hold) enable_started_ns_ = now_ns_;
}

void ControlCycle::request_mode(Mode to, const Command* c) noexcept {
  TransitionConditions tc;
  tc.drives_ready = drives_ready();
  tc.rt_ok = rt_ok_;
  tc.enabling_held = enabling_client_ != 0 && now_ns_ - last_keepalive_ns_ <= cfg_.keepalive_timeout.count();
  tc.has_path = trajectory_ != nullptr;
  tc.fault_cause_gone = fault_present_ == 0;
  const TransitionResult r = check_transition(mode_, to, tc);
  if (!r.allowed) {
    event(EventKind::refused, r.reason);
    if (c) reply(*c, false, r.reason);
    return;
  }
  if (mode_ == Mode::fault && to == Mode::disabled) {
    fault_latched_ = 0;
    fault_emcy_ = DriveEvent{};
  }
  enter(to, r.name);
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
      enabling_client_ = c.client;
      last_keepalive_ns_ = now_ns_;
      reply(c, true, "");
      return;
    case CommandKind::release:
      if (c.client == enabling_client_) {
        enabling_client_ = 0;
        if (mode_ == Mode::teach) enter(Mode::hold, "enabling device released");
      }
      reply(c, true, "");
      return;
    case CommandKind::estop:
      estop_ = true;
      reply(c, true, "");
      return;
    case CommandKind::reset:
      if (mode_ != Mode::fault) {
        reply(c, false, "not in fault");
        return;
      }
      estop_ = false;
      fault_present_ &= ~static_cast<std::uint32_t>(kFaultEstop);
      if ((fault_present_ & ~static_cast<std::uint32_t>(kFaultDrive)) == 0 && (fault_present_ & kFaultDrive)) {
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
      if (c.ivalue) {
        locked_mask_ |= static_cast<std::uint8_t>(1u << c.joint);
        q_hold_[c.joint] = q_[c.joint];
      } else {
        locked_mask_ &= static_cast<std::uint8_t>(~(1u << c.joint));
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

std::uint32_t ControlCycle::supervise(std::int64_t missed) noexcept {
  std::uint32_t causes = 0;
  fault_joint_ = -1;
  for (int j = 0; j < n_; ++j) {
    const std::uint32_t before = causes;
    const JointActual& a = act_[j];
    const model::JointModel& jm = model_->joint(j);
    if (a.fault) causes |= kFaultDrive;
    if (a.missed >= cfg_.max_missed_cycles) causes |= kFaultDataLost;
    if (!std::isfinite(a.q_rad) || !std::isfinite(a.dq_rad_s) || !std::isfinite(a.current_A)) causes |= kFaultNonFinite;
    if (a.q_rad < jm.pos_min_rad - cfg_.hard_limit_margin_rad || a.q_rad > jm.pos_max_rad + cfg_.hard_limit_margin_rad)
      causes |= kFaultHardLimit;
    if (std::abs(a.dq_rad_s) > cfg_.overspeed_ratio * jm.speed_max_rad_s) causes |= kFaultSpeed;
    if (mode_ == Mode::hold && !a.enabled && enable_started_ns_ != 0 &&
        now_ns_ - enable_started_ns_ > cfg_.enable_timeout.count())
      causes |= kFaultDrive;  // the drive did not reach Operation enabled in time
    if (causes != before && fault_joint_ < 0) fault_joint_ = j;
  }
  if (missed > cfg_.overrun_budget) causes |= kFaultOverrun;
  if (estop_) causes |= kFaultEstop;
  return causes;
}

void ControlCycle::hold_law(const model::VecJ& q_hold, model::VecJ& tau) noexcept {
  const double wn = kTwoPi * cfg_.hold_bandwidth_Hz, z = cfg_.hold_damping_ratio;
  model::mass_matrix(*model_, ws_, q_);
  const model::VecJ a = wn * wn * (q_hold - q_) - 2.0 * z * wn * dq_;
  tau = ws_.M * a;
  model::gravity_torque(*model_, ws_, q_);
  tau += ws_.tau;
}

void ControlCycle::tracking_law(model::VecJ& tau) noexcept {
  std::array<double, kJ> qd{}, dqd{}, ddqd{};
  trajectory_->sample(traj_t_s_, qd.data(), dqd.data(), ddqd.data(), n_);
  const double wn = kTwoPi * cfg_.hold_bandwidth_Hz, z = cfg_.hold_damping_ratio;
  model::VecJ a(n_), v(n_);
  for (int j = 0; j < n_; ++j) {
    a[j] = ddqd[j] + wn * wn * (qd[j] - q_[j]) + 2.0 * z * wn * (dqd[j] - dq_[j]);
    v[j] = dqd[j];
  }
  model::inverse_dynamics(*model_, ws_, q_, dq_, a);
  tau = ws_.tau;
  for (int j = 0; j < n_; ++j) {
    model::EffectInput in;
    in.q_rad = q_[j];
    in.dq_rad_s = v[j];
    in.temp_C = temp_[j];
    tau[j] += model_->friction(j).torque_Nm(in, {});
  }
  traj_t_s_ += std::chrono::duration<double>(cfg_.period).count();
  if (traj_t_s_ > trajectory_->duration_s()) {
    event(EventKind::trajectory_done, mode_ == Mode::playback ? "playback done" : "identification done");
    enter(Mode::hold, "trajectory done");
    for (int j = 0; j < n_; ++j) q_hold_[j] = qd[j];
  }
}

void ControlCycle::step(std::int64_t now_ns, std::int64_t deadline_ns, std::int64_t missed) noexcept {
  now_ns_ = now_ns;
  ++cycle_;
  const DriveIoStatus rs = io_.read(act_, deadline_ns);
  for (int j = 0; j < n_; ++j) {
    seen_[j] = seen_[j] || act_[j].fresh;
    q_[j] = act_[j].q_rad;
    dq_[j] = act_[j].dq_rad_s;
    temp_[j] = model::friction_temperature_C(*model_, j, act_[j].temp_C, act_[j].temp_valid);
  }
  if (missed > 0) {
    ++overruns_;
    missed_total_ += static_cast<std::uint64_t>(missed);
    event(EventKind::overrun, "deadlines missed", static_cast<std::uint32_t>(missed));
  }
  drive_events();

  Command c;
  while (commands_.pop(c)) handle(c);
  if (LoadedModel* next = model_exchange_.take()) adopt_model(next);

  fault_present_ = supervise(missed);
  if (rs.bus_error) fault_present_ |= kFaultBus;
  if (emcy_trip_) {
    fault_present_ |= kFaultDrive;  // for this cycle: reset needs only the drive's own fault gone
    if (fault_joint_ < 0) fault_joint_ = cycle_emcy_.joint;
  }
  if (fault_present_ != 0 && mode_ != Mode::fault) {
    fault_latched_ = fault_present_;
    fault_emcy_ = cycle_emcy_;
    const bool emcy = fault_emcy_.kind != DriveEventKind::none;
    event(EventKind::fault, emcy ? "drive EMCY" : "fault", fault_present_, fault_joint_, emcy ? &fault_emcy_ : nullptr);
    enter(Mode::fault, emcy ? "drive EMCY" : "fault");
  } else if (mode_ == Mode::fault && fault_emcy_.kind == DriveEventKind::none) {
    fault_emcy_ = cycle_emcy_;  // a late EMCY explains the fault (e.g. after the statusword)
  }
  if (mode_ == Mode::teach && now_ns_ - last_keepalive_ns_ > cfg_.keepalive_timeout.count()) {
    event(EventKind::keepalive_lost, "enabling keepalive lost: hold");
    enabling_client_ = 0;
    enter(Mode::hold, "enabling keepalive lost");
  }

  if (resetting_) {
    if (mode_ != Mode::fault || fault_present_ == 0) {
      resetting_ = false;
      request_mode(Mode::disabled, &reset_cmd_);
    } else if ((fault_present_ & ~static_cast<std::uint32_t>(kFaultDrive)) != 0 ||
               now_ns_ - reset_started_ns_ > cfg_.enable_timeout.count()) {
      resetting_ = false;
      reply(reset_cmd_, false, "the drives stay in fault after a fault reset");
    }
  }

  PowerRequest power = PowerRequest::enable;
  switch (mode_) {
    case Mode::disabled:
      tau_.setZero();
      power = PowerRequest::disable;
      break;
    case Mode::fault:
      tau_.setZero();
      power = resetting_ ? PowerRequest::fault_reset : PowerRequest::quick_stop;
      break;
    case Mode::hold: hold_law(q_hold_, tau_); break;
    case Mode::teach: {
      model::TeachInput in;
      in.q_rad = q_;
      in.dq_rad_s = dq_;
      in.temp_C = temp_;
      in.t = std::chrono::nanoseconds(now_ns_ - teach_start_ns_);
      model::teach_torque(*model_, ws_, teach_, in, cfg_.period, shaper_, teach_out_);
      tau_ = teach_out_.tau_Nm;
      if (locked_mask_ != 0) {
        model::VecJ held(n_);
        hold_law(q_hold_, held);
        for (int j = 0; j < n_; ++j)
          if (locked_mask_ & (1u << j)) tau_[j] = held[j];
      }
      break;
    }
    case Mode::playback:
    case Mode::identify: tracking_law(tau_); break;
  }
  for (int j = 0; j < n_; ++j) {
    const model::JointModel& jm = model_->joint(j);
    const double peak = jm.kt_joint_Nm_per_A * jm.peak_current_A;
    double t = std::clamp(tau_[j], -peak, peak);
    if (!std::isfinite(t)) {
      t = 0.0;
      fault_present_ |= kFaultNonFinite;
    }
    tau_out_[j] = t;
  }
  io_.write(tau_out_, power);
  publish(now_ns);
}

// A reload's model (daemon/reload.hpp): swapped between two cycles in disabled or hold, else
// handed back refused. Pointers and the trivially copyable TeachSettings only.
void ControlCycle::adopt_model(LoadedModel* next) noexcept {
  if (mode_ != Mode::disabled && mode_ != Mode::hold) {
    model_exchange_.answer(ModelExchange::Outcome::refused_mode, next);
    return;
  }
  LoadedModel* replaced = loaded_;
  loaded_ = next;
  model_ = &next->model;
  teach_ = next->teach;
  model_exchange_.answer(ModelExchange::Outcome::accepted, replaced);
}

void ControlCycle::publish(std::int64_t now_ns) noexcept {
  TelemetrySample& s = sample_;
  s.seq = cycle_;
  s.t_ns = now_ns;
  s.mode = mode_;
  s.joints = static_cast<std::uint8_t>(n_);
  s.fault = fault_latched_;
  // Model current for the live table: rigid body at zero acceleration + friction.
  model::inverse_dynamics(*model_, ws_, q_, dq_, model::VecJ::Zero(n_));
  for (int j = 0; j < n_; ++j) {
    const JointActual& a = act_[j];
    s.q[j] = a.q_rad;
    s.dq[j] = a.dq_rad_s;
    s.current_A[j] = a.current_A;
    s.temp_C[j] = a.temp_C;
    s.tau_cmd_Nm[j] = tau_out_[j];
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
    if (locked_mask_ & (1u << j)) f |= kJointLocked;
    if (a.enabled) f |= kJointEnabled;
    if (a.fault) f |= kJointDriveFault;
    if (mode_ == Mode::teach) f |= static_cast<std::uint16_t>(teach_out_.flags[j] << 8);
    s.flags[j] = f;
    s.drive_state[j] = a.state;
  }
  telemetry_.push(s);  // drops are counted by the ring; the recorder reports them

  Status& st = snapshot_;
  st.last = s;
  st.fault_causes = fault_present_;
  st.fault_latched = fault_latched_;
  st.fault_emcy = fault_emcy_;
  st.enabling_client = enabling_client_;
  st.last_keepalive_ns = last_keepalive_ns_;
  st.k = teach_.k;
  st.speed_scale = teach_.speed_limit_scale;
  st.locked_mask = locked_mask_;
  for (int j = 0; j < n_; ++j) {
    st.static_friction[j] = static_cast<std::uint8_t>(teach_.static_friction[j]);
    st.pos_min_rad[j] = model_->joint(j).pos_min_rad;
    st.pos_max_rad[j] = model_->joint(j).pos_max_rad;
    st.consecutive_missed[j] = act_[j].missed;
  }
  st.trajectory_t_s = traj_t_s_;
  st.trajectory_duration_s = trajectory_ ? trajectory_->duration_s() : 0.0;
  st.rt_ok = rt_ok_;
  st.overruns = overruns_;
  st.missed_deadlines = missed_total_;
  status_.store(st);
}

}  // namespace ff::daemon
