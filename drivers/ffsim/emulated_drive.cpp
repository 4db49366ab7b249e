#include "drivers/ffsim/emulated_drive.hpp"

#include <algorithm>
#include <cmath>

namespace ff::ffsim {
namespace {

namespace co = drivers::canopen;
namespace ob = drivers::cia402::obj;
using drivers::cia402::State;

// Abort codes (canopen.hpp kSdoAborts has their texts).
constexpr std::uint32_t kAbortBadCommand = 0x05040001;
constexpr std::uint32_t kAbortWriteOnly = 0x06010001;
constexpr std::uint32_t kAbortReadOnly = 0x06010002;
constexpr std::uint32_t kAbortNoObject = 0x06020000;
constexpr std::uint32_t kAbortNotMappable = 0x06040041;
constexpr std::uint32_t kAbortPdoTooLong = 0x06040042;
constexpr std::uint32_t kAbortTooLong = 0x06070012;
constexpr std::uint32_t kAbortTooShort = 0x06070013;
constexpr std::uint32_t kAbortNoSub = 0x06090011;
constexpr std::uint32_t kAbortBadValue = 0x06090030;
constexpr std::uint32_t kAbortDeviceState = 0x08000022;

constexpr std::uint32_t kDeviceType = 0x00020192;  // CiA 402 drive (0x0192), servo (0x0002)
constexpr std::uint32_t kProductCode = 0x46465349;  // "FFSI"
constexpr std::uint16_t kEmcyCommunication = 0x8100;
constexpr std::uint16_t kEmcyPdoLength = 0x8210;

std::int64_t sign_extend(std::uint32_t raw, std::uint8_t size, bool is_signed) {
  if (!is_signed || size >= 8) return raw;
  const unsigned bits = 8U * size;
  std::uint64_t v = raw;
  if (bits < 64 && (v & (std::uint64_t{1} << (bits - 1))) != 0U) v |= ~std::uint64_t{0} << bits;
  return static_cast<std::int64_t>(v);
}

std::int16_t clamp16(std::int64_t v) {
  return static_cast<std::int16_t>(std::clamp<std::int64_t>(v, -32768, 32767));
}

}  // namespace

std::optional<EmulatedDrive> EmulatedDrive::make(const DriveSpec& spec, std::string& error) {
  if (!co::valid_node_id(spec.node_id)) {
    error = "drive " + spec.name + ": node id " + std::to_string(spec.node_id) + " is not 1..127";
    return std::nullopt;
  }
  auto s = drivers::cia402::Scaling::make(spec.scaling, error);
  if (!s) {
    error = "drive " + spec.name + ": " + error;
    return std::nullopt;
  }
  if (!(spec.heartbeat_period_ms >= 0) || spec.heartbeat_period_ms > 65535) {
    error = "drive " + spec.name + ": heartbeat period must be 0..65535 ms";
    return std::nullopt;
  }
  EmulatedDrive d;
  d.spec_ = spec;
  d.scaling_ = *s;
  d.reset_application();
  return d;
}

void EmulatedDrive::reset_communication() {
  heartbeat_ms_ = static_cast<std::uint16_t>(std::lround(spec_.heartbeat_period_ms));
  const drivers::DrivePdos factory = drivers::default_pdos(drivers::cia402::Mode::CyclicSyncTorque);
  for (unsigned n = 0; n < 4; ++n) {
    for (int dir = 0; dir < 2; ++dir) {
      const drivers::PdoConfig& c = dir == 0 ? factory.rpdo[n] : factory.tpdo[n];
      Pdo& p = dir == 0 ? rpdo_[n] : tpdo_[n];
      p = Pdo{};
      const canid_t id = dir == 0 ? co::rpdo_id(n, spec_.node_id) : co::tpdo_id(n, spec_.node_id);
      p.cob_id = id | (c.enabled ? 0U : co::kCobIdInvalid);
      p.trans_type = c.trans_type;
      p.sync_start = c.sync_start;
      p.mapping = c.mapping;
      for (unsigned k = 0; k < c.mapping.count; ++k) p.entry[k] = c.mapping.objects[k].entry();
    }
  }
  staged_ = {};
  error_register_ = 0;
  rx_since_sync_ = {};
  rpdo_armed_ = false;
}

void EmulatedDrive::reset_application() {
  reset_communication();
  state_ = State::NotReadyToSwitchOn;
  cw_ = cw_prev_ = 0;
  target_torque_ = torque_offset_ = 0;
  target_pos_ = 0;
  quick_stop_option_ = 2;
  mode_ = 0;
  pos_num_ = pos_div_ = 1;
  fault_pending_ = false;
  update_command();
}

void EmulatedDrive::boot(FrameSink& tx, Clock::time_point now) {
  send(tx, co::heartbeat_frame(spec_.node_id, co::NmtState::BootUp));
  nmt_ = co::NmtState::PreOperational;
  // Self-test done at once: transition 1.
  state_ = drivers::cia402::drive_step({state_, cw_, cw_prev_}).state;
  next_heartbeat_ = now + std::chrono::microseconds(static_cast<std::int64_t>(heartbeat_ms_) * 1000);
  last_sync_ = last_rpdo_ = now;
  update_command();
}

std::uint16_t EmulatedDrive::statusword() const noexcept {
  return drivers::cia402::encode_statusword(state_);
}

std::int32_t EmulatedDrive::to_user(std::int32_t counts) const noexcept {
  const double u = static_cast<double>(counts) * pos_div_ / pos_num_;
  return static_cast<std::int32_t>(std::clamp(std::llround(u), -2147483648LL, 2147483647LL));
}
std::int32_t EmulatedDrive::from_user(std::int32_t user) const noexcept {
  const double c = static_cast<double>(user) * pos_num_ / pos_div_;
  return static_cast<std::int32_t>(std::clamp(std::llround(c), -2147483648LL, 2147483647LL));
}

// ---------------------------------------------------------------- object dictionary ----------
std::uint32_t EmulatedDrive::object_info(std::uint16_t index, std::uint8_t sub, ObjInfo& info) const noexcept {
  auto single = [&](std::uint8_t size, bool sgn, bool w) -> std::uint32_t {
    if (sub != 0) return kAbortNoSub;
    info = {size, sgn, w, true};
    return 0;
  };
  if (index >= co::kRpdoCommBase && index < co::kRpdoCommBase + 4) {
    if (sub == 0) { info = {1, false, false, true}; return 0; }
    if (sub == co::kCommSubCobId) { info = {4, false, true, true}; return 0; }
    if (sub == co::kCommSubTransType) { info = {1, false, true, true}; return 0; }
    return kAbortNoSub;
  }
  if (index >= co::kTpdoCommBase && index < co::kTpdoCommBase + 4) {
    if (sub == 0) { info = {1, false, false, true}; return 0; }
    if (sub == co::kCommSubCobId) { info = {4, false, true, true}; return 0; }
    if (sub == co::kCommSubTransType || sub == co::kCommSubSyncStart) { info = {1, false, true, true}; return 0; }
    if (sub == 3 || sub == 5) { info = {2, false, true, true}; return 0; }  // inhibit time, event timer
    return kAbortNoSub;
  }
  if ((index >= co::kRpdoMapBase && index < co::kRpdoMapBase + 4) || (index >= co::kTpdoMapBase && index < co::kTpdoMapBase + 4)) {
    if (sub == 0) { info = {1, false, true, true}; return 0; }
    if (sub <= co::kMaxMapped) { info = {4, false, true, true}; return 0; }
    return kAbortNoSub;
  }
  if (index == spec_.temperature_index) return single(2, true, false);
  switch (index) {
    case 0x1000: return single(4, false, false);
    case 0x1001: return single(1, false, false);
    case 0x603F: return single(2, false, false);  // error code (UNSIGNED16, ro)
    case 0x1017: return single(2, false, true);
    case 0x1018:
      if (sub == 0) { info = {1, false, false, true}; return 0; }
      if (sub <= 4) { info = {4, false, false, true}; return 0; }
      return kAbortNoSub;
    case ob::kControlword: return single(2, false, true);
    case ob::kStatusword: return single(2, false, false);
    case ob::kQuickStopOption: return single(2, true, true);
    case ob::kModesOfOperation: return single(1, true, true);
    case ob::kModesDisplay: return single(1, true, false);
    case ob::kPositionActual: return single(4, true, false);
    case ob::kVelocityActual: return single(4, true, false);
    case ob::kTargetTorque: return single(2, true, true);
    case ob::kMotorRatedCurrent: return single(4, false, false);
    case ob::kMotorRatedTorque: return single(4, false, false);
    case ob::kTorqueActual: return single(2, true, false);
    case ob::kCurrentActual: return single(2, true, false);
    case ob::kTargetPosition: return single(4, true, true);
    case ob::kTorqueOffset: return single(2, true, true);
    case ob::kPositionFactor:
      if (sub == 0) { info = {1, false, false, true}; return 0; }
      if (sub <= 2) { info = {4, false, true, true}; return 0; }
      return kAbortNoSub;
    case 0x6502: return single(4, false, false);  // supported drive modes
    default: return kAbortNoObject;
  }
}

std::int64_t EmulatedDrive::read_object(std::uint16_t index, std::uint8_t sub) const noexcept {
  if (index >= co::kRpdoCommBase && index < co::kRpdoCommBase + 4) {
    const Pdo& p = rpdo_[index - co::kRpdoCommBase];
    return sub == 0 ? 2 : sub == co::kCommSubCobId ? p.cob_id : p.trans_type;
  }
  if (index >= co::kTpdoCommBase && index < co::kTpdoCommBase + 4) {
    const Pdo& p = tpdo_[index - co::kTpdoCommBase];
    switch (sub) {
      case 0: return 6;
      case co::kCommSubCobId: return p.cob_id;
      case co::kCommSubTransType: return p.trans_type;
      case 3: return p.inhibit_100us;
      case 5: return p.event_timer_ms;
      default: return p.sync_start;
    }
  }
  const bool rmap = index >= co::kRpdoMapBase && index < co::kRpdoMapBase + 4;
  if (rmap || (index >= co::kTpdoMapBase && index < co::kTpdoMapBase + 4)) {
    const Pdo& p = rmap ? rpdo_[index - co::kRpdoMapBase] : tpdo_[index - co::kTpdoMapBase];
    return sub == 0 ? p.mapping.count : p.entry[sub - 1];
  }
  const auto& sc = scaling_.config();
  if (index == spec_.temperature_index) return drivers::cia402::Scaling::temp_decidegC(meas_.temp_C);
  switch (index) {
    case 0x1000: return kDeviceType;
    case 0x1001: return error_register_;
    case 0x603F: return last_emcy_;  // CiA 402 error code: the last EMCY's (0 after the fault reset)
    case 0x1017: return heartbeat_ms_;
    case 0x1018: return sub == 0 ? 4 : sub == 2 ? kProductCode : sub == 3 ? 1 : sub == 4 ? spec_.node_id : 0;
    case ob::kControlword: return cw_;
    case ob::kStatusword: return statusword();
    case ob::kQuickStopOption: return quick_stop_option_;
    case ob::kModesOfOperation: return mode_;
    case ob::kModesDisplay: return mode_;
    case ob::kPositionActual: return to_user(scaling_.pos_counts(meas_.q_rad));
    case ob::kVelocityActual: return to_user(scaling_.vel_counts_s(meas_.dq_rad_s));
    case ob::kTargetTorque: return target_torque_;
    case ob::kMotorRatedCurrent: return std::llround(1000.0 * sc.rated_current_A);
    case ob::kMotorRatedTorque: return std::llround(1000.0 * scaling_.rated_joint_torque_Nm());
    case ob::kTorqueActual:  // nominal Kt x measured current: the same per-mille as the current
    case ob::kCurrentActual: return scaling_.current_permille(meas_.current_A);
    case ob::kTargetPosition: return target_pos_;
    case ob::kTorqueOffset: return torque_offset_;
    case ob::kPositionFactor: return sub == 0 ? 2 : sub == 1 ? pos_num_ : pos_div_;
    case 0x6502: return (1U << 7) | (1U << 9);  // CSP, CST
    default: return 0;
  }
}

bool EmulatedDrive::mappable(bool rx, const co::MappedObject& o) const noexcept {
  if (o.sub != 0) return false;
  auto is = [&](std::uint16_t idx, std::uint8_t bits) { return o.index == idx && o.bits == bits; };
  if (rx) {
    return is(ob::kControlword, 16) || is(ob::kTargetTorque, 16) || is(ob::kTargetPosition, 32) ||
           is(ob::kTorqueOffset, 16) || is(ob::kModesOfOperation, 8);
  }
  return is(ob::kStatusword, 16) || is(ob::kPositionActual, 32) || is(ob::kVelocityActual, 32) ||
         is(ob::kTorqueActual, 16) || is(ob::kCurrentActual, 16) || is(ob::kModesDisplay, 8) ||
         is(spec_.temperature_index, 16) || is(ob::kTargetTorque, 16) || is(ob::kControlword, 16);
}

std::uint32_t EmulatedDrive::write_pdo_object(bool rx, unsigned n, bool map, std::uint8_t sub, std::uint32_t v) {
  Pdo& p = rx ? rpdo_[n] : tpdo_[n];
  if (!map) {
    if (sub == co::kCommSubCobId) {
      // CiA 301 COB-ID: bit 31 = not valid, bit 30 = no RTR, bit 29 = 29-bit id (refused).
      if ((v & 0x20000000U) != 0U || (v & 0x1FFFF800U) != 0U) return kAbortBadValue;
      if (p.valid() && (v & co::kCobIdInvalid) == 0U && (v & CAN_SFF_MASK) != (p.cob_id & CAN_SFF_MASK)) return kAbortBadValue;
      p.cob_id = v & (co::kCobIdInvalid | CAN_SFF_MASK);
      p.have_last = false;
      p.sync_count = 0;
      return 0;
    }
    if (sub == co::kCommSubTransType) {
      if (v > co::kTransSyncMax && v != co::kTransEventVendor && v != co::kTransEventProfile) return kAbortBadValue;
      p.trans_type = static_cast<std::uint8_t>(v);
      return 0;
    }
    if (sub == co::kCommSubSyncStart) {
      if (v > co::kTransSyncMax) return kAbortBadValue;
      p.sync_start = static_cast<std::uint8_t>(v);
      return 0;
    }
    if (sub == 3) { p.inhibit_100us = static_cast<std::uint16_t>(v); return 0; }
    if (sub == 5) { p.event_timer_ms = static_cast<std::uint16_t>(v); return 0; }
    return kAbortNoSub;
  }
  // Mapping (CiA 301 §7.4.7): only while the PDO is invalid; entries only while sub 0 is 0.
  if (p.valid()) return kAbortDeviceState;
  if (sub == 0) {
    if (v > co::kMaxMapped) return kAbortBadValue;
    co::PdoMapping m;
    for (unsigned k = 0; k < v; ++k) {
      const std::uint32_t e = p.entry[k];
      const co::MappedObject o{static_cast<std::uint16_t>(e >> 16), static_cast<std::uint8_t>(e >> 8), static_cast<std::uint8_t>(e), false};
      if (!mappable(rx, o)) return kAbortNotMappable;
      ObjInfo info;
      (void)object_info(o.index, o.sub, info);
      m.objects[k] = {o.index, o.sub, o.bits, info.is_signed};
      m.count = static_cast<std::uint8_t>(k + 1);
      if (m.total_bits() > 64) return kAbortPdoTooLong;
    }
    p.mapping = m;
    return 0;
  }
  if (p.mapping.count != 0) return kAbortDeviceState;
  const co::MappedObject o{static_cast<std::uint16_t>(v >> 16), static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v), false};
  if (!mappable(rx, o)) return kAbortNotMappable;
  p.entry[sub - 1] = v;
  return 0;
}

