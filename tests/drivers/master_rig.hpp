#pragma once
// Test rig: N sim buses, a Master on them and a FakeDriveSet answering as the drives.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <string>

#include "drivers/master.hpp"
#include "fake_drives.hpp"

namespace ff::drivers::testing {

struct RigOptions {
  int buses = 3;
  int drives_per_bus = 2;
  std::uint32_t bitrate_bps = 1'000'000;  // for the master's budget (the sim bus runs unthrottled)
  // Tests run on 2 shared cores next to other builds: a 4 ms period (3 ms deadline) keeps the
  // fake drives' answers in time under load. Cycles end as soon as every TPDO is in.
  MasterConfig master = [] {
    MasterConfig m;
    // FF_RIG_PERIOD_MS overrides it (tests/vm: TCG guests have ms-scale jitter).
    const char* p = std::getenv("FF_RIG_PERIOD_MS");
    m.period = std::chrono::milliseconds(p != nullptr ? std::max(1, std::atoi(p)) : 4);
    m.sdo_timeout = std::chrono::milliseconds(500);
    return m;
  }();
  std::chrono::microseconds tpdo_delay{0};
  std::uint32_t rated_current_mA = 8000;   // what the fake drives report in 0x6075
  int stubborn_node = 0;                   // this node id ignores controlwords (0 = none)
};

struct Rig {
  std::vector<std::string> bus_names;  // sim segments to unlink
  std::vector<std::string> bus_urls;   // what open_bus() got
  std::unique_ptr<Master> master;
  std::unique_ptr<FakeDriveSet> fakes;
  std::string error;

  explicit Rig(const RigOptions& o) {
    static std::atomic<int> serial{0};
    std::vector<std::unique_ptr<CanBus>> mbuses, fbuses;
    std::vector<BusConfig> bcfg;
    for (int b = 0; b < o.buses; ++b) {
      // FF_RIG_SOCKETCAN=1 (set by tests/vm inside the guest): run on vcan0..vcanN instead.
      const char* sc = std::getenv("FF_RIG_SOCKETCAN");
      std::string full;
      if (sc != nullptr && sc[0] == '1') {
        full = std::string("socketcan:vcan").append(std::to_string(b));
      } else {
        std::string name = "rig-";
        name.append(std::to_string(getpid())).append("-").append(std::to_string(serial.fetch_add(1)));
        bus_names.push_back(name);
        full = std::string("sim:").append(name);
      }
      bus_urls.push_back(full);
      auto m = open_bus(full, {}, error);
      auto f = open_bus(full, {}, error);
      if (!m || !f) return;
      mbuses.push_back(std::move(m));
      fbuses.push_back(std::move(f));
      bcfg.push_back({o.bitrate_bps});
    }
    std::vector<DriveConfig> drives;
    std::vector<FakeDriveSpec> specs;
    for (int b = 0; b < o.buses; ++b) {
      for (int k = 0; k < o.drives_per_bus; ++k) {
        DriveConfig d;
        d.node_id = static_cast<std::uint8_t>(k + 1);
        d.bus_index = static_cast<std::uint8_t>(b);
        d.name = std::string("J").append(std::to_string(drives.size() + 1));
        d.scaling = {4096, 100, (drives.size() % 2 == 0) ? 1 : -1, 76.0, 8.0};
        drives.push_back(d);
        specs.push_back({d.node_id, d.bus_index, o.tpdo_delay, o.rated_current_mA, d.node_id == o.stubborn_node});
      }
    }
    fakes = std::make_unique<FakeDriveSet>(std::move(fbuses), specs);
    master = Master::configure(std::move(mbuses), bcfg, o.master, drives, error);
    if (master) fakes->start();
  }
  ~Rig() {
    if (fakes) fakes->stop();
    master.reset();
    fakes.reset();
    std::string e;
    for (const auto& n : bus_names) (void)unlink_sim_bus(n, e);
  }
  // One cycle at the period: deadline = start + 3/4 period, then sleep to the next period.
  CycleResult step(const Targets& in, Actuals& out) {
    const auto t0 = Clock::now();
    const auto r = master->cycle(in, out, t0 + master->config().period * 3 / 4);
    std::this_thread::sleep_until(t0 + master->config().period);
    return r;
  }
};

}  // namespace ff::drivers::testing
