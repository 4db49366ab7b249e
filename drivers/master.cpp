#include "drivers/master.hpp"

#include <cmath>
#include <cstdio>
#include <numbers>
#include <thread>

#include "drivers/bus_load.hpp"

namespace ff::drivers {
namespace {

namespace co = canopen;
namespace ob = cia402::obj;
using cia402::State;

constexpr std::uint8_t kObjStatus = 1U << 0, kObjPos = 1U << 1, kObjVel = 1U << 2, kObjCur = 1U << 3,
                       kObjTorque = 1U << 4, kObjTemp = 1U << 5;

std::string hex(std::uint32_t v, int digits) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%0*X", digits, v);
  return buf;
}
std::string obj_text(std::uint16_t index, std::uint8_t sub) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%04X:%02X", index, sub);
  return buf;
}

}  // namespace

std::string Master::drive_label(std::size_t i) const {
  const auto& d = drives_[i];
  return "drive " + d.cfg.name + " (node " + std::to_string(d.cfg.node_id) + " on " + std::string(d.bus->name()) + ")";
}

// ---------------------------------------------------------------- configure (not RT) ------------
std::unique_ptr<Master> Master::configure(std::vector<std::unique_ptr<CanBus>> buses, std::vector<BusConfig> bus_configs,
                                          MasterConfig config, std::vector<DriveConfig> drives, std::string& error) {
  if (buses.empty() || buses.size() > kMaxBuses) {
    error = "master: need 1.." + std::to_string(kMaxBuses) + " buses, got " + std::to_string(buses.size());
    return nullptr;
  }
  for (const auto& b : buses) {
    if (!b) { error = "master: null bus"; return nullptr; }
  }
  if (bus_configs.empty()) bus_configs.resize(buses.size());
  if (bus_configs.size() != buses.size()) {
    error = "master: " + std::to_string(bus_configs.size()) + " bus configs for " + std::to_string(buses.size()) + " buses";
    return nullptr;
  }
  if (drives.empty() || drives.size() > kMaxDrives) {
    error = "master: need 1.." + std::to_string(kMaxDrives) + " drives, got " + std::to_string(drives.size());
    return nullptr;
  }
  if (config.period < std::chrono::microseconds(100) || config.period > std::chrono::seconds(1)) {
    error = "master: period must be within [100 us, 1 s]";
    return nullptr;
  }
  if (config.sync_overflow == 1 || config.sync_overflow > co::kTransSyncMax) {
    error = "master: sync_overflow must be 0 (no counter) or 2..240 (CiA 301 0x1019)";
    return nullptr;
  }
  if (config.stop_after_missed == 0) {
    error = "master: stop_after_missed must be >= 1";
    return nullptr;
  }
  if (!(config.velocity_cutoff_Hz > 0) || !std::isfinite(config.velocity_cutoff_Hz)) {
    error = "master: velocity_cutoff_Hz must be > 0";
    return nullptr;
  }
  auto m = std::unique_ptr<Master>(new Master());
  m->cfg_ = config;
  m->buses_ = std::move(buses);
  m->bus_cfg_ = std::move(bus_configs);
  for (auto& table : m->drive_of_node_) table.fill(-1);
  m->drives_.reserve(drives.size());
  for (std::size_t i = 0; i < drives.size(); ++i) {
    auto& dc = drives[i];
    const std::string who = "drive " + (dc.name.empty() ? std::to_string(i) : dc.name);
    if (!co::valid_node_id(dc.node_id)) { error = who + ": node id " + std::to_string(dc.node_id) + " not in 1..127"; return nullptr; }
    if (dc.bus_index >= m->buses_.size()) { error = who + ": bus index " + std::to_string(dc.bus_index) + " >= " + std::to_string(m->buses_.size()) + " buses"; return nullptr; }
    auto& slot = m->drive_of_node_[dc.bus_index][dc.node_id];
    if (slot >= 0) { error = who + ": node id " + std::to_string(dc.node_id) + " already used on bus " + std::string(m->buses_[dc.bus_index]->name()); return nullptr; }
    slot = static_cast<std::int8_t>(i);
    std::string why;
    auto scaling = cia402::Scaling::make(dc.scaling, why);
    if (!scaling) { error = who + ": scaling: " + why; return nullptr; }
    const auto& t1 = dc.pdos.tpdo[0];
    if (!t1.enabled || t1.trans_type != 1 || t1.mapping.find(ob::kStatusword) < 0 || t1.mapping.find(ob::kPositionActual) < 0) {
      error = who + ": TPDO1 must be sent every SYNC (type 1) and map statusword 0x6041 and position actual 0x6064";
      return nullptr;
    }
    if (!dc.pdos.rpdo[0].enabled || dc.pdos.rpdo[0].mapping.find(ob::kControlword) < 0) {
      error = who + ": RPDO1 must map controlword 0x6040";
      return nullptr;
    }
    for (int dir = 0; dir < 2; ++dir) {
      for (unsigned n = 0; n < 4; ++n) {
        const auto& p = dir == 0 ? dc.pdos.rpdo[n] : dc.pdos.tpdo[n];
        if (!p.enabled) continue;
        const std::string pdo = std::string(dir == 0 ? "RPDO" : "TPDO") + std::to_string(n + 1);
        if (!p.mapping.valid() || p.mapping.count == 0) { error = who + ": " + pdo + " mapping is empty, not byte aligned or longer than 64 bits"; return nullptr; }
        if (p.trans_type < 1 || p.trans_type > co::kTransSyncMax) { error = who + ": " + pdo + " transmission type " + std::to_string(p.trans_type) + " is not synchronous 1..240"; return nullptr; }
        if (dir == 1 && config.sync_overflow >= 2 && config.sync_overflow % p.trans_type != 0) {
          error = who + ": " + pdo + " every " + std::to_string(p.trans_type) + " SYNC does not divide the SYNC counter overflow " + std::to_string(config.sync_overflow);
          return nullptr;
        }
        if (dir == 1 && config.sync_overflow < 2 && p.trans_type != 1) {
          error = who + ": " + pdo + " with transmission type > 1 needs a SYNC counter (sync_overflow 2..240)";
          return nullptr;
        }
      }
    }
    DriveRt d;
    d.cfg = dc;
    d.scaling = *scaling;
    d.bus = m->buses_[dc.bus_index].get();
    for (unsigned n = 0; n < 4; ++n) d.rpdo_id[n] = co::rpdo_id(n, dc.node_id);
    m->drives_.push_back(std::move(d));
  }
  // Bus budget per bus, after staggering the slow TPDOs of the drives sharing it.
  for (std::size_t b = 0; b < m->buses_.size(); ++b) {
    std::vector<DrivePdos> on_bus;
    std::vector<std::size_t> idx;
    for (std::size_t i = 0; i < m->drives_.size(); ++i) {
      if (m->drives_[i].cfg.bus_index == b) { on_bus.push_back(m->drives_[i].cfg.pdos); idx.push_back(i); }
    }
    if (config.stagger_sync_starts) {
      stagger_sync_starts(on_bus, config.sync_overflow);
      for (std::size_t k = 0; k < idx.size(); ++k) m->drives_[idx[k]].cfg.pdos = on_bus[k];
    }
    const auto rate = m->bus_cfg_[b].bitrate_bps;
    if (rate == 0) continue;  // unbudgeted (sim bus without a bit-rate model)
    const auto load = compute_bus_load(on_bus, rate, config.period, config.sync_overflow);
    if (!check_bus_load(m->buses_[b]->name(), load, config.max_bus_load, rate, config.period, error)) return nullptr;
  }
  m->period_s_ = std::chrono::duration<double>(config.period).count();
  m->velocity_alpha_ = 1.0 - std::exp(-2.0 * std::numbers::pi * config.velocity_cutoff_Hz * m->period_s_);
  return m;
}