std::uint32_t EmulatedDrive::write_object(std::uint16_t index, std::uint8_t sub, std::uint32_t raw, std::uint8_t size,
                                          FrameSink& tx, Clock::time_point now) {
  ObjInfo info;
  if (const std::uint32_t a = object_info(index, sub, info); a != 0) return a;
  if (!info.writable) return kAbortReadOnly;
  if (size != 0 && size > info.size) return kAbortTooLong;
  if (size != 0 && size < info.size) return kAbortTooShort;
  const std::int64_t v = sign_extend(raw, info.size, info.is_signed);
  if (index >= co::kRpdoCommBase && index < co::kRpdoCommBase + 4) return write_pdo_object(true, index - co::kRpdoCommBase, false, sub, raw);
  if (index >= co::kTpdoCommBase && index < co::kTpdoCommBase + 4) return write_pdo_object(false, index - co::kTpdoCommBase, false, sub, raw);
  if (index >= co::kRpdoMapBase && index < co::kRpdoMapBase + 4) return write_pdo_object(true, index - co::kRpdoMapBase, true, sub, raw);
  if (index >= co::kTpdoMapBase && index < co::kTpdoMapBase + 4) return write_pdo_object(false, index - co::kTpdoMapBase, true, sub, raw);
  switch (index) {
    case 0x1017:
      heartbeat_ms_ = static_cast<std::uint16_t>(raw);
      next_heartbeat_ = now + std::chrono::milliseconds(heartbeat_ms_);
      return 0;
    case ob::kControlword: {  // acts at once (as an asynchronous PDO would)
      Staged s;
      s.set = 1;
      s.cw = static_cast<std::uint16_t>(raw);
      apply(s, tx, now);
      step_state(tx, false);
      return 0;
    }
    case ob::kQuickStopOption:
      if (v < 0 || v > 8) return kAbortBadValue;
      quick_stop_option_ = static_cast<std::int16_t>(v);
      return 0;
    case ob::kModesOfOperation:
      if (v != static_cast<std::int8_t>(drivers::cia402::Mode::CyclicSyncTorque) &&
          v != static_cast<std::int8_t>(drivers::cia402::Mode::CyclicSyncPosition))
        return kAbortBadValue;
      mode_ = static_cast<std::int8_t>(v);
      update_command();
      return 0;
    case ob::kTargetTorque: target_torque_ = static_cast<std::int16_t>(v); update_command(); return 0;
    case ob::kTorqueOffset: torque_offset_ = static_cast<std::int16_t>(v); update_command(); return 0;
    case ob::kTargetPosition: target_pos_ = static_cast<std::int32_t>(v); update_command(); return 0;
    case ob::kPositionFactor:
      if (raw == 0) return kAbortBadValue;
      (sub == 1 ? pos_num_ : pos_div_) = raw;
      return 0;
    default: return kAbortReadOnly;
  }
}

