#include "drivers/ffsim/emulator.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <limits>
#include <numbers>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <map>
#include <thread>

#include "drivers/master.hpp"
#include "model/kinematics.hpp"

namespace ff::ffsim {
namespace {

namespace co = drivers::canopen;
using nlohmann::json;

std::string nmt_name(co::NmtState s) {
  switch (s) {
    case co::NmtState::BootUp: return "boot_up";
    case co::NmtState::Stopped: return "stopped";
    case co::NmtState::Operational: return "operational";
    case co::NmtState::PreOperational: return "pre_operational";
  }
  return "unknown";
}

json vec(const model::VecJ& v) {
  json a = json::array();
  for (int i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

json error_reply(const std::string& what) { return json{{"ok", false}, {"error", what}}; }

// The bus as the emulator reads it, without our own frames (BusOptions::receive_own makes the
// bus deliver them, in bus order): echoes of our TPDOs are counted (Emulator::Echo), every
// echo of a frame only drives send (TPDO, SDO response, EMCY, heartbeat) from one of our node
// ids is dropped here, so neither the drives nor a capture see it twice.
class EchoFilterBus final : public drivers::CanBus {
 public:
  EchoFilterBus(std::unique_ptr<drivers::CanBus> inner, Emulator::Echo& echo) : inner_(std::move(inner)), echo_(echo) {}
  drivers::SendStatus send(const can_frame& f) noexcept override { return inner_->send(f); }
  drivers::RecvStatus receive(can_frame& f, Clock::time_point deadline) noexcept override {
    for (;;) {
      const drivers::RecvStatus s = inner_->receive(f, deadline);
      if (s != drivers::RecvStatus::Ok) return s;
      const co::CobInfo info = co::classify(f.can_id);
      const bool drive_frame = info.kind == co::CobKind::Tpdo || info.kind == co::CobKind::SdoTx ||
                               info.kind == co::CobKind::Emcy || info.kind == co::CobKind::Heartbeat;
      if (!drive_frame || !echo_.ours[info.node]) return s;
      if (info.kind == co::CobKind::Tpdo) echo_.tpdo_echoed.fetch_add(1, std::memory_order_relaxed);
    }
  }
  bool set_filters(std::span<const can_filter> filters, std::string& error) override { return inner_->set_filters(filters, error); }
  drivers::BusCounters counters() const noexcept override { return inner_->counters(); }
  std::string_view name() const noexcept override { return inner_->name(); }

 private:
  std::unique_ptr<drivers::CanBus> inner_;
  Emulator::Echo& echo_;
};

}  // namespace

Emulator::Emulator(const model::Model& truth, const model::PlantOptions& options)
    : plant_(truth, options), ws_(plant_.truth()) {}

Emulator::~Emulator() {
  std::string e;
  (void)close(e);
}

std::unique_ptr<Emulator> Emulator::make(const config::PlantDescription& plant, const EmulatorOptions& options,
                                         std::string& error) {
  std::optional<model::Model> model, truth;
  std::string e;
  if (!config::build_plant(plant, model, truth, &e)) {
    error = plant.source_file + ": " + e;
    return nullptr;
  }
  if (options.period < std::chrono::microseconds(100) || options.period > std::chrono::seconds(1)) {
    error = "period must be within [100 us, 1 s]";
    return nullptr;
  }
  auto em = std::unique_ptr<Emulator>(new Emulator(*truth, plant.options));
  em->options_ = options;
  em->drive_settings_ = plant.drive;
  // The drives: configured like the controller's description says (nominal Kt, rated current,
  // encoder, gear, polarity): that is what the drive's parameters are; the truth differs behind.
  const auto& joints = plant.model.joints;
  const std::size_t n = joints.size();
  drivers::BusOptions bus_options = options.bus_options;
  bus_options.receive_own = true;  // the lockstep check reads our TPDOs back in bus order
  auto buses = drivers::open_buses(options.bus, bus_options, e);
  if (buses.empty()) {
    error = "bus '" + options.bus + "': " + e;
    return nullptr;
  }
  if (buses.size() > 32) {
    error = "bus '" + options.bus + "': at most 32 interfaces";
    return nullptr;
  }
  for (auto& b : buses) {
    em->bus_names_.emplace_back(b->name());
    em->echo_.push_back(std::make_unique<Echo>());
    b = std::make_unique<EchoFilterBus>(std::move(b), *em->echo_.back());
  }
  if (!options.capture_path.empty()) {
    em->capture_ = drivers::Capture::open(options.capture_path, e);
    if (!em->capture_) {
      error = "capture '" + options.capture_path + "': " + e;
      return nullptr;
    }
    for (auto& b : buses) {
      const std::string name(b->name());
      em->capture_->add_interface(name.starts_with("sim:") ? name.substr(4) : name);
      b = drivers::make_capturing_bus(std::move(b), *em->capture_);
    }
  }
  em->buses_ = std::move(buses);
  em->sinks_.resize(em->buses_.size());
  for (std::size_t b = 0; b < em->buses_.size(); ++b) {
    em->sinks_[b].bus = em->buses_[b].get();
    em->sinks_[b].failures = &em->send_failures_;
    em->sinks_[b].echo = em->echo_[b].get();
    em->all_buses_ |= 1U << b;
  }
  for (std::size_t j = 0; j < n; ++j) {
    const auto& jd = joints[j];
    DriveSpec s;
    s.name = jd.name.empty() ? "J" + std::to_string(j + 1) : jd.name;
    if (jd.node_id < 1 || jd.node_id > 127) {
      error = "joint " + std::to_string(j + 1) + ": drive node_id " + std::to_string(jd.node_id) + " is not 1..127";
      return nullptr;
    }
    s.node_id = static_cast<std::uint8_t>(jd.node_id);
    s.scaling = {jd.encoder_counts_per_rev, jd.gear_ratio, jd.polarity, jd.kt_joint_Nm_per_A, jd.rated_current_A};
    s.heartbeat_period_ms = plant.drive.heartbeat_period_ms;
    s.watchdog_timeout = plant.drive.watchdog_timeout;
    auto d = EmulatedDrive::make(s, e);
    if (!d) {
      error = e;
      return nullptr;
    }
    const std::size_t bus = drivers::joint_bus_index(j, n, em->buses_.size());
    for (std::size_t k = 0; k < em->drives_.size(); ++k) {
      if (em->drive_bus_[k] == bus && em->drives_[k].spec().node_id == s.node_id) {
        error = "joint " + std::to_string(j + 1) + ": node id " + std::to_string(s.node_id) + " already used by " +
                em->drives_[k].spec().name + " on " + em->bus_names_[bus];
        return nullptr;
      }
    }
    em->drives_.push_back(std::move(*d));
    em->drive_bus_.push_back(bus);
    em->echo_[bus]->ours[s.node_id] = true;
  }
  em->stale_.assign(n, 0);
  if (!options.initial_q_rad.empty()) {
    if (options.initial_q_rad.size() != n) {
      error = "initial pose: " + std::to_string(options.initial_q_rad.size()) + " values for " + std::to_string(n) + " joints";
      return nullptr;
    }
    model::VecJ q0(static_cast<int>(n));
    for (std::size_t j = 0; j < n; ++j) {
      if (!std::isfinite(options.initial_q_rad[j])) {
        error = "initial pose: joint " + std::to_string(j + 1) + " is not a finite number";
        return nullptr;
      }
      q0[static_cast<int>(j)] = options.initial_q_rad[j];
    }
    em->plant_.reset(q0);
  }
  em->meas_.resize(n);
  em->ext_tau_ = model::VecJ::Zero(static_cast<int>(n));
  em->ramps_.resize(n);
  em->releases_.resize(n);
  for (std::size_t j = 0; j < n; ++j) em->plant_.set_brake(static_cast<int>(j), true);
  em->update_measurements();
  if (!options.truth_log_path.empty() && !em->start_truth_log(options.truth_log_path, e)) {
    error = e;
    return nullptr;
  }
  return em;
}

void Emulator::boot() {
  std::lock_guard lock(mu_);
  const auto now = Clock::now();
  for (std::size_t i = 0; i < drives_.size(); ++i) drives_[i].boot(sinks_[drive_bus_[i]], now);
  last_tick_ = now;
  apply_commands();
}

void Emulator::update_measurements() {
  const model::PlantMeasurement m = plant_.measure();
  for (std::size_t j = 0; j < meas_.size(); ++j) {
    const int i = static_cast<int>(j);
    meas_[j] = {m.q_rad[i], m.dq_rad_s[i], m.current_A[i], m.temperature_C[i]};
  }
}

void Emulator::apply_commands() {
  for (std::size_t j = 0; j < drives_.size(); ++j) {
    const DriveCommand c = drives_[j].command();
    plant_.set_brake(static_cast<int>(j), c.brake);
    plant_.set_current_command(static_cast<int>(j), c.brake ? 0.0 : c.current_A);
  }
}

// (W1) of emulator.hpp "Wall", from the state at the start of the step.
void Emulator::apply_wall() {
  if (!wall_.active) return;
  const model::PlantState& s = plant_.state();
  const model::Model& m = plant_.truth();
  model::forward_kinematics(m, ws_, s.q_rad);
  const Eigen::Vector3d p = ws_.base_T_flange.translation();
  model::jacobian_at(m, ws_, p, m.joints() - 1, ws_.J);
  const Eigen::Vector3d v = ws_.J.topRows<3>() * s.dq_rad_s;
  const double d = -wall_.normal.dot(p - wall_.point_m);
  const double f = d > 0.0 ? std::max(0.0, wall_.stiffness_N_per_m * d - wall_.damping_N_s_per_m * wall_.normal.dot(v)) : 0.0;
  wall_.penetration_m = std::max(d, 0.0);
  wall_.force_N = f * wall_.normal;
  wall_.max_penetration_m = std::max(wall_.max_penetration_m, wall_.penetration_m);
  wall_.max_force_N = std::max(wall_.max_force_N, f);
  Eigen::Matrix<double, 6, 1> w = wrench_;
  w.head<3>() += wall_.force_N;
  plant_.set_external_wrench(w);
}

void Emulator::step_plant() {
  apply_commands();
  apply_wall();
  // External torques: ramps run on simulated time.
  const double t = plant_.state().t_s;
  bool any_ramp = false;
  for (std::size_t j = 0; j < ramps_.size(); ++j) {
    Ramp& r = ramps_[j];
    if (!r.active) continue;
    any_ramp = true;
    const double a = r.duration <= 0 ? 1.0 : std::clamp((t - r.t0) / r.duration, 0.0, 1.0);
    ext_tau_[static_cast<int>(j)] = r.from + a * (r.to - r.from);
    if (a >= 1.0) r.active = false;
  }
  if (any_ramp) plant_.set_external_torque(ext_tau_);
  plant_.step(std::chrono::duration_cast<std::chrono::nanoseconds>(options_.period));
  for (std::size_t j = 0; j < releases_.size(); ++j) {
    Release& r = releases_[j];
    const double dq = plant_.state().dq_rad_s[static_cast<int>(j)], t_now = plant_.state().t_s;
    if (!r.armed || (std::abs(dq) < r.until_speed_rad_s && t_now < r.t_end_s)) continue;
    r = {false, 0, 0, t_now, dq};
    ext_tau_[static_cast<int>(j)] = 0.0;
    plant_.set_external_torque(ext_tau_);
  }
  update_measurements();
  steps_.fetch_add(1, std::memory_order_relaxed);
  if (truth_log_) write_truth_row();
}

void Emulator::write_truth_row() {
  const model::PlantState& s = plant_.state();
  const int n = static_cast<int>(drives_.size());
  for (auto& r : row_) r.resize(static_cast<std::size_t>(n));
  for (int j = 0; j < n; ++j) {
    const auto u = static_cast<std::size_t>(j);
    row_[0][u] = s.q_rad[j];
    row_[1][u] = s.dq_rad_s[j];
    row_[2][u] = meas_[u].current_A;
    row_[3][u] = s.ddq_rad_s2[j];
    row_[4][u] = s.temperature_C[j];
    // What the drive commands, as torque through the nominal Kt (the drive's own view).
    const DriveCommand c = drives_[u].command();
    row_[5][u] = c.brake ? 0.0 : c.current_A * drives_[u].scaling().config().kt_joint_Nm_per_A;
    row_[6][u] = s.tau_ext_Nm[j];
  }
  log::LogRow r;
  r.t_s = s.t_s;
  r.q_rad = row_[0];
  r.dq_rad_s = row_[1];
  r.effort = row_[2];
  r.ddq_rad_s2 = row_[3];
  r.temp_C = row_[4];
  r.tau_cmd_Nm = row_[5];
  r.tau_ext_Nm = row_[6];
  r.seq = static_cast<std::int64_t>(steps_.load(std::memory_order_relaxed));
  try {
    truth_log_->write(r);
  } catch (const std::exception& ex) {
    truth_log_error_ = truth_log_path_ + ": " + ex.what();
    stop_truth_log();
  }
}

bool Emulator::start_truth_log(const std::string& path, std::string& error) {
  stop_truth_log();
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    error = "truth log '" + path + "': " + std::strerror(errno);
    return false;
  }
  log::LogColumns c;
  c.joints = static_cast<int>(drives_.size());
  c.effort_kind = log::EffortKind::current_A;
  c.ddq = c.temp = c.tau_cmd = c.tau_ext = c.seq = true;
  char rate[32];
  std::snprintf(rate, sizeof rate, "%g", 1e6 / static_cast<double>(options_.period.count()));
  std::map<std::string, std::string> meta{{"rate_hz", rate},
                                         {"source", "ffsim truth log (q, dq, ddq, temp, tau_ext: simulation truth; "
                                                    "i: measured current; tau_cmd: drive command x nominal Kt)"},
                                         {"robot", plant_.truth().name()}};
  try {
    truth_log_ = std::make_unique<log::LogWriter>(f, c, meta);
  } catch (const std::exception& ex) {
    std::fclose(f);
    error = "truth log '" + path + "': " + ex.what();
    return false;
  }
  truth_file_ = f;
  truth_log_path_ = path;
  truth_log_error_.clear();
  return true;
}

void Emulator::stop_truth_log() {
  truth_log_.reset();
  if (truth_file_ != nullptr) {
    if (std::fclose(truth_file_) != 0 && truth_log_error_.empty()) truth_log_error_ = truth_log_path_ + ": " + std::strerror(errno);
    truth_file_ = nullptr;
  }
}

bool Emulator::close(std::string& error) {
  std::lock_guard lock(mu_);
  stop_truth_log();
  bool ok = truth_log_error_.empty();
  if (!ok) error = truth_log_error_;
  if (capture_) {
    std::string e;
    buses_.clear();  // the capturing decorators tap into capture_
    sinks_.clear();
    if (!capture_->close(e)) {
      ok = false;
      error = e;
    }
    capture_.reset();
  }
  return ok;
}

void Emulator::handle(std::size_t b, const can_frame& f, Clock::time_point now) {
  const auto info = co::classify(f.can_id);
  if (info.kind == co::CobKind::Sync && (f.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG)) == 0U) {
    ++syncs_;
    const bool has_counter = f.len >= 1;
    const std::uint8_t counter = has_counter ? f.data[0] : 0;
    for (std::size_t i = 0; i < drives_.size(); ++i) {
      if (drive_bus_[i] == b) drives_[i].on_sync(counter, has_counter, meas_[i], sinks_[b], now);
    }
    check_lockstep(b);
    sync_seen_ |= 1U << b;
    if (sync_seen_ == all_buses_) {
      sync_seen_ = 0;
      step_plant();
    }
    return;
  }
  if (info.kind == co::CobKind::Rpdo) {
    // Sent before every TPDO of the last SYNC was on the bus: computed without them.
    const Echo& echo = *echo_[b];
    if (echo.tpdo_echoed.load(std::memory_order_relaxed) < echo.tpdo_sent) {
      for (std::size_t i = 0; i < drives_.size(); ++i)
        if (drive_bus_[i] == b && drives_[i].spec().node_id == info.node) stale_[i] = 1;
    }
  }
  for (std::size_t i = 0; i < drives_.size(); ++i) {
    if (drive_bus_[i] == b) drives_[i].on_frame(f, sinks_[b], now);
  }
}

void Emulator::breach(std::uint64_t& counter, const std::string& what) {
  ++counter;
  if (!lockstep_.first.empty()) return;
  char at[96];
  std::snprintf(at, sizeof at, "plant step %llu (t = %.3f s): ", static_cast<unsigned long long>(steps_.load(std::memory_order_relaxed)),
                plant_.state().t_s);
  lockstep_.first = at + what;
  std::fprintf(stderr, "ffsim: lockstep violation: %s\n", lockstep_.first.c_str());
  if (options_.strict_lockstep) failed_.store(true, std::memory_order_relaxed);
}

void Emulator::check_lockstep(std::size_t b) {
  Echo& echo = *echo_[b];
  const std::uint64_t dropped = buses_[b]->counters().dropped;
  if (dropped != echo.dropped_seen) {
    const std::uint64_t lost = dropped - echo.dropped_seen;
    echo.dropped_seen = dropped;
    // Lost echoes would never come: count from here on.
    echo.tpdo_echoed.store(echo.tpdo_sent, std::memory_order_relaxed);
    lockstep_.frames_dropped += lost - 1;
    breach(lockstep_.frames_dropped, bus_names_[b] + ": " + std::to_string(lost) + " frame(s) lost before ffsim read them");
  }
  for (std::size_t i = 0; i < drives_.size(); ++i) {
    if (drive_bus_[i] != b) continue;
    const SyncCheck c = drives_[i].sync_check();
    const bool stale = stale_[i] != 0;
    stale_[i] = 0;
    if (!c.counted) continue;
    ++lockstep_.checked;
    const std::string who = drives_[i].spec().name + " (node " + std::to_string(drives_[i].spec().node_id) + "): ";
    for (unsigned n = 0; n < 4; ++n) {
      if ((c.missing & (1U << n)) != 0U)
        breach(lockstep_.rpdo_missing, who + "no RPDO" + std::to_string(n + 1) + " since the previous SYNC (that cycle's set-point is missing)");
      if ((c.overwritten & (1U << n)) != 0U)
        breach(lockstep_.rpdo_overwritten, who + "RPDO" + std::to_string(n + 1) + " received more than once since the previous SYNC");
    }
    if (stale) breach(lockstep_.stale_inputs, who + "the master sent this period's RPDO before the TPDOs of the SYNC were on the bus (computed on an old measurement)");
  }
}

LockstepCounts Emulator::lockstep() {
  std::lock_guard lock(mu_);
  return lockstep_;
}

json Emulator::lockstep_json() const {
  return json{{"violations", lockstep_.violations()},
              {"checked", lockstep_.checked},
              {"rpdo_missing", lockstep_.rpdo_missing},
              {"rpdo_overwritten", lockstep_.rpdo_overwritten},
              {"stale_inputs", lockstep_.stale_inputs},
              {"frames_dropped", lockstep_.frames_dropped},
              {"first", lockstep_.first},
              {"strict", options_.strict_lockstep}};
}

void Emulator::housekeeping(Clock::time_point now) {
  for (std::size_t i = 0; i < drives_.size(); ++i) drives_[i].tick(meas_[i], sinks_[drive_bus_[i]], now);
  apply_commands();  // a watchdog trip engages the brake at once
  last_tick_ = now;
}

std::size_t Emulator::poll(Clock::time_point until) {
  std::size_t handled = 0;
  can_frame f{};
  const std::size_t nb = buses_.size();
  // Everything already queued on every bus, without waiting.
  auto drain_all = [&] {
    for (std::size_t b = 0; b < nb; ++b) {
      while (buses_[b]->receive(f, Clock::time_point{}) == drivers::RecvStatus::Ok) {
        std::lock_guard lock(mu_);
        handle(b, f, Clock::now());
        ++handled;
      }
    }
  };
  for (;;) {
    auto now = Clock::now();
    if (now - last_tick_ >= std::chrono::microseconds(500)) {
      // Frames queued while this process was not scheduled count as received: the watchdog
      // judges the bus, not our own scheduling.
      drain_all();
      std::lock_guard lock(mu_);
      housekeeping(Clock::now());
      now = last_tick_;
    }
    if (now >= until) return handled;
    // One bus: block until a frame, the next tick or `until`. Several: short slices each.
    const auto next_tick = last_tick_ + std::chrono::microseconds(500);
    auto wait_until = std::min(until, next_tick);
    if (nb > 1) wait_until = std::min(wait_until, now + std::chrono::microseconds(100));
    const std::size_t b = rr_;
    rr_ = (rr_ + 1) % nb;
    const drivers::RecvStatus st = buses_[b]->receive(f, wait_until);
    if (st == drivers::RecvStatus::Ok) {
      {
        std::lock_guard lock(mu_);
        handle(b, f, Clock::now());
        ++handled;
      }
      drain_all();
    } else if (st != drivers::RecvStatus::Timeout) {
      // Down / error: counted by the bus; do not spin.
      std::this_thread::sleep_until(wait_until);
    }
  }
}

void Emulator::run(const std::atomic<bool>& stop) {
  while (!stop.load(std::memory_order_relaxed) && !failed_.load(std::memory_order_relaxed))
    (void)poll(Clock::now() + std::chrono::milliseconds(1));
}

model::PlantState Emulator::state() {
  std::lock_guard lock(mu_);
  return plant_.state();
}

std::string Emulator::state_json() {
  const model::PlantState& s = plant_.state();
  json j;
  j["ok"] = true;
  j["t_s"] = s.t_s;
  j["steps"] = steps_.load(std::memory_order_relaxed);
  j["syncs"] = syncs_;
  j["q_rad"] = vec(s.q_rad);
  j["dq_rad_s"] = vec(s.dq_rad_s);
  j["ddq_rad_s2"] = vec(s.ddq_rad_s2);
  j["current_A"] = vec(s.current_A);
  j["tau_motor_Nm"] = vec(s.tau_motor_Nm);
  j["tau_friction_Nm"] = vec(s.tau_friction_Nm);
  j["tau_ext_Nm"] = vec(s.tau_ext_Nm);
  j["temperature_C"] = vec(s.temperature_C);
  json stuck = json::array(), brakes = json::array(), drives = json::array();
  for (std::size_t i = 0; i < drives_.size(); ++i) {
    const EmulatedDrive& d = drives_[i];
    stuck.push_back(s.stuck[i]);
    brakes.push_back(d.command().brake);
    drives.push_back({{"joint", i + 1},
                      {"name", d.spec().name},
                      {"node", d.spec().node_id},
                      {"bus", bus_names_[drive_bus_[i]]},
                      {"nmt", nmt_name(d.nmt())},
                      {"state", std::string(drivers::cia402::state_name(d.state()))},
                      {"statusword", d.statusword()},
                      {"mode", d.mode()},
                      {"silent", d.silent()},
                      {"sdo_mute", d.sdo_mute()},
                      {"last_emcy", d.last_emcy()},
                      {"watchdog_trips", d.watchdog_trips()},
                      {"current_command_A", d.command().current_A}});
  }
  json let_go = json::array();
  for (const Release& r : releases_)
    let_go.push_back({{"armed", r.armed}, {"t_s", r.released_t_s}, {"dq_rad_s", r.released_dq_rad_s}});
  j["let_go"] = let_go;
  j["stuck"] = stuck;
  j["brakes"] = brakes;
  j["drives"] = drives;
  forward_kinematics(plant_.truth(), ws_, s.q_rad);
  const Eigen::Vector3d p = ws_.base_T_tcp.translation();
  j["tcp_m"] = {p.x(), p.y(), p.z()};
  j["hand"] = {{"active", hand_.active},
               {"target_m", {hand_.target_m.x(), hand_.target_m.y(), hand_.target_m.z()}},
               {"stiffness_N_per_m", hand_.stiffness_N_per_m},
               {"damping_N_s_per_m", hand_.damping_N_s_per_m},
               {"max_force_N", hand_.max_force_N}};
  j["wall"] = {{"active", wall_.active},
               {"point_m", {wall_.point_m.x(), wall_.point_m.y(), wall_.point_m.z()}},
               {"normal", {wall_.normal.x(), wall_.normal.y(), wall_.normal.z()}},
               {"stiffness_N_per_m", wall_.stiffness_N_per_m},
               {"damping_N_s_per_m", wall_.damping_N_s_per_m},
               {"penetration_m", wall_.penetration_m},
               {"force_N", {wall_.force_N.x(), wall_.force_N.y(), wall_.force_N.z()}},
               {"max_penetration_m", wall_.max_penetration_m},
               {"max_force_N", wall_.max_force_N}};
  forward_kinematics(plant_.truth(), ws_, s.q_rad);
  const Eigen::Vector3d pf = ws_.base_T_flange.translation();
  j["flange_m"] = {pf.x(), pf.y(), pf.z()};
  j["lockstep"] = lockstep_json();
  j["truth_log"] = truth_log_ ? truth_log_path_ : "";
  if (!truth_log_error_.empty()) j["truth_log_error"] = truth_log_error_;
  return j.dump();
}

std::string Emulator::ctl(const std::string& request) {
  json req;
  try {
    req = json::parse(request);
  } catch (const json::exception& ex) {
    return error_reply(std::string("request is not JSON: ") + ex.what()).dump();
  }
  if (!req.is_object() || !req.contains("cmd") || !req["cmd"].is_string()) return error_reply("request needs \"cmd\": string").dump();
  const std::string cmd = req["cmd"];
  const int n = static_cast<int>(drives_.size());
  auto num = [&](const char* key, double& out) {
    if (!req.contains(key) || !req[key].is_number()) return false;
    out = req[key].get<double>();
    return std::isfinite(out);
  };
  auto vec3 = [&](const char* key, Eigen::Vector3d& out) {
    if (!req.contains(key) || !req[key].is_array() || req[key].size() != 3) return false;
    for (int i = 0; i < 3; ++i) {
      if (!req[key][static_cast<std::size_t>(i)].is_number()) return false;
      out[i] = req[key][static_cast<std::size_t>(i)].get<double>();
      if (!std::isfinite(out[i])) return false;
    }
    return true;
  };
  auto joint = [&](int& j) {
    double v = 0;
    if (!num("joint", v) || v != std::floor(v) || v < 1 || v > n) return false;
    j = static_cast<int>(v) - 1;
    return true;
  };
  auto node = [&](std::vector<std::size_t>& out) {
    double v = 0;
    if (!num("node", v) || v != std::floor(v)) return false;
    for (std::size_t i = 0; i < drives_.size(); ++i)
      if (drives_[i].spec().node_id == v) out.push_back(i);
    return !out.empty();
  };
  auto flag = [&](bool& on) {
    if (!req.contains("on") || !req["on"].is_boolean()) return false;
    on = req["on"].get<bool>();
    return true;
  };
  const std::string jrange = "\"joint\": 1.." + std::to_string(n);
  std::lock_guard lock(mu_);
  const auto now = Clock::now();
  if (cmd == "state") return state_json();
  if (cmd == "lockstep") {
    json j = lockstep_json();
    j["ok"] = true;
    j["steps"] = steps_.load(std::memory_order_relaxed);
    return j.dump();
  }
  if (cmd == "torque") {
    int j = 0;
    double nm = 0;
    if (!joint(j) || !num("Nm", nm)) return error_reply("torque needs " + jrange + " and \"Nm\": number").dump();
    double until_deg_s = 0, for_s = 0;
    const bool until = num("until_speed_deg_s", until_deg_s), lasting = num("for_s", for_s);
    if ((until && !(until_deg_s > 0)) || (lasting && !(for_s > 0)))
      return error_reply("torque: \"until_speed_deg_s\" and \"for_s\" must be > 0").dump();
    Release& rel = releases_[static_cast<std::size_t>(j)];
    rel = {};
    if (until || lasting)
      rel = {true, until ? until_deg_s * std::numbers::pi / 180.0 : std::numeric_limits<double>::infinity(),
             lasting ? plant_.state().t_s + for_s : std::numeric_limits<double>::infinity(), -1, 0};
    ramps_[static_cast<std::size_t>(j)].active = false;
    ext_tau_[j] = nm;
    plant_.set_external_torque(ext_tau_);
    return json{{"ok", true}}.dump();
  }
  if (cmd == "ramp") {
    int j = 0;
    double nm = 0, sec = 0;
    if (!joint(j) || !num("Nm", nm) || !num("seconds", sec) || sec < 0)
      return error_reply("ramp needs " + jrange + ", \"Nm\": number, \"seconds\": number >= 0").dump();
    ramps_[static_cast<std::size_t>(j)] = {true, ext_tau_[j], nm, plant_.state().t_s, sec};
    releases_[static_cast<std::size_t>(j)] = {};  // a new push on j: an earlier let-go no longer applies
    return json{{"ok", true}}.dump();
  }
  if (cmd == "wrench") {
    Eigen::Vector3d F, T;
    if (!vec3("F", F) || !vec3("T", T)) return error_reply("wrench needs \"F\": [fx,fy,fz] N and \"T\": [tx,ty,tz] Nm").dump();
    wrench_ << F, T;
    plant_.set_external_wrench(wrench_);
    return json{{"ok", true}}.dump();
  }
  if (cmd == "hand") {
    Eigen::Vector3d target, offset;
    const bool has_target = vec3("target", target), has_offset = vec3("offset", offset);
    if (has_target == has_offset) return error_reply("hand needs exactly one of \"target\": [x,y,z] or \"offset\": [dx,dy,dz] (m)").dump();
    model::HandSpring h = hand_;
    h.active = true;
    if (has_offset) {
      forward_kinematics(plant_.truth(), ws_, plant_.state().q_rad);
      target = ws_.base_T_tcp.translation() + offset;
    }
    h.target_m = target;
    double v = 0;
    h.stiffness_N_per_m = num("stiffness", v) ? v : (hand_.stiffness_N_per_m > 0 ? hand_.stiffness_N_per_m : 500.0);
    h.damping_N_s_per_m = num("damping", v) ? v : (hand_.damping_N_s_per_m > 0 ? hand_.damping_N_s_per_m : 20.0);
    h.max_force_N = num("max_force", v) ? v : hand_.max_force_N;
    if (h.stiffness_N_per_m < 0 || h.damping_N_s_per_m < 0 || h.max_force_N < 0)
      return error_reply("hand: stiffness, damping and max_force must be >= 0").dump();
    hand_ = h;
    plant_.set_hand(hand_);
    return json{{"ok", true}, {"target_m", {target.x(), target.y(), target.z()}}}.dump();
  }
  if (cmd == "wall") {
    if (req.contains("off")) {
      if (!req["off"].is_boolean() || !req["off"].get<bool>()) return error_reply("wall: \"off\" must be true").dump();
      wall_.active = false;
      plant_.set_external_wrench(wrench_);
      return json{{"ok", true}}.dump();
    }
    Eigen::Vector3d point, offset, normal;
    const bool has_point = vec3("point", point), has_offset = vec3("offset", offset);
    if (has_point == has_offset || !vec3("normal", normal) || !(normal.norm() > 1e-9))
      return error_reply("wall needs exactly one of \"point\": [x,y,z] or \"offset\": [dx,dy,dz] (m, offset: from the "
                         "flange now) and \"normal\": [nx,ny,nz] (towards the free side), or \"off\": true").dump();
    Wall w;
    if (has_offset) {
      forward_kinematics(plant_.truth(), ws_, plant_.state().q_rad);
      point = ws_.base_T_flange.translation() + offset;
    }
    w.active = true;
    w.point_m = point;
    w.normal = normal.normalized();
    double v = 0;
    if (num("stiffness", v)) w.stiffness_N_per_m = v;
    if (num("damping", v)) w.damping_N_s_per_m = v;
    if (!(w.stiffness_N_per_m > 0 && w.stiffness_N_per_m <= 1e6) || !(w.damping_N_s_per_m >= 0 && w.damping_N_s_per_m <= 1e4))
      return error_reply("wall: stiffness must be in (0, 1e6] N/m and damping in [0, 1e4] N s/m").dump();
    wall_ = w;
    return json{{"ok", true}, {"point_m", {point.x(), point.y(), point.z()}}, {"normal", {w.normal.x(), w.normal.y(), w.normal.z()}}}.dump();
  }
  if (cmd == "release") {
    wall_.active = false;
    for (auto& r : ramps_) r.active = false;
    for (auto& r : releases_) r.armed = false;
    ext_tau_.setZero();
    plant_.set_external_torque(ext_tau_);
    wrench_.setZero();
    plant_.set_external_wrench(wrench_);
    hand_.active = false;
    plant_.set_hand(hand_);
    return json{{"ok", true}}.dump();
  }
  if (cmd == "ambient") {
    double c = 0;
    if (!num("C", c) || c < -50 || c > 150) return error_reply("ambient needs \"C\": number in -50..150").dump();
    plant_.set_ambient(c);
    return json{{"ok", true}}.dump();
  }
  if (cmd == "silent" || cmd == "sdo-mute") {
    std::vector<std::size_t> idx;
    bool on = false;
    if (!node(idx) || !flag(on)) return error_reply(cmd + " needs \"node\": a node id of this plant and \"on\": bool").dump();
    for (auto i : idx) {
      if (cmd == "silent") drives_[i].set_silent(on, now);
      else drives_[i].set_sdo_mute(on);
    }
    return json{{"ok", true}}.dump();
  }
  if (cmd == "emcy") {
    std::vector<std::size_t> idx;
    double code = 0;
    if (!node(idx) || !num("code", code) || code != std::floor(code) || code < 0 || code > 0xFFFF)
      return error_reply("emcy needs \"node\": a node id of this plant and \"code\": 0..65535").dump();
    for (auto i : idx) drives_[i].inject_emcy(static_cast<std::uint16_t>(code), sinks_[drive_bus_[i]]);
    apply_commands();
    return json{{"ok", true}}.dump();
  }
  if (cmd == "truth-log") {
    const std::string action = req.contains("action") && req["action"].is_string() ? req["action"].get<std::string>() : "";
    if (action == "stop") {
      const std::string path = truth_log_path_;
      const bool was = truth_log_ != nullptr;
      const std::size_t rows = was ? truth_log_->rows_written() : 0;
      stop_truth_log();
      if (!truth_log_error_.empty()) return error_reply(truth_log_error_).dump();
      return json{{"ok", true}, {"file", was ? path : ""}, {"rows", rows}}.dump();
    }
    if (action == "start") {
      if (!req.contains("file") || !req["file"].is_string() || req["file"].get<std::string>().empty())
        return error_reply("truth-log start needs \"file\": path").dump();
      std::string e;
      if (!start_truth_log(req["file"].get<std::string>(), e)) return error_reply(e).dump();
      return json{{"ok", true}, {"file", truth_log_path_}}.dump();
    }
    return error_reply("truth-log needs \"action\": \"start\" (with \"file\") or \"stop\"").dump();
  }
  return error_reply("unknown cmd '" + cmd + "' (torque, ramp, wrench, hand, wall, release, ambient, silent, emcy, sdo-mute, state, lockstep, truth-log)").dump();
}

}  // namespace ff::ffsim
