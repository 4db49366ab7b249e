#pragma once
// A tiny scripted set of CiA 402 drives on the sim bus, for master tests and the benchmark
// (ffsim replaces it later). One thread per bus answers NMT, SDO (expedited, PDO configuration
// parsed and honoured), applies synchronous RPDOs at SYNC through cia402::drive_step (the same
// state machine the master expects) and sends the due TPDOs. Not RT code; test support only.
#include <atomic>
#include <memory>
#include <thread>
#include <vector>

#include "drivers/can_bus.hpp"
#include "drivers/canopen.hpp"
#include "drivers/cia402.hpp"
#include "drivers/pdo_config.hpp"

namespace ff::drivers::testing {

struct FakeDriveSpec {
  std::uint8_t node_id = 1;
  std::uint8_t bus_index = 0;
  std::chrono::microseconds tpdo_delay{0};  // wait this long after SYNC before answering
  std::uint32_t rated_current_mA = 8000;    // 0x6075
  bool ignore_controlword = false;          // a drive that never leaves Switch on disabled
};

class FakeDriveSet {
 public:
  FakeDriveSet(std::vector<std::unique_ptr<CanBus>> buses, std::vector<FakeDriveSpec> specs)
      : buses_(std::move(buses)) {
    for (const auto& s : specs) {
      auto d = std::make_unique<Drive>();
      d->spec = s;
      reset_node(*d);
      drives_.push_back(std::move(d));
    }
  }
  ~FakeDriveSet() { stop(); }
  FakeDriveSet(const FakeDriveSet&) = delete;
  FakeDriveSet& operator=(const FakeDriveSet&) = delete;

  void start() {
    stop_.store(false, std::memory_order_relaxed);
    for (std::size_t b = 0; b < buses_.size(); ++b) threads_.emplace_back([this, b] { run(b); });
  }
  void stop() {
    stop_.store(true, std::memory_order_relaxed);
    for (auto& t : threads_) t.join();
    threads_.clear();
  }
  // Node ids are per bus: these act on that node id on every bus (bus < 0) or on one bus.
  void set_silent(std::uint8_t node, bool on, int bus = -1) {
    for (auto& d : drives_) if (d->spec.node_id == node && (bus < 0 || d->spec.bus_index == bus)) d->silent.store(on, std::memory_order_relaxed);
  }
  void set_fault(std::uint8_t node, bool on, int bus = -1) {
    for (auto& d : drives_) if (d->spec.node_id == node && (bus < 0 || d->spec.bus_index == bus)) d->fault.store(on, std::memory_order_relaxed);
  }
  cia402::State state(std::uint8_t node) { return static_cast<cia402::State>(find(node).state_mirror.load(std::memory_order_relaxed)); }
  std::uint64_t syncs_seen() const { return syncs_.load(std::memory_order_relaxed); }

 private:
  struct Drive {
    FakeDriveSpec spec;
    std::atomic<bool> silent{false}, fault{false};
    std::atomic<std::uint8_t> state_mirror{0};
    canopen::NmtState nmt = canopen::NmtState::PreOperational;
    cia402::State state = cia402::State::NotReadyToSwitchOn;
    DrivePdos pdos;
    std::uint16_t cw = 0, cw_prev = 0;
    std::int16_t torque_pm = 0;
    std::int32_t target_pos = 0, pos = 0, vel = 0;
    std::int8_t mode = 0;
    bool emcy_sent = false;
  };
  Drive& find(std::uint8_t node) {
    for (auto& d : drives_) if (d->spec.node_id == node) return *d;
    throw std::out_of_range("no fake drive with that node id");
  }
  static void reset_node(Drive& d) {
    d.nmt = canopen::NmtState::PreOperational;
    d.state = cia402::State::NotReadyToSwitchOn;
    d.pdos = default_pdos(cia402::Mode::CyclicSyncTorque);  // "factory" mapping
    d.cw = d.cw_prev = 0;
    d.mode = 0;
  }
  static bool is_unsigned(std::uint16_t index) {
    return index == cia402::obj::kControlword || index == cia402::obj::kStatusword;
  }
  void send(std::size_t b, const can_frame& f) { (void)buses_[b]->send(f); }