// ---------------------------------------------------------------- frames ---------------------
void EmulatedDrive::sdo(const can_frame& f, FrameSink& tx, Clock::time_point now) {
  const auto m = co::decode_sdo(f, false);
  const std::uint8_t node = spec_.node_id;
  const canid_t reply = co::sdo_tx_id(node);
  switch (m.kind) {
    case co::SdoKind::DownloadRequest: {
      const std::uint32_t a = write_object(m.obj.index, m.obj.sub, m.obj.value, (f.data[0] & 0x01U) != 0U ? m.obj.size : 0, tx, now);
      send(tx, a == 0 ? co::sdo_download_response(node, m.obj.index, m.obj.sub) : co::sdo_abort(reply, m.obj.index, m.obj.sub, a));
      return;
    }
    case co::SdoKind::UploadRequest: {
      ObjInfo info;
      std::uint32_t a = object_info(m.obj.index, m.obj.sub, info);
      if (a == 0 && !info.readable) a = kAbortWriteOnly;
      if (a != 0) {
        send(tx, co::sdo_abort(reply, m.obj.index, m.obj.sub, a));
        return;
      }
      const auto v = static_cast<std::uint32_t>(read_object(m.obj.index, m.obj.sub));
      send(tx, co::sdo_upload_response(node, {m.obj.index, m.obj.sub, v, info.size}));
      return;
    }
    case co::SdoKind::Abort: return;  // the client gave up: nothing to answer
    case co::SdoKind::Malformed: return;
    default: send(tx, co::sdo_abort(reply, m.obj.index, m.obj.sub, kAbortBadCommand)); return;
  }
}

