#include "daemon/master_drive_io.hpp"

#include <bit>
#include <cmath>
#include <thread>

namespace ff::daemon {

namespace dr = drivers;
using dr::cia402::State;

MasterDriveIo::MasterDriveIo(std::unique_ptr<dr::Master> master, std::uint32_t temp_valid_cycles)
    : master_(std::move(master)),
      n_(static_cast<int>(master_->drive_count())),
      temp_valid_cycles_(temp_valid_cycles) {  // since_temp_: never (no temperature yet)
  for (std::size_t b = 0; b < master_->bus_count(); ++b)
    down_text_.push_back("bus_down: " + std::string(master_->bus(b).name()) + " is down");
}

DriveIoStatus MasterDriveIo::read(std::array<JointActual, kJ>& out, std::int64_t deadline_ns) noexcept {
  // Clock is steady_clock = CLOCK_MONOTONIC, the clock deadline_ns is given in.
  const dr::Clock::time_point deadline{std::chrono::duration_cast<dr::Clock::duration>(std::chrono::nanoseconds(deadline_ns))};
  last_ = master_->collect(actuals_, deadline);
  for (int j = 0; j < n_; ++j) {
    const auto i = static_cast<std::size_t>(j);
    const dr::DriveActual& a = actuals_.drive[i];
    JointActual& o = out[i];
    o.q_rad = a.q_rad;
    o.dq_rad_s = a.dq_rad_s;
    o.current_A = a.i_A;
    o.temp_C = a.temp_C;
    since_temp_[i].tick(a.temp_fresh);
    o.temp_valid = since_temp_[i].within(temp_valid_cycles_);
    // The drive layer's one rule for missed data (drivers::counts_as_missed): the master's
    // comm_lost and the cycle's data_lost act on the same count.
    o.fresh = !dr::counts_as_missed(a.freshness);
    o.missed = a.age_cycles;
    o.enabled = a.state == State::OperationEnabled;
    o.fault = a.state == State::Fault || a.state == State::FaultReactionActive;
    o.state = static_cast<std::uint8_t>(a.state);
  }
  DriveIoStatus st;
  st.bus_error = last_ == dr::CycleResult::BusError;
  st.buses_down = master_->buses_down();
  if (st.buses_down != 0) st.down_reason = down_text_[static_cast<std::size_t>(std::countr_zero(st.buses_down))];
  return st;
}

DriveIoStatus MasterDriveIo::write(const std::array<double, kJ>& tau_Nm, PowerRequest power) noexcept {
  switch (power) {
    case PowerRequest::disable: master_->set_power(dr::Power::disable); break;
    case PowerRequest::enable: master_->set_power(dr::Power::enable); break;
    case PowerRequest::quick_stop: master_->set_power(dr::Power::quick_stop); break;
    case PowerRequest::fault_reset: master_->set_power(dr::Power::fault_reset); break;
  }
  for (int j = 0; j < n_; ++j) {
    const double t = tau_Nm[static_cast<std::size_t>(j)];
    targets_.drive[static_cast<std::size_t>(j)].tau_Nm = std::isfinite(t) ? t : 0.0;
  }
  DriveIoStatus st;
  st.bus_error = master_->send_targets(targets_) == dr::CycleResult::BusError;
  return st;
}

// CiA 402 object 0x603F: the error code of the drive's last fault (the code of its EMCY).
constexpr std::uint16_t kErrorCodeObject = 0x603F;

std::vector<StartupFault> MasterDriveIo::clear_startup_faults(std::chrono::milliseconds timeout) {
  std::vector<StartupFault> found;
  for (int j = 0; j < n_; ++j) {
    const auto i = static_cast<std::size_t>(j);
    const State s = master_->power_state(i);
    if (s != State::Fault && s != State::FaultReactionActive) continue;
    StartupFault f;
    f.joint = j;
    f.node = master_->drive_config(i).node_id;
    std::uint32_t code = 0;
    std::string err;
    f.known = master_->sdo_read(i, kErrorCodeObject, 0, code, err);
    f.code = static_cast<std::uint16_t>(code);
    f.action = startup_fault_action(f.code, f.known);
    if (f.action == StartupFaultAction::reset_to_disabled) master_->set_power(i, dr::Power::fault_reset);
    found.push_back(f);
  }
  // Cycle at the period (as Master::startup does) until every drive to reset is in Switch on
  // disabled; the others get disable (a drive in Fault keeps its fault under disable).
  const auto period = master_->config().period;
  const auto until = dr::Clock::now() + timeout;
  dr::Targets zero{};
  dr::Actuals act{};
  auto next = dr::Clock::now();
  bool pending = false;
  for (const StartupFault& f : found) pending = pending || f.action == StartupFaultAction::reset_to_disabled;
  while (pending && dr::Clock::now() < until) {
    next += period;
    if (master_->config().sync_last) std::this_thread::sleep_until(next - period);  // collect() does not wait
    (void)master_->cycle(zero, act, next - period / 4);
    pending = false;
    for (StartupFault& f : found) {
      if (f.action != StartupFaultAction::reset_to_disabled) continue;
      const dr::DriveActual& a = act.drive[static_cast<std::size_t>(f.joint)];
      f.cleared = f.cleared || (a.freshness == dr::Freshness::Fresh && a.state == State::SwitchOnDisabled);
      if (!f.cleared) pending = true;
    }
    std::this_thread::sleep_until(next);
  }
  master_->set_power(dr::Power::disable);
  return found;
}

DriveEvent to_drive_event(const dr::MasterEvent& e) noexcept {
  namespace co = dr::canopen;
  DriveEvent d;
  d.joint = e.drive;
  d.node = e.node;
  d.code = e.code;
  switch (e.kind) {
    case dr::MasterEvent::Kind::Emcy: {
      const co::CodeEntry& c = co::emcy_entry(e.code);
      d.kind = DriveEventKind::emcy;
      d.error_register = e.error_register;
      d.vendor = e.vendor;
      d.name = c.name;
      d.text = c.text;
      break;
    }
    case dr::MasterEvent::Kind::Heartbeat: {
      const co::CodeEntry* c = co::find_code(co::kHeartbeatStates, e.code);
      d.kind = DriveEventKind::nmt;
      d.name = c ? c->name : "unknown";
      d.text = c ? c->text : "Unknown NMT state";
      break;
    }
    case dr::MasterEvent::Kind::StateChange:
      // Only entries into a fault: status shows the state every cycle.
      for (const auto& s : dr::cia402::kStates)
        if (static_cast<std::uint16_t>(s.state) == e.code && (s.state == State::Fault || s.state == State::FaultReactionActive)) {
          d.kind = DriveEventKind::state;
          d.name = s.name;
          d.text = s.text;
        }
      break;
    case dr::MasterEvent::Kind::CommLost:
    case dr::MasterEvent::Kind::CommRestored: {
      // After MasterConfig::stop_after_missed missed cycles (counts_as_missed): forcefreed sets
      // it to --max-missed, and JointActual::missed is the same count, so this reports what
      // the cycle's data_lost supervision acts on.
      const bool lost = e.kind == dr::MasterEvent::Kind::CommLost;
      d.kind = DriveEventKind::comm;
      d.code = lost ? 1 : 0;
      d.name = lost ? "comm_lost" : "comm_restored";
      d.text = lost ? "No data from the drive for the configured number of cycles" : "Data from the drive again";
      break;
    }
  }
  return d;
}

bool MasterDriveIo::pop_event(DriveEvent& out) noexcept {
  dr::MasterEvent e;
  while (master_->pop_event(e)) {
    if (e.drive >= n_) continue;
    out = to_drive_event(e);
    if (out.kind != DriveEventKind::none) return true;
  }
  return false;
}

bool drive_configs_from_description(const model::RobotDescription& robot, std::size_t bus_count,
                                    std::vector<dr::DriveConfig>& out, std::string& error) {
  out.clear();
  const std::size_t n = robot.joints.size();
  if (n == 0 || n > static_cast<std::size_t>(kJ) || n > dr::kMaxDrives) {
    error = "robot '" + robot.name + "': " + std::to_string(n) + " joints, the drive layer takes 1.." + std::to_string(kJ);
    return false;
  }
  if (bus_count == 0) {
    error = "no bus";
    return false;
  }
  for (std::size_t j = 0; j < n; ++j) {
    const model::JointDescription& jd = robot.joints[j];
    const std::string who = "joint " + std::to_string(j + 1) + (jd.name.empty() ? "" : " (" + jd.name + ")");
    if (jd.node_id < 1 || jd.node_id > 127) {
      error = who + ": drive node_id " + std::to_string(jd.node_id) + " is not a CANopen node id 1..127";
      return false;
    }
    dr::DriveConfig d;
    d.name = jd.name.empty() ? "J" + std::to_string(j + 1) : jd.name;
    d.node_id = static_cast<std::uint8_t>(jd.node_id);
    d.bus_index = static_cast<std::uint8_t>(dr::joint_bus_index(j, n, bus_count));
    d.scaling = {jd.encoder_counts_per_rev, jd.gear_ratio, jd.polarity, jd.kt_joint_Nm_per_A, jd.rated_current_A};
    std::string e;
    if (!dr::cia402::Scaling::make(d.scaling, e)) {
      error = who + ": drive: " + e;
      return false;
    }
    d.mode = dr::cia402::Mode::CyclicSyncTorque;
    d.pdos = dr::default_pdos(d.mode);
    for (const auto& o : out) {
      if (o.bus_index == d.bus_index && o.node_id == d.node_id) {
        error = who + ": node_id " + std::to_string(d.node_id) + " already used by " + o.name + " on the same bus";
        return false;
      }
    }
    out.push_back(std::move(d));
  }
  return true;
}

std::unique_ptr<MasterDriveIo> make_master_drive_io(const model::RobotDescription& robot, std::string_view bus_name,
                                                    std::string& error) {
  return make_master_drive_io(robot, bus_name, MasterDriveIoOptions{}, error);
}

std::unique_ptr<MasterDriveIo> make_master_drive_io(const model::RobotDescription& robot, std::string_view bus_name,
                                                    const MasterDriveIoOptions& options, std::string& error) {
  const bool sim = bus_name.starts_with("sim:");
  if (!sim && !bus_name.starts_with("socketcan:")) {
    error = "bus '" + std::string(bus_name) + "': expected socketcan:IFACE[,IFACE...] or sim:NAME";
    return nullptr;
  }
  dr::BusOptions bo;
  if (sim) bo.bitrate_bps = options.sim_bitrate_bps;
  std::string e;
  auto buses = dr::open_buses(bus_name, bo, e);
  if (buses.empty()) {
    error = "bus '" + std::string(bus_name) + "': " + e;
    return nullptr;
  }
  std::vector<dr::DriveConfig> drives;
  if (!drive_configs_from_description(robot, buses.size(), drives, error)) return nullptr;
  std::vector<dr::BusConfig> bcfg(buses.size());
  for (auto& b : bcfg) b.bitrate_bps = sim ? options.sim_bitrate_bps : options.bitrate_bps;
  auto master = dr::Master::configure(std::move(buses), std::move(bcfg), options.master, std::move(drives), e);
  if (!master) {
    error = "master: " + e;
    return nullptr;
  }
  return std::make_unique<MasterDriveIo>(std::move(master), options.temp_valid_cycles);
}

}  // namespace ff::daemon