// ---------------------------------------------------------------- RT cycle ----------------------
void Master::push_event(const MasterEvent& e) noexcept {
  if (!events_.push(e)) ++counters_.events_dropped;
}

void Master::store_object(DriveRt& d, const co::MappedObject& o, std::int64_t v) noexcept {
  switch (o.index) {
    case ob::kStatusword: d.statusword = static_cast<std::uint16_t>(v); d.statusword_seen = true; d.fresh_obj |= kObjStatus; break;
    case ob::kPositionActual: d.pos_counts = static_cast<std::int32_t>(v); d.fresh_obj |= kObjPos; break;
    case ob::kVelocityActual: d.vel_counts_s = static_cast<std::int32_t>(v); d.fresh_obj |= kObjVel; break;
    case ob::kCurrentActual: d.current_permille = static_cast<std::int16_t>(v); d.fresh_obj |= kObjCur; break;
    case ob::kTorqueActual: d.torque_permille = static_cast<std::int16_t>(v); d.fresh_obj |= kObjTorque; break;
    default:
      if (o.index == d.cfg.temperature_index) { d.temp_decidegC = static_cast<std::int16_t>(v); d.fresh_obj |= kObjTemp; }
      break;  // other mapped objects are carried but not interpreted
  }
}

void Master::handle_frame(std::size_t b, const can_frame& f, bool late) noexcept {
  const auto info = co::classify(f.can_id);
  const auto lookup = [&](std::uint8_t node) -> DriveRt* {
    const std::int8_t i = drive_of_node_[b][node];
    return i < 0 ? nullptr : &drives_[static_cast<std::size_t>(i)];
  };
  switch (info.kind) {
    case co::CobKind::Tpdo: {
      DriveRt* d = lookup(info.node);
      if (d == nullptr || !d->cfg.pdos.tpdo[info.pdo].enabled) { ++counters_.unknown_cob_ids; return; }
      const auto& map = d->cfg.pdos.tpdo[info.pdo].mapping;
      if (f.len != map.dlc()) { ++counters_.malformed_frames; return; }
      std::array<std::int64_t, co::kMaxMapped> v{};
      if (!co::unpack_pdo(map, f, v)) { ++counters_.malformed_frames; return; }
      for (unsigned k = 0; k < map.count; ++k) store_object(*d, map.objects[k], v[k]);
      const auto bit = static_cast<std::uint8_t>(1U << info.pdo);
      if (late) {
        ++counters_.late_frames;
        ++d->health.late_frames;
        const auto lateness = std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - last_deadline_);
        if (lateness > d->health.max_late) d->health.max_late = lateness;
        if (info.pdo == 0) d->late_primary = true;
      } else if ((d->due & bit) != 0U && (d->got & bit) == 0U) {
        d->got |= bit;
        if (pending_[b] > 0) --pending_[b];
      }
      return;
    }
    case co::CobKind::Emcy: {
      DriveRt* d = lookup(info.node);
      if (d == nullptr) { ++counters_.unknown_cob_ids; return; }
      const auto e = co::decode_emcy(f);
      if (!e) { ++counters_.malformed_frames; return; }
      ++d->health.emcy;
      MasterEvent ev;
      ev.kind = MasterEvent::Kind::Emcy;
      ev.drive = static_cast<std::uint8_t>(d - drives_.data());
      ev.node = info.node;
      ev.bus = static_cast<std::uint8_t>(b);
      ev.code = e->code;
      ev.error_register = e->error_register;
      ev.vendor = e->vendor;
      ev.cycle = cycle_;
      push_event(ev);
      return;
    }
    case co::CobKind::Heartbeat: {
      DriveRt* d = lookup(info.node);
      if (d == nullptr) { ++counters_.unknown_cob_ids; return; }
      const auto s = co::decode_heartbeat(f);
      if (!s) { ++counters_.malformed_frames; return; }
      ++d->health.heartbeats;
      const auto code = static_cast<std::uint8_t>(*s);
      if (code != d->nmt_state || *s == co::NmtState::BootUp) {  // changes and every boot-up
        d->nmt_state = code;
        MasterEvent ev;
        ev.kind = MasterEvent::Kind::Heartbeat;
        ev.drive = static_cast<std::uint8_t>(d - drives_.data());
        ev.node = info.node;
        ev.bus = static_cast<std::uint8_t>(b);
        ev.code = code;
        ev.cycle = cycle_;
        push_event(ev);
      }
      return;
    }
    case co::CobKind::SdoTx: ++counters_.unexpected_sdo; return;
    case co::CobKind::Nmt:
    case co::CobKind::Sync:
    case co::CobKind::Rpdo:
    case co::CobKind::SdoRx: ++counters_.foreign_frames; return;
    case co::CobKind::Unknown: ++counters_.unknown_cob_ids; return;
  }
}