void EmulatedDrive::apply(const Staged& s, FrameSink&, Clock::time_point) {
  if ((s.set & 1U) != 0U) cw_ = s.cw;
  if ((s.set & 2U) != 0U) target_torque_ = s.torque;
  if ((s.set & 4U) != 0U) target_pos_ = s.pos;
  if ((s.set & 8U) != 0U) torque_offset_ = s.offset;
  if ((s.set & 16U) != 0U && (s.mode == 8 || s.mode == 10)) mode_ = s.mode;
}

void EmulatedDrive::rpdo(unsigned n, const can_frame& f, FrameSink& tx, Clock::time_point now) {
  const Pdo& p = rpdo_[n];
  std::array<std::int64_t, co::kMaxMapped> v{};
  if (f.len < p.mapping.dlc() || !co::unpack_pdo(p.mapping, f, v)) {
    if (!bad_rpdo_reported_) emcy(kEmcyPdoLength, 0x11, static_cast<std::uint8_t>(n + 1), tx);  // once per bad streak
    bad_rpdo_reported_ = true;
    return;
  }
  bad_rpdo_reported_ = false;
  last_rpdo_ = now;
  if (p.trans_type >= 1 && p.trans_type <= co::kTransSyncMax) {
    ++rx_since_sync_[n];
    rpdo_armed_ = true;
  }
  Staged& s = staged_;
  for (unsigned k = 0; k < p.mapping.count; ++k) {
    switch (p.mapping.objects[k].index) {
      case ob::kControlword: s.cw = static_cast<std::uint16_t>(v[k]); s.set |= 1U; break;
      case ob::kTargetTorque: s.torque = static_cast<std::int16_t>(v[k]); s.set |= 2U; break;
      case ob::kTargetPosition: s.pos = static_cast<std::int32_t>(v[k]); s.set |= 4U; break;
      case ob::kTorqueOffset: s.offset = static_cast<std::int16_t>(v[k]); s.set |= 8U; break;
      case ob::kModesOfOperation: s.mode = static_cast<std::int8_t>(v[k]); s.set |= 16U; break;
      default: break;
    }
  }
  if (p.trans_type == co::kTransEventVendor || p.trans_type == co::kTransEventProfile) {  // acts now
    const Staged now_s = staged_;
    staged_ = {};
    apply(now_s, tx, now);
    step_state(tx, false);
    update_command();
  }
}