  void sdo(std::size_t b, Drive& d, const can_frame& f) {
    namespace co = canopen;
    const auto m = co::decode_sdo(f, false);
    const auto node = d.spec.node_id;
    if (m.kind == co::SdoKind::DownloadRequest) {
      const auto i = m.obj.index;
      const auto s = m.obj.sub;
      const auto v = m.obj.value;
      for (unsigned n = 0; n < 4; ++n) {
        for (int dir = 0; dir < 2; ++dir) {
          PdoConfig& p = dir == 0 ? d.pdos.rpdo[n] : d.pdos.tpdo[n];
          const auto comm = (dir == 0 ? co::kRpdoCommBase : co::kTpdoCommBase) + n;
          const auto map = (dir == 0 ? co::kRpdoMapBase : co::kTpdoMapBase) + n;
          if (i == comm && s == co::kCommSubCobId) p.enabled = (v & co::kCobIdInvalid) == 0;
          if (i == comm && s == co::kCommSubTransType) p.trans_type = static_cast<std::uint8_t>(v);
          if (i == comm && s == co::kCommSubSyncStart) p.sync_start = static_cast<std::uint8_t>(v);
          if (i == map && s == 0) p.mapping.count = static_cast<std::uint8_t>(v);
          if (i == map && s >= 1 && s <= co::kMaxMapped) {
            const auto idx = static_cast<std::uint16_t>(v >> 16);
            p.mapping.objects[s - 1] = {idx, static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v), !is_unsigned(idx)};
          }
        }
      }
      if (i == cia402::obj::kModesOfOperation) d.mode = static_cast<std::int8_t>(v);
      send(b, co::sdo_download_response(node, i, s));
    } else if (m.kind == co::SdoKind::UploadRequest) {
      if (m.obj.index == cia402::obj::kModesDisplay) {
        send(b, co::sdo_upload_response(node, {m.obj.index, 0, static_cast<std::uint8_t>(d.mode), 1}));
      } else if (m.obj.index == cia402::obj::kStatusword) {
        send(b, co::sdo_upload_response(node, {m.obj.index, 0, cia402::encode_statusword(d.state), 2}));
      } else if (m.obj.index == cia402::obj::kMotorRatedCurrent) {
        send(b, co::sdo_upload_response(node, {m.obj.index, 0, d.spec.rated_current_mA, 4}));
      } else if (m.obj.index == 0x1000) {
        send(b, co::sdo_upload_response(node, {0x1000, 0, 0x00020192, 4}));  // CiA 402 device
      } else {
        send(b, co::sdo_abort(co::sdo_tx_id(node), m.obj.index, m.obj.sub, 0x06020000));
      }
    } else {
      send(b, co::sdo_abort(co::sdo_tx_id(node), m.obj.index, m.obj.sub, 0x05040001));
    }
  }

  void on_sync(std::size_t b, std::uint8_t counter) {
    namespace co = canopen;
    for (auto& dp : drives_) {
      Drive& d = *dp;
      if (d.spec.bus_index != b || d.silent.load(std::memory_order_relaxed)) continue;
      const bool fault = d.fault.load(std::memory_order_relaxed);
      cia402::DriveInputs in{d.state, d.cw, d.cw_prev, fault};
      d.state = cia402::drive_step(in).state;
      if (d.state == cia402::State::FaultReactionActive) d.state = cia402::drive_step({d.state, d.cw, d.cw, fault}).state;
      d.cw_prev = d.cw;
      d.state_mirror.store(static_cast<std::uint8_t>(d.state), std::memory_order_relaxed);
      if (fault && !d.emcy_sent) {
        send(b, co::emcy_frame(d.spec.node_id, {0x2310, 0x03, {}}));
        d.emcy_sent = true;
      }
      if (!fault) d.emcy_sent = false;
      const bool on = d.state == cia402::State::OperationEnabled;
      d.vel = on ? d.torque_pm * 1000 : 0;  // a crude "plant": counts/s proportional to torque
      if (on) d.pos += d.torque_pm;
    }
    if (delay_[b].count() > 0) std::this_thread::sleep_for(delay_[b]);
    for (auto& dp : drives_) {
      Drive& d = *dp;
      if (d.spec.bus_index != b || d.silent.load(std::memory_order_relaxed) || d.nmt != co::NmtState::Operational) continue;
      for (unsigned n = 0; n < 4; ++n) {
        const auto& p = d.pdos.tpdo[n];
        if (!p.enabled || !co::tpdo_due(p.trans_type, p.sync_start, counter == 0 ? 1 : counter)) continue;
        std::array<std::int64_t, co::kMaxMapped> v{};
        for (unsigned k = 0; k < p.mapping.count; ++k) {
          switch (p.mapping.objects[k].index) {
            case cia402::obj::kStatusword: v[k] = cia402::encode_statusword(d.state); break;
            case cia402::obj::kPositionActual: v[k] = d.pos; break;
            case cia402::obj::kVelocityActual: v[k] = d.vel; break;
            case cia402::obj::kCurrentActual: v[k] = d.torque_pm; break;
            case cia402::obj::kTorqueActual: v[k] = d.torque_pm; break;
            case cia402::obj::kDriveTemperature: v[k] = 350 + d.spec.node_id; break;
            case cia402::obj::kModesDisplay: v[k] = d.mode; break;
            default: v[k] = 0;
          }
        }
        can_frame f{};
        f.can_id = co::tpdo_id(n, d.spec.node_id);
        f.len = co::pack_pdo(p.mapping, std::span<const std::int64_t>(v.data(), p.mapping.count), f.data);
        send(b, f);
      }
    }
  }