CycleResult Master::collect(Actuals& out, Clock::time_point deadline) noexcept {
  ++cycle_;
  ++counters_.cycles;
  CycleResult result = CycleResult::Ok;
  for (auto& d : drives_) {
    d.got = 0;
    d.fresh_obj = 0;
    d.late_primary = false;
  }
  // 1. Frames that came in after the previous deadline: late TPDOs, EMCY, heartbeats.
  can_frame f{};
  // A bus that reports Down/Error makes the cycle a BusError (details in the bus counters).
  auto drain = [&](std::size_t b, Clock::time_point until, bool late, bool stop_when_complete) noexcept {
    for (;;) {
      if (stop_when_complete && pending_[b] == 0) return;
      const RecvStatus st = buses_[b]->receive(f, until);
      if (st == RecvStatus::Down) note_link(b, true);  // (a frame received may predate the down)
      if (st == RecvStatus::Ok) {
        handle_frame(b, f, late);
        continue;
      }
      if (st != RecvStatus::Timeout) result = CycleResult::BusError;
      return;
    }
  };
  if (cfg_.sync_last) {
    // sync_last: what arrived since the SYNC at the end of the last send_targets() is this
    // cycle's data; the SYNC comes after the RPDOs (header comment). No wait.
    for (std::size_t b = 0; b < buses_.size(); ++b) drain(b, Clock::time_point{}, false, false);
    last_deadline_ = Clock::now();
  } else {
    for (std::size_t b = 0; b < buses_.size(); ++b) drain(b, Clock::time_point{}, true, false);
    // 2. SYNC with counter 1..overflow (CiA 301 §7.2.5).
    if (send_sync() == CycleResult::BusError) result = CycleResult::BusError;
    // 3. Collect until every due TPDO is in or the deadline passes. Frames of the other buses
    //    wait in their queues meanwhile; order between buses does not matter.
    for (std::size_t b = 0; b < buses_.size(); ++b) drain(b, deadline, false, true);
    last_deadline_ = deadline;
  }
  // 4. Process image -> SI, freshness, health.
  out.cycle = cycle_;
  out.sync_counter = sync_counter_;
  bool degraded = false, lost = false, fault = false;
  for (std::size_t i = 0; i < drives_.size(); ++i) {
    DriveRt& d = drives_[i];
    DriveActual& a = out.drive[i];
    a.freshness = (d.got & 1U) != 0U ? Freshness::Fresh : (d.late_primary ? Freshness::Late : Freshness::Missing);
    const bool fresh = !counts_as_missed(a.freshness);
    d.age_cycles = fresh ? 0 : (d.age_cycles == UINT32_MAX ? d.age_cycles : d.age_cycles + 1);
    a.age_cycles = d.age_cycles;
    a.statusword = d.statusword;
    a.state = cia402::decode_state(d.statusword);
    a.q_rad = d.scaling.q_rad(d.pos_counts);
    ++d.cycles_since_pos;
    if ((d.fresh_obj & kObjVel) != 0U) {
      a.dq_rad_s = d.scaling.dq_rad_s(d.vel_counts_s);
      d.v_filt_rad_s = a.dq_rad_s;
      a.dq_from_drive = true;
    } else {
      if ((d.fresh_obj & kObjPos) != 0U && d.have_pos) {
        const double diff = (a.q_rad - d.q_prev_rad) / (period_s_ * d.cycles_since_pos);
        d.v_filt_rad_s += velocity_alpha_ * (diff - d.v_filt_rad_s);
      }
      a.dq_rad_s = d.v_filt_rad_s;
      a.dq_from_drive = false;
    }
    if ((d.fresh_obj & kObjPos) != 0U) {
      d.q_prev_rad = a.q_rad;
      d.cycles_since_pos = 0;
      d.have_pos = true;
    }
    a.i_A = d.scaling.i_A(d.current_permille);
    a.tau_Nm = d.scaling.tau_Nm(d.torque_permille);
    a.tau_fresh = (d.fresh_obj & kObjTorque) != 0U;
    a.temp_C = cia402::Scaling::temp_C(d.temp_decidegC);
    a.temp_fresh = (d.fresh_obj & kObjTemp) != 0U;

    auto& h = d.health;
    h.window[h.window_pos] = fresh;
    h.window_pos = static_cast<std::uint8_t>(std::size_t{h.window_pos} + 1 == h.window.size() ? 0U : h.window_pos + 1U);
    if (h.window_fill < h.window.size()) ++h.window_fill;
    MasterEvent ev;
    ev.drive = static_cast<std::uint8_t>(i);
    ev.node = d.cfg.node_id;
    ev.bus = d.cfg.bus_index;
    ev.cycle = cycle_;
    if (fresh) {
      ++h.fresh;
      if (h.lost) {
        h.lost = false;
        ev.kind = MasterEvent::Kind::CommRestored;
        push_event(ev);
      }
      h.consecutive_missed = 0;
    } else {
      ++(a.freshness == Freshness::Late ? h.late : h.missing);
      h.consecutive_missed = d.age_cycles;  // one counter, one rule
      if (h.consecutive_missed > h.max_consecutive_missed) h.max_consecutive_missed = h.consecutive_missed;
      degraded = true;
      if (h.consecutive_missed >= cfg_.stop_after_missed && !h.lost) {
        h.lost = true;
        ev.kind = MasterEvent::Kind::CommLost;
        ev.code = static_cast<std::uint16_t>(h.consecutive_missed);
        push_event(ev);
      }
    }
    lost = lost || h.lost;
    if (fresh && a.state != d.last_state) {
      d.last_state = a.state;
      ev.kind = MasterEvent::Kind::StateChange;
      ev.code = static_cast<std::uint16_t>(a.state);
      push_event(ev);
    }
    if (phase_ == Phase::Running && (a.state == State::Fault || a.state == State::FaultReactionActive)) fault = true;
  }
  if (result == CycleResult::BusError) return result;
  if (lost) return CycleResult::CommLost;
  if (fault) return CycleResult::DriveFault;
  return degraded ? CycleResult::Degraded : CycleResult::Ok;
}