void EmulatedDrive::on_frame(const can_frame& f, FrameSink& tx, Clock::time_point now) {
  if (silent_ || (f.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) != 0U) return;
  const auto info = co::classify(f.can_id);
  if (info.kind == co::CobKind::Nmt) {
    if (f.len != 2 || (f.data[1] != 0 && f.data[1] != spec_.node_id)) return;
    switch (static_cast<co::NmtCommand>(f.data[0])) {
      case co::NmtCommand::Start:
        if (nmt_ != co::NmtState::Operational) rpdo_armed_ = false;
        nmt_ = co::NmtState::Operational;
        break;
      case co::NmtCommand::Stop: nmt_ = co::NmtState::Stopped; break;
      case co::NmtCommand::EnterPreOperational: nmt_ = co::NmtState::PreOperational; break;
      case co::NmtCommand::ResetNode: reset_application(); boot(tx, now); return;
      case co::NmtCommand::ResetCommunication: reset_communication(); boot(tx, now); return;
      default: return;
    }
    return;
  }
  if (nmt_ == co::NmtState::Stopped) return;
  if (info.kind == co::CobKind::SdoRx && info.node == spec_.node_id) {
    if (!sdo_mute_) sdo(f, tx, now);
    return;
  }
  if (nmt_ != co::NmtState::Operational) return;
  for (unsigned n = 0; n < 4; ++n) {
    if (rpdo_[n].valid() && (rpdo_[n].cob_id & CAN_SFF_MASK) == f.can_id) {
      rpdo(n, f, tx, now);
      return;
    }
  }
}

