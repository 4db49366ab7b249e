// libFuzzer target: the CANopen / CiA 402 frame decoders (drivers/canopen.hpp,
// drivers/cia402.hpp) on arbitrary frames of every COB-ID class. The input is a sequence of
// 13-byte records: can_id (u32 LE, flags included), len, data[8].
// Contract checked: classify() is total and consistent with the id builders; each class's
// decoder accepts exactly the lengths CiA 301 allows; what decodes re-encodes to the same
// frame (EMCY, heartbeat, expedited SDO); PDOs unpack with the default mappings iff the frame
// is long enough, and the scaled values are finite; the CiA 402 state and command tables
// and the drive state machine are total.
#include "drivers/canopen.hpp"
#include "drivers/cia402.hpp"
#include "drivers/pdo_config.hpp"

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>

namespace co = ff::drivers::canopen;
namespace c4 = ff::drivers::cia402;

namespace {

void check(bool ok) {
  if (!ok) std::abort();
}

bool same(const can_frame& a, const can_frame& b) {
  return a.can_id == b.can_id && a.len == b.len && std::memcmp(a.data, b.data, a.len) == 0;
}

void pdo(const can_frame& f, const co::CobInfo& info, const c4::Scaling& s) {
  for (const c4::Mode mode : {c4::Mode::CyclicSyncTorque, c4::Mode::CyclicSyncPosition}) {
    const ff::drivers::DrivePdos p = ff::drivers::default_pdos(mode);
    const auto& cfg = info.kind == co::CobKind::Tpdo ? p.tpdo[info.pdo] : p.rpdo[info.pdo];
    std::array<std::int64_t, co::kMaxMapped> v{};
    const bool ok = co::unpack_pdo(cfg.mapping, f, v);
    check(ok == (f.len >= cfg.mapping.dlc()));
    if (!ok) continue;
    for (unsigned k = 0; k < cfg.mapping.count; ++k) {
      const co::MappedObject& o = cfg.mapping.objects[k];
      if (o.index == c4::obj::kStatusword) {
        const auto w = static_cast<std::uint16_t>(v[k]);
        check(!c4::state_name(c4::decode_state(w)).empty());
      } else if (o.index == c4::obj::kControlword) {
        (void)c4::decode_command(static_cast<std::uint16_t>(v[k]));
      } else if (o.index == c4::obj::kPositionActual) {
        check(std::isfinite(s.q_rad(static_cast<std::int32_t>(v[k]))));
      } else if (o.index == c4::obj::kVelocityActual) {
        check(std::isfinite(s.dq_rad_s(static_cast<std::int32_t>(v[k]))));
      } else if (o.bits == 16) {
        const auto x = static_cast<std::int16_t>(v[k]);
        check(std::isfinite(s.i_A(x)) && std::isfinite(s.tau_Nm(x)) && std::isfinite(c4::Scaling::temp_C(x)));
      }
    }
    // Packing what was unpacked gives the frame's first dlc bytes back.
    std::uint8_t out[8] = {};
    const std::uint8_t n = co::pack_pdo(cfg.mapping, std::span<const std::int64_t>(v.data(), cfg.mapping.count), out);
    check(n == cfg.mapping.dlc() && std::memcmp(out, f.data, n) == 0);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string error;
  const auto scaling = c4::Scaling::make({.encoder_counts_per_motor_rev = 1048576, .gear_ratio = 121,
                                          .polarity = -1, .kt_joint_Nm_per_A = 76, .rated_current_A = 4},
                                         error);
  check(scaling.has_value());
  constexpr std::size_t kRecord = 13;
  for (std::size_t at = 0; at + kRecord <= size; at += kRecord) {
    const std::uint8_t* r = data + at;
    can_frame f{};
    f.can_id = static_cast<canid_t>(co::get_le(r, 4));
    f.len = static_cast<std::uint8_t>(r[4] % 9);  // a classic frame: the bus refuses longer ones
    std::memcpy(f.data, r + 5, 8);
    const co::CobInfo info = co::classify(f.can_id);
    switch (info.kind) {
      case co::CobKind::Nmt: check(f.can_id == co::kNmt); break;
      case co::CobKind::Sync: check(f.can_id == co::kSync); break;
      case co::CobKind::Emcy: {
        check(co::valid_node_id(info.node) && co::emcy_id(info.node) == f.can_id);
        const auto e = co::decode_emcy(f);
        check(e.has_value() == (f.len == 8));
        if (e) {
          check(!co::emcy_entry(e->code).name.empty());
          check(same(co::emcy_frame(info.node, *e), f));
        }
        break;
      }
      case co::CobKind::Tpdo:
      case co::CobKind::Rpdo:
        check(info.pdo < 4 && co::valid_node_id(info.node));
        check((info.kind == co::CobKind::Tpdo ? co::tpdo_id(info.pdo, info.node) : co::rpdo_id(info.pdo, info.node)) ==
              f.can_id);
        pdo(f, info, *scaling);
        break;
      case co::CobKind::SdoTx:
      case co::CobKind::SdoRx: {
        const bool from_server = info.kind == co::CobKind::SdoTx;
        check((from_server ? co::sdo_tx_id(info.node) : co::sdo_rx_id(info.node)) == f.can_id);
        const co::SdoMessage m = co::decode_sdo(f, from_server);
        check((m.kind == co::SdoKind::Malformed) == (f.len != 8));
        if (m.kind == co::SdoKind::DownloadRequest) {
          const can_frame back = co::sdo_download_request(info.node, m.obj);
          check(co::decode_sdo(back, false).obj.value == m.obj.value && back.data[1] == f.data[1] &&
                back.data[2] == f.data[2] && back.data[3] == f.data[3]);
        } else if (m.kind == co::SdoKind::Abort) {
          const can_frame back = co::sdo_abort(f.can_id, m.obj.index, m.obj.sub, m.abort_code);
          check(co::decode_sdo(back, from_server).abort_code == m.abort_code);
        }
        break;
      }
      case co::CobKind::Heartbeat: {
        check(co::heartbeat_id(info.node) == f.can_id);
        const auto s = co::decode_heartbeat(f);
        if (s) check(f.len == 1 && co::decode_heartbeat(co::heartbeat_frame(info.node, *s)) == s);
        break;
      }
      case co::CobKind::Unknown: break;
    }
    // The drive-side state machine is total over every state and controlword pair.
    c4::DriveInputs in;
    in.state = static_cast<c4::State>(f.data[0] % 8);  // every state but Unknown
    in.controlword = static_cast<std::uint16_t>(co::get_le(&f.data[1], 2));
    in.previous_controlword = static_cast<std::uint16_t>(co::get_le(&f.data[3], 2));
    in.fault_present = (f.data[5] & 1U) != 0;
    in.initialised = (f.data[5] & 2U) != 0;
    in.fault_reaction_done = (f.data[5] & 4U) != 0;
    in.quick_stop_done = (f.data[5] & 8U) != 0;
    const c4::DriveStep step = c4::drive_step(in);
    check(step.state != c4::State::Unknown && step.transition <= 16);
    check(c4::decode_state(c4::encode_statusword(step.state)) == step.state);
    (void)co::tpdo_due(f.data[6], f.data[7], f.data[0]);
  }
  return 0;
}