void Master::set_power(Power p) noexcept {
  for (std::size_t i = 0; i < drives_.size(); ++i) power_[i].store(p, std::memory_order_relaxed);
}
void Master::set_power(std::size_t drive, Power p) noexcept {
  if (drive < drives_.size()) power_[drive].store(p, std::memory_order_relaxed);
}

std::uint16_t Master::choose_controlword(DriveRt& d, bool quick_stop) noexcept {
  const State s = cia402::decode_state(d.statusword);
  switch (phase_) {
    case Phase::Idle: return cia402::kCwDisableVoltage;
    case Phase::Enabling: return cia402::controlword_towards(s, true, toggle_);
    case Phase::Disabling: return cia402::controlword_towards(s, false, false);
    case Phase::Running: break;
  }
  const auto i = static_cast<std::size_t>(&d - drives_.data());
  const Power p = power_[i].load(std::memory_order_relaxed);
  if (p == Power::enable && d.power_seen != Power::enable) d.walking = true;  // a new request
  d.power_seen = p;
  if (quick_stop || p == Power::quick_stop) {
    d.walking = false;
    return cia402::kCwQuickStop;
  }
  if (p == Power::fault_reset) {
    d.walking = false;
    return s == State::Fault ? (toggle_ ? cia402::kCwFaultReset : cia402::kCwDisableVoltage) : cia402::kCwDisableVoltage;
  }
  if (p == Power::disable) {
    d.walking = false;
    // No fault reset: controlword_towards(Fault, ..., false) is disable voltage.
    return cia402::controlword_towards(s, false, false);
  }
  if (d.walking) {
    if (s == State::OperationEnabled) {
      d.walking = false;
      return cia402::kCwEnableOperation;
    }
    return cia402::controlword_towards(s, true, toggle_);
  }
  // A drive that left Operation enabled (fault, quick stop) is not re-enabled behind the
  // daemon's back: it gets disable voltage until the next enable request.
  return s == State::OperationEnabled ? cia402::kCwEnableOperation : cia402::kCwDisableVoltage;
}