void EmulatedDrive::step_state(FrameSink& tx, bool at_sync) {
  drivers::cia402::DriveInputs in;
  in.state = state_;
  in.controlword = cw_;
  in.previous_controlword = cw_prev_;
  in.fault_present = fault_pending_;
  in.quick_stop_done = at_sync && quick_stop_option_ <= 4;  // the brake stops at once
  const State before = state_;
  state_ = drivers::cia402::drive_step(in).state;
  if (state_ == State::FaultReactionActive) {  // the reaction (brake) is done at once
    fault_pending_ = false;
    state_ = drivers::cia402::drive_step({state_, cw_, cw_}).state;
  }
  if (before == State::Fault && state_ == State::SwitchOnDisabled) {
    error_register_ = 0;
    emcy(0x0000, 0, 0, tx);  // error reset
  }
  cw_prev_ = cw_;
  update_command();
}

void EmulatedDrive::update_command() noexcept {
  DriveCommand c;
  if (state_ == State::OperationEnabled) {
    c.brake = false;
    if (mode_ == static_cast<std::int8_t>(drivers::cia402::Mode::CyclicSyncPosition)) {
      const double rated = scaling_.rated_joint_torque_Nm();
      const double kp = 10.0 * rated, kd = 0.2 * rated;
      const double q_target = scaling_.q_rad(from_user(target_pos_));
      const double tau = kp * (q_target - meas_.q_rad) - kd * meas_.dq_rad_s + scaling_.tau_Nm(torque_offset_);
      c.current_A = tau / scaling_.config().kt_joint_Nm_per_A;
    } else if (mode_ == static_cast<std::int8_t>(drivers::cia402::Mode::CyclicSyncTorque)) {
      c.current_A = scaling_.i_A(clamp16(std::int64_t{target_torque_} + torque_offset_));
    }
  }
  cmd_ = c;
}