  void run(std::size_t b) {
    namespace co = canopen;
    delay_[b] = std::chrono::microseconds{0};
    for (auto& d : drives_) {
      if (d->spec.bus_index == b && d->spec.tpdo_delay > delay_[b]) delay_[b] = d->spec.tpdo_delay;
    }
    can_frame f{};
    while (!stop_.load(std::memory_order_relaxed)) {
      if (buses_[b]->receive(f, Clock::now() + std::chrono::milliseconds(5)) != RecvStatus::Ok) continue;
      const auto info = co::classify(f.can_id);
      if (info.kind == co::CobKind::Sync) {
        syncs_.fetch_add(1, std::memory_order_relaxed);
        on_sync(b, f.len >= 1 ? f.data[0] : 0);
        continue;
      }
      for (auto& dp : drives_) {
        Drive& d = *dp;
        if (d.spec.bus_index != b || d.silent.load(std::memory_order_relaxed)) continue;
        if (info.kind == co::CobKind::Nmt && f.len == 2 && (f.data[1] == 0 || f.data[1] == d.spec.node_id)) {
          switch (static_cast<co::NmtCommand>(f.data[0])) {
            case co::NmtCommand::Start: d.nmt = co::NmtState::Operational; break;
            case co::NmtCommand::Stop: d.nmt = co::NmtState::Stopped; break;
            case co::NmtCommand::EnterPreOperational: d.nmt = co::NmtState::PreOperational; break;
            case co::NmtCommand::ResetNode:
            case co::NmtCommand::ResetCommunication:
              reset_node(d);
              send(b, co::heartbeat_frame(d.spec.node_id, co::NmtState::BootUp));
              break;
          }
          send(b, co::heartbeat_frame(d.spec.node_id, d.nmt));
        } else if (info.node == d.spec.node_id && info.kind == co::CobKind::SdoRx) {
          sdo(b, d, f);
        } else if (info.node == d.spec.node_id && info.kind == co::CobKind::Rpdo && d.nmt == co::NmtState::Operational) {
          const auto& p = d.pdos.rpdo[info.pdo];
          std::array<std::int64_t, co::kMaxMapped> v{};
          if (!p.enabled || !co::unpack_pdo(p.mapping, f, v)) continue;
          for (unsigned k = 0; k < p.mapping.count; ++k) {
            switch (p.mapping.objects[k].index) {
              case cia402::obj::kControlword:
                if (!d.spec.ignore_controlword) d.cw = static_cast<std::uint16_t>(v[k]);
                break;
              case cia402::obj::kTargetTorque: d.torque_pm = static_cast<std::int16_t>(v[k]); break;
              case cia402::obj::kTargetPosition: d.target_pos = static_cast<std::int32_t>(v[k]); break;
              default: break;
            }
          }
        }
      }
    }
  }

  std::vector<std::unique_ptr<CanBus>> buses_;
  std::vector<std::unique_ptr<Drive>> drives_;
  std::vector<std::thread> threads_;
  std::array<std::chrono::microseconds, 8> delay_{};
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> syncs_{0};
};

}  // namespace ff::drivers::testing
