// The control cycle (daemon/cycle.hpp) on an in-process plant, stepped in lockstep and in
// simulated time, 1 ms a cycle: what the daemon's cycle tests share. A test's rig derives from
// it and adds what it observes (telemetry, events) and how it keeps the enabling device alive
// (before_cycle(), after_cycle()).
#pragma once

#include "config/plant_loader.hpp"
#include "daemon/cycle.hpp"
#include "daemon/modes.hpp"
#include "plant_drive_io.hpp"

#include <gtest/gtest.h>

#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace ff::daemon::testing {

inline constexpr std::int64_t kCyclePeriodNs = 1'000'000;

// A plant file of config/plants, or a runtime_error with its errors.
inline config::PlantDescription load_plant(const std::string& file) {
  auto r = config::load_plant_file(std::string(FF_SOURCE_DIR) + "/config/plants/" + file);
  if (!r.plant) throw std::runtime_error(config::format_errors(r.errors));
  return *r.plant;
}

// Io: a DriveIo constructed from the plant (PlantDriveIo, or a test's own).
template <class Io>
struct BasicCycleRig {
  std::optional<model::Model> model, truth;
  std::unique_ptr<model::PlantSim> plant;
  std::unique_ptr<Io> io;
  std::unique_ptr<ControlCycle> cycle;
  std::int64_t now = 1'000'000'000;
  std::uint32_t seq = 0;

  BasicCycleRig() = default;
  BasicCycleRig(const BasicCycleRig&) = delete;
  BasicCycleRig& operator=(const BasicCycleRig&) = delete;
  virtual ~BasicCycleRig() = default;

  // The controller's model from p.model, the plant's truth from p.truth, the arm at q0 with its
  // brakes on, the cycle on it (disabled: torque is never enabled by itself).
  void start(const config::PlantDescription& p, const model::VecJ& q0, const CycleConfig& config = {}) {
    std::string err;
    if (!config::build_plant(p, model, truth, &err)) throw std::runtime_error(err);
    plant = std::make_unique<model::PlantSim>(*truth, p.options);
    plant->reset(q0);
    io = std::make_unique<Io>(*plant);
    cycle = std::make_unique<ControlCycle>(*model, *io, config, true);
  }

  // What the test does before each cycle (the enabling device's keepalive) and watches after
  // it (drain rings, collect events).
  virtual void before_cycle() {}
  virtual void after_cycle() {}

  // One cycle at `now`, its deadline half a period on.
  void step() {
    before_cycle();
    cycle->step(now, now + kCyclePeriodNs / 2, 0);
    now += kCyclePeriodNs;
    after_cycle();
  }

  // The command through the ring, one cycle, and its reply (the pendant server's handshake).
  CommandReply send(Command c) {
    CommandReply r, found;
    while (cycle->replies().pop(r)) delete r.retired;  // earlier replies (keepalives) would fill the ring
    c.seq = ++seq;
    EXPECT_TRUE(cycle->commands().push(c));
    before_cycle();
    cycle->step(now, now + kCyclePeriodNs / 2, 0);
    now += kCyclePeriodNs;
    bool seen = false;
    while (cycle->replies().pop(r))
      if (r.seq == c.seq) {
        found = r;  // its retired trajectory, if any, is the caller's
        seen = true;
      } else {
        delete r.retired;
      }
    after_cycle();
    if (!seen) ADD_FAILURE() << "no reply to command " << c.seq;
    return found;
  }
  CommandReply set_mode(Mode m) {
    Command c;
    c.kind = CommandKind::set_mode;
    c.mode = m;
    return send(c);
  }
  // The enabling device's keepalive, answered in the next cycle.
  void keepalive(std::uint64_t client = 7) {
    Command c;
    c.kind = CommandKind::keepalive;
    c.client = client;
    c.seq = ++seq;
    cycle->commands().push(c);
  }
  // Teach as ffctl asks for it: again every 50 ms (`wait`, which keeps the enabling device
  // alive) while the gravity check settles or runs its probe (daemon/gravity_check.hpp, GC2:
  // 2 s on the first request), up to 8 s. probed: set when a refusal said the probe runs.
  CommandReply teach_as_ffctl(const std::function<void()>& wait, bool* probed = nullptr) {
    CommandReply r = set_mode(Mode::teach);
    for (int k = 0; k < 160 && !r.ok && teach_retry_reason(r.reason); ++k) {
      if (probed && r.reason == kGravityProbingReason) *probed = true;
      wait();
      keepalive();
      r = set_mode(Mode::teach);
    }
    return r;
  }
  Status status() const {
    Status st;
    EXPECT_TRUE(cycle->status().load(st));
    return st;
  }
  std::vector<Event> take_events() {
    std::vector<Event> out;
    Event e;
    while (cycle->events().pop(e)) out.push_back(e);
    return out;
  }
  void drain() {
    CommandReply r;
    while (cycle->replies().pop(r)) delete r.retired;
    TelemetrySample s;
    while (cycle->telemetry().pop(s)) {
    }
    Event e;
    while (cycle->events().pop(e)) {
    }
  }
  double q(int j) const { return plant->state().q_rad[j]; }
  double dq(int j) const { return plant->state().dq_rad_s[j]; }
};

using CycleRig = BasicCycleRig<PlantDriveIo>;

}  // namespace ff::daemon::testing