can_frame EmulatedDrive::tpdo_frame(unsigned n) const noexcept {
  const Pdo& p = tpdo_[n];
  std::array<std::int64_t, co::kMaxMapped> v{};
  for (unsigned k = 0; k < p.mapping.count; ++k) v[k] = read_object(p.mapping.objects[k].index, p.mapping.objects[k].sub);
  can_frame f{};
  f.can_id = p.cob_id & CAN_SFF_MASK;
  f.len = co::pack_pdo(p.mapping, std::span<const std::int64_t>(v.data(), p.mapping.count), f.data);
  return f;
}

void EmulatedDrive::send_tpdos(bool at_sync, std::uint8_t counter, bool has_counter, FrameSink& tx, Clock::time_point now) {
  if (nmt_ != co::NmtState::Operational) return;
  for (unsigned n = 0; n < 4; ++n) {
    Pdo& p = tpdo_[n];
    if (!p.valid() || p.mapping.count == 0) continue;
    const std::uint8_t t = p.trans_type;
    bool due = false;
    if (t >= 1 && t <= co::kTransSyncMax) {
      if (!at_sync) continue;
      if (has_counter) {
        due = co::tpdo_due(t, p.sync_start, counter);
      } else {
        due = p.sync_count % t == 0;
        ++p.sync_count;
      }
    } else {
      const can_frame f = tpdo_frame(n);
      const bool changed = !p.have_last || f.len != p.last.len || !std::equal(f.data, f.data + f.len, p.last.data);
      if (t == 0) {
        due = at_sync && changed;
      } else {
        const bool timer = p.event_timer_ms != 0 && now - p.last_sent >= std::chrono::milliseconds(p.event_timer_ms);
        const bool inhibit = now - p.last_sent < std::chrono::microseconds(100 * std::int64_t{p.inhibit_100us});
        due = (changed || timer) && !inhibit;
      }
    }
    if (!due) continue;
    const can_frame f = tpdo_frame(n);
    send(tx, f);
    p.last = f;
    p.have_last = true;
    p.last_sent = now;
  }
}