bool Master::targets_active(const DriveRt& d) const noexcept {
  const auto i = static_cast<std::size_t>(&d - drives_.data());
  return phase_ == Phase::Running && power_[i].load(std::memory_order_relaxed) == Power::enable &&
         cia402::decode_state(d.statusword) == State::OperationEnabled;
}

std::int64_t Master::rpdo_value(const DriveRt& d, const co::MappedObject& o, const DriveTarget& t,
                                std::uint16_t cw) const noexcept {
  const bool active = targets_active(d);  // zero torque unless enabled and requested
  switch (o.index) {
    case ob::kControlword: return cw;
    case ob::kTargetTorque: return active ? d.scaling.torque_permille(t.tau_Nm) : 0;
    case ob::kTorqueOffset: return active ? d.scaling.torque_permille(t.tau_offset_Nm) : 0;
    case ob::kTargetPosition: return active ? d.scaling.pos_counts(t.q_rad) : d.pos_counts;  // hold
    case ob::kModesOfOperation: return static_cast<std::int64_t>(d.cfg.mode);
    default: return 0;
  }
}

CycleResult Master::send_sync() noexcept {
  CycleResult result = CycleResult::Ok;
  if (cfg_.sync_overflow >= 2) {
    sync_counter_ = static_cast<std::uint8_t>(sync_counter_ >= cfg_.sync_overflow ? 1 : sync_counter_ + 1);
  }
  const can_frame sync = co::sync_frame(sync_counter_);
  pending_.fill(0);
  for (auto& d : drives_) {
    d.due = 0;
    for (unsigned n = 0; n < 4; ++n) {
      const auto& p = d.cfg.pdos.tpdo[n];
      if (p.enabled && (sync_counter_ == 0 ? p.trans_type == 1 : co::tpdo_due(p.trans_type, p.sync_start, sync_counter_))) {
        d.due |= static_cast<std::uint8_t>(1U << n);
        ++pending_[d.cfg.bus_index];
      }
    }
  }
  for (std::size_t b = 0; b < buses_.size(); ++b) {
    const SendStatus st = buses_[b]->send(sync);
    if (st == SendStatus::Ok || st == SendStatus::Down) note_link(b, st == SendStatus::Down);
    if (st != SendStatus::Ok) {
      ++counters_.send_failures;
      result = CycleResult::BusError;
    }
  }
  return result;
}

CycleResult Master::send_targets(const Targets& in) noexcept {
  CycleResult result = CycleResult::Ok;
  toggle_ = !toggle_;
  for (std::size_t i = 0; i < drives_.size(); ++i) {
    DriveRt& d = drives_[i];
    const std::uint16_t cw = choose_controlword(d, in.quick_stop);
    for (unsigned n = 0; n < 4; ++n) {
      const auto& p = d.cfg.pdos.rpdo[n];
      if (!p.enabled) continue;
      std::array<std::int64_t, co::kMaxMapped> v{};
      for (unsigned k = 0; k < p.mapping.count; ++k) v[k] = rpdo_value(d, p.mapping.objects[k], in.drive[i], cw);
      can_frame f{};
      f.can_id = d.rpdo_id[n];
      f.len = co::pack_pdo(p.mapping, std::span<const std::int64_t>(v.data(), p.mapping.count), f.data);
      const SendStatus st = d.bus->send(f);
      if (st == SendStatus::Ok || st == SendStatus::Down) note_link(d.cfg.bus_index, st == SendStatus::Down);
      if (st != SendStatus::Ok) {
        ++counters_.send_failures;
        result = CycleResult::BusError;
      }
    }
    d.last_cw = cw;
  }
  if (cfg_.sync_last && send_sync() == CycleResult::BusError) result = CycleResult::BusError;
  return result;
}

CycleResult Master::cycle(const Targets& in, Actuals& out, Clock::time_point deadline) noexcept {
  const CycleResult r = collect(out, deadline);
  const CycleResult s = send_targets(in);
  return s == CycleResult::BusError ? s : r;
}

// ---------------------------------------------------------------- SDO client (not RT) -----------
bool Master::sdo_transfer(std::size_t i, const can_frame& request, std::uint32_t* value, std::string& error) {
  DriveRt& d = drives_[i];
  const auto index = static_cast<std::uint16_t>(co::get_le(&request.data[1], 2));
  const std::uint8_t sub = request.data[3];
  const bool upload = request.data[0] == 0x40;
  const std::string what = std::string(upload ? "SDO read " : "SDO write ") + obj_text(index, sub);
  if (d.bus->send(request) != SendStatus::Ok) {
    error = drive_label(i) + ": " + what + ": send failed";
    return false;
  }
  const auto deadline = Clock::now() + cfg_.sdo_timeout;
  can_frame f{};
  const std::size_t b = d.cfg.bus_index;
  while (d.bus->receive(f, deadline) == RecvStatus::Ok) {
    if (f.can_id != co::sdo_tx_id(d.cfg.node_id)) {
      handle_frame(b, f, false);  // heartbeats/EMCY during configuration are still recorded
      continue;
    }
    const auto m = co::decode_sdo(f, true);
    if (m.obj.index != index || m.obj.sub != sub) continue;  // stale answer to an earlier request
    if (m.kind == co::SdoKind::Abort) {
      error = drive_label(i) + ": " + what + " aborted: " + hex(m.abort_code, 8) + " " + std::string(co::sdo_abort_text(m.abort_code));
      return false;
    }
    if (!upload && m.kind == co::SdoKind::DownloadResponse) return true;
    if (upload && m.kind == co::SdoKind::UploadResponse) {
      if (value != nullptr) *value = m.obj.value;
      return true;
    }
    error = drive_label(i) + ": " + what + ": unexpected SDO response " + hex(f.data[0], 2);
    return false;
  }
  error = drive_label(i) + ": " + what + ": no answer within " + std::to_string(cfg_.sdo_timeout.count()) + " ms";
  return false;
}