void EmulatedDrive::on_sync(std::uint8_t counter, bool has_counter, const DriveMeasurement& m, FrameSink& tx,
                            Clock::time_point now) {
  sync_check_ = {};
  if (silent_ || nmt_ == co::NmtState::Stopped) return;
  last_sync_ = now;
  meas_ = m;
  // 1. synchronous RPDO values received since the previous SYNC take effect.
  const Staged s = staged_;
  staged_ = {};
  apply(s, tx, now);
  // 2. power state machine, 3. command.
  step_state(tx, true);
  // Lockstep: the set-points that act from now on are those of exactly one master cycle.
  SyncCheck c;
  c.counted = rpdo_armed_ && nmt_ == co::NmtState::Operational && state_ == State::OperationEnabled;
  for (unsigned n = 0; n < 4; ++n) {
    const Pdo& p = rpdo_[n];
    if (!p.valid() || p.mapping.count == 0 || p.trans_type < 1 || p.trans_type > co::kTransSyncMax) continue;
    if (rx_since_sync_[n] == 0) c.missing = static_cast<std::uint8_t>(c.missing | (1U << n));
    if (rx_since_sync_[n] > 1) c.overwritten = static_cast<std::uint8_t>(c.overwritten | (1U << n));
  }
  sync_check_ = c;
  rx_since_sync_ = {};
  // 4. TPDOs.
  send_tpdos(true, counter, has_counter, tx, now);
}

void EmulatedDrive::tick(const DriveMeasurement& m, FrameSink& tx, Clock::time_point now) {
  meas_.temp_C = m.temp_C;  // for SDO reads between SYNCs; positions stay those of the last SYNC
  // A silent drive sends nothing (send() drops it) and hears nothing, so its watchdog trips.
  if (heartbeat_ms_ != 0 && now >= next_heartbeat_) {
    send(tx, co::heartbeat_frame(spec_.node_id, nmt_));
    next_heartbeat_ += std::chrono::milliseconds(heartbeat_ms_);
    if (next_heartbeat_ < now) next_heartbeat_ = now + std::chrono::milliseconds(heartbeat_ms_);
  }
  const auto wd = spec_.watchdog_timeout;
  if (state_ == State::OperationEnabled && wd.count() > 0) {
    const bool no_sync = now - last_sync_ > wd;
    const bool no_rpdo = now - last_rpdo_ > wd;
    if (no_sync || no_rpdo) {
      ++watchdog_trips_;
      fault_pending_ = true;
      emcy(kEmcyCommunication, 0x11, no_sync ? 1 : 2, tx);
      step_state(tx, false);
    }
  }
  send_tpdos(false, 0, false, tx, now);
}

void EmulatedDrive::emcy(std::uint16_t code, std::uint8_t reg_bits, std::uint8_t vendor0, FrameSink& tx) {
  error_register_ = code == 0 ? 0 : static_cast<std::uint8_t>(error_register_ | reg_bits | 0x01U);
  last_emcy_ = code;
  co::Emcy e;
  e.code = code;
  e.error_register = error_register_;
  e.vendor[0] = vendor0;
  send(tx, co::emcy_frame(spec_.node_id, e));
}

void EmulatedDrive::inject_emcy(std::uint16_t code, FrameSink& tx) {
  std::uint8_t reg = 0x01;
  switch (code & 0xF000U) {
    case 0x2000: reg |= 0x02; break;  // current
    case 0x3000: reg |= 0x04; break;  // voltage
    case 0x4000: reg |= 0x08; break;  // temperature
    case 0x8000: reg |= 0x10; break;  // communication
    default: break;
  }
  emcy(code, reg, 0, tx);
  if (code != 0 && state_ != State::Fault) {
    fault_pending_ = true;
    step_state(tx, false);
  }
}

void EmulatedDrive::set_silent(bool on, Clock::time_point now) noexcept {
  silent_ = on;
  if (!on) last_sync_ = last_rpdo_ = now;  // back on the bus: the watchdog starts afresh
}

}  // namespace ff::ffsim