bool Master::sdo_write(std::size_t i, std::uint16_t index, std::uint8_t sub, std::uint32_t value, std::uint8_t size,
                       std::string& error) {
  return sdo_transfer(i, co::sdo_download_request(drives_[i].cfg.node_id, {index, sub, value, size}), nullptr, error);
}
bool Master::sdo_read(std::size_t i, std::uint16_t index, std::uint8_t sub, std::uint32_t& value, std::string& error) {
  return sdo_transfer(i, co::sdo_upload_request(drives_[i].cfg.node_id, index, sub), &value, error);
}

bool Master::configure_drive(std::size_t i, std::string& error) {
  const DriveRt& d = drives_[i];
  auto w = [&](std::uint16_t index, std::uint8_t sub, std::uint32_t v, std::uint8_t size) {
    return sdo_write(i, index, sub, v, size, error);
  };
  if (cfg_.configure_pdos) {
    // CiA 301 §7.4.7 mapping procedure: invalidate PDO, set type, clear map, write entries,
    // set count, validate PDO.
    for (int dir = 0; dir < 2; ++dir) {
      for (unsigned n = 0; n < 4; ++n) {
        const auto& p = dir == 0 ? d.cfg.pdos.rpdo[n] : d.cfg.pdos.tpdo[n];
        const auto comm = static_cast<std::uint16_t>((dir == 0 ? co::kRpdoCommBase : co::kTpdoCommBase) + n);
        const auto map = static_cast<std::uint16_t>((dir == 0 ? co::kRpdoMapBase : co::kTpdoMapBase) + n);
        const canid_t id = dir == 0 ? co::rpdo_id(n, d.cfg.node_id) : co::tpdo_id(n, d.cfg.node_id);
        if (!w(comm, co::kCommSubCobId, id | co::kCobIdInvalid, 4)) return false;
        if (!p.enabled) continue;
        if (!w(comm, co::kCommSubTransType, p.trans_type, 1)) return false;
        if (dir == 1 && p.sync_start != 0 && !w(comm, co::kCommSubSyncStart, p.sync_start, 1)) return false;
        if (!w(map, 0, 0, 1)) return false;
        for (unsigned k = 0; k < p.mapping.count; ++k) {
          if (!w(map, static_cast<std::uint8_t>(k + 1), p.mapping.objects[k].entry(), 4)) return false;
        }
        if (!w(map, 0, p.mapping.count, 1)) return false;
        if (!w(comm, co::kCommSubCobId, id, 4)) return false;
      }
    }
  }
  if (cfg_.set_position_factor) {  // 0x6093: numerator 1, divisor 1 -> user unit = increment
    if (!w(ob::kPositionFactor, 1, 1, 4) || !w(ob::kPositionFactor, 2, 1, 4)) return false;
  }
  if (cfg_.verify_rated_current) {
    std::uint32_t rated_mA = 0;
    if (!sdo_read(i, ob::kMotorRatedCurrent, 0, rated_mA, error)) return false;
    const double want_mA = 1000.0 * d.cfg.scaling.rated_current_A;
    if (std::abs(static_cast<double>(rated_mA) - want_mA) > 0.01 * want_mA) {
      error = drive_label(i) + ": motor rated current 0x6075 = " + std::to_string(rated_mA) + " mA but the scaling says " +
              std::to_string(want_mA / 1000.0) + " A: current and torque per-mille would be misread";
      return false;
    }
  }
  const auto mode = static_cast<std::uint8_t>(d.cfg.mode);
  if (!w(ob::kModesOfOperation, 0, mode, 1)) return false;
  // The drive confirms the mode in 0x6061 (modes of operation display).
  const auto until = Clock::now() + cfg_.state_timeout;
  std::uint32_t shown = 0xFF;
  while (true) {
    if (!sdo_read(i, ob::kModesDisplay, 0, shown, error)) return false;
    if (static_cast<std::uint8_t>(shown) == mode) return true;
    if (Clock::now() > until) {
      error = drive_label(i) + ": modes of operation display 0x6061 shows " + std::to_string(static_cast<std::int8_t>(shown)) +
              ", expected " + std::to_string(mode);
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

// ---------------------------------------------------------------- startup / shutdown ------------
bool Master::run_state_machine(Goal g, std::string& error) {
  const bool enable = g == Goal::Enabled;
  phase_ = enable ? Phase::Enabling : Phase::Disabling;
  const State goal = enable ? State::OperationEnabled : State::SwitchOnDisabled;
  const auto reached = [&](const DriveActual& a) {
    if (a.freshness != Freshness::Fresh) return false;
    return a.state == goal || (g == Goal::DisabledOrFault && a.state == State::Fault);
  };
  const auto until = Clock::now() + cfg_.state_timeout;
  Targets zero{};
  Actuals act{};
  auto next = Clock::now();
  while (true) {
    next += cfg_.period;
    if (cfg_.sync_last) std::this_thread::sleep_until(next - cfg_.period);  // collect() does not wait: pace here
    (void)cycle(zero, act, next - cfg_.period / 4);
    bool all = true;
    for (std::size_t i = 0; i < drives_.size(); ++i) {
      if (!reached(act.drive[i])) all = false;
    }
    if (all) return true;
    if (Clock::now() > until) {
      std::string who;
      for (std::size_t i = 0; i < drives_.size(); ++i) {
        const auto& a = act.drive[i];
        // At the goal but its last TPDO1 was not in time (loaded host): not the reason.
        if (reached(a) || (a.state == goal && drives_[i].health.fresh > 0)) continue;
        if (!who.empty()) who += "; ";
        if (drives_[i].health.fresh == 0) {
          who += drive_label(i) + ": no TPDO1 received";
        } else {
          // What the drive should have done with our last controlword (the same drive_step the
          // emulator runs), so the message tells "drive ignores us" from "drive in a fault".
          const auto expect = cia402::drive_step({a.state, drives_[i].last_cw, drives_[i].last_cw});
          who += drive_label(i) + ": in " + std::string(cia402::state_name(a.state)) + " (statusword " + hex(a.statusword, 4) +
                 "), controlword " + hex(drives_[i].last_cw, 4) + " should give " + std::string(cia402::state_name(expect.state));
        }
      }
      if (who.empty()) who = "every drive reached it, but not all TPDO1s arrived in time in one cycle";
      error = std::string(g == Goal::Disabled ? "shutdown" : "startup") + ": not " + std::string(cia402::state_name(goal)) +
              (g == Goal::DisabledOrFault ? " (or fault)" : "") + " after " +
              std::to_string(std::chrono::duration_cast<std::chrono::milliseconds>(cfg_.state_timeout).count()) + " ms: " + who;
      return false;
    }
    std::this_thread::sleep_until(next);
  }
}

bool Master::startup(std::string& error, bool enable) {
  phase_ = Phase::Idle;
  set_power(Power::disable);
  for (std::size_t i = 0; i < drives_.size(); ++i) {
    if (drives_[i].bus->send(co::nmt_frame(co::NmtCommand::EnterPreOperational, drives_[i].cfg.node_id)) != SendStatus::Ok) {
      error = drive_label(i) + ": NMT pre-operational: send failed";
      return false;
    }
  }
  for (std::size_t i = 0; i < drives_.size(); ++i) {
    if (!configure_drive(i, error)) return false;
  }
  for (std::size_t i = 0; i < drives_.size(); ++i) {
    if (drives_[i].bus->send(co::nmt_frame(co::NmtCommand::Start, drives_[i].cfg.node_id)) != SendStatus::Ok) {
      error = drive_label(i) + ": NMT start: send failed";
      return false;
    }
  }
  if (!run_state_machine(enable ? Goal::Enabled : Goal::DisabledOrFault, error)) {
    phase_ = Phase::Idle;
    return false;
  }
  for (auto& d : drives_) {  // health starts counting with the running phase
    d.health = DriveHealth{};
    d.power_seen = enable ? Power::enable : Power::disable;  // the request startup() fulfilled
    d.walking = false;
  }
  set_power(enable ? Power::enable : Power::disable);
  phase_ = Phase::Running;
  return true;
}

bool Master::shutdown(std::string& error) {
  const bool ok = run_state_machine(Goal::Disabled, error);
  phase_ = Phase::Idle;
  set_power(Power::disable);
  for (std::size_t i = 0; i < drives_.size(); ++i) {
    if (drives_[i].bus->send(co::nmt_frame(co::NmtCommand::EnterPreOperational, drives_[i].cfg.node_id)) != SendStatus::Ok && ok) {
      error = drive_label(i) + ": NMT pre-operational: send failed";
      return false;
    }
  }
  return ok;
}

}  // namespace ff::drivers
