// Master against scripted fake drives on the sim bus.
#include "drivers/master.hpp"

#include <gtest/gtest.h>

#include <thread>

#include "breakable_bus.hpp"
#include "master_rig.hpp"

using namespace ff::drivers;
using namespace ff::drivers::testing;
using namespace std::chrono_literals;
using cia402::State;

namespace {

std::vector<MasterEvent> drain(Master& m) {
  std::vector<MasterEvent> ev;
  MasterEvent e;
  while (m.pop_event(e)) ev.push_back(e);
  return ev;
}

TEST(Master, all_drives_reach_operation_enabled_and_follow_torque_targets) {
  Rig rig({});
  ASSERT_TRUE(rig.master) << rig.error;
  std::string err;
  ASSERT_TRUE(rig.master->startup(err)) << err;
  Targets in{};
  Actuals out{};
  for (std::size_t i = 0; i < 6; ++i) in.drive[i].tau_Nm = 60.8;  // 100 per-mille of 608 Nm
  int dq_from_drive = 0, not_ok = 0;
  for (int k = 0; k < 40; ++k) {
    const auto r = rig.step(in, out);
    EXPECT_TRUE(r == CycleResult::Ok || r == CycleResult::Degraded) << k << " " << to_string(r);
    not_ok += r == CycleResult::Ok ? 0 : 1;  // a drive answering after 3 ms on a loaded host
    dq_from_drive += out.drive[0].dq_from_drive ? 1 : 0;
  }
  EXPECT_LE(not_ok, 2);
  // Judge the process image on a complete cycle (a loaded host may delay the last one).
  auto all_fresh = [&] {
    for (std::size_t i = 0; i < 6; ++i) if (out.drive[i].freshness != Freshness::Fresh) return false;
    return true;
  };
  for (int k = 0; k < 10 && !all_fresh(); ++k) (void)rig.step(in, out);
  for (std::size_t i = 0; i < 6; ++i) {
    const auto& a = out.drive[i];
    EXPECT_EQ(a.state, State::OperationEnabled) << i;
    EXPECT_EQ(a.freshness, Freshness::Fresh) << i;
    // The fake integrates +100 counts per cycle of its own (polarity-corrected) torque: the
    // joint moves in the commanded direction whatever the polarity.
    EXPECT_GT(a.q_rad, 0.0) << i;
    EXPECT_GT(a.dq_rad_s, 0.0) << i;
    EXPECT_NEAR(a.tau_Nm, 60.8, 1e-9) << i;
    EXPECT_NEAR(a.i_A, 0.8, 1e-9) << i;  // fake reports current per-mille = torque per-mille
    EXPECT_GE(rig.master->health(i).success_rate(), 0.95);
  }
  EXPECT_LE(dq_from_drive, 10);  // TPDO2 every 4th SYNC; the other cycles use the filter
  EXPECT_GE(dq_from_drive, 10 - not_ok);
  EXPECT_TRUE(out.drive[0].temp_fresh || out.drive[0].temp_C > 30.0);
  EXPECT_EQ(rig.master->counters().malformed_frames, 0U);
  ASSERT_TRUE(rig.master->shutdown(err)) << err;
  for (int node : {1, 2}) EXPECT_EQ(rig.fakes->state(static_cast<std::uint8_t>(node)), State::SwitchOnDisabled);
}

// MasterConfig::sync_last: collect() sends no SYNC and waits for nothing; send_targets() sends
// the RPDOs and then the SYNC; what that SYNC triggered is the next collect()'s fresh data.
// Counted, not timed: one SYNC per send_targets() and bus, none per collect(); the data become
// fresh and carry the targets.
TEST(Master, sync_last_sends_the_sync_after_the_targets_and_collect_never_waits) {
  RigOptions o;
  o.master.sync_last = true;
  Rig rig(o);
  ASSERT_TRUE(rig.master) << rig.error;
  std::string err;
  ASSERT_TRUE(rig.master->startup(err)) << err;  // startup paces itself (collect does not wait)
  // The fakes count SYNCs on their own threads: read the count once it stops moving.
  auto settled_syncs = [&] {
    std::uint64_t last = rig.fakes->syncs_seen();
    for (int k = 0; k < 100; ++k) {
      std::this_thread::sleep_for(20ms);
      const std::uint64_t now = rig.fakes->syncs_seen();
      if (now == last) return now;
      last = now;
    }
    return last;
  };
  const std::uint64_t syncs0 = settled_syncs();
  Targets in{};
  Actuals out{};
  for (std::size_t i = 0; i < 6; ++i) in.drive[i].tau_Nm = 60.8;
  const auto far = Clock::now() + std::chrono::hours(1);  // collect() must not wait for it
  constexpr int kCycles = 50;
  for (int k = 0; k < kCycles; ++k) {
    (void)rig.master->collect(out, far);
    (void)rig.master->send_targets(in);  // RPDOs, then SYNC
    std::this_thread::sleep_for(o.master.period);
  }
  EXPECT_EQ(settled_syncs() - syncs0, 3u * kCycles);  // 3 buses, one SYNC each per send_targets()
  // The last SYNC's answers, collected without waiting once they are in.
  auto all_fresh = [&] {
    for (std::size_t i = 0; i < 6; ++i)
      if (out.drive[i].freshness != Freshness::Fresh) return false;
    return true;
  };
  (void)rig.master->collect(out, far);
  ASSERT_TRUE(all_fresh());
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_EQ(out.drive[i].state, State::OperationEnabled) << i;
    EXPECT_NEAR(out.drive[i].tau_Nm, 60.8, 1e-9) << i;  // the targets sent before each SYNC
  }
  ASSERT_TRUE(rig.master->shutdown(err)) << err;
}

TEST(Master, silent_drive_is_detected_within_three_cycles) {
  Rig rig({});
  ASSERT_TRUE(rig.master) << rig.error;
  std::string err;
  ASSERT_TRUE(rig.master->startup(err)) << err;
  Targets in{};
  Actuals out{};
  for (int k = 0; k < 5; ++k) ASSERT_NE(rig.step(in, out), CycleResult::CommLost);
  (void)drain(*rig.master);
  rig.fakes->set_silent(2, true);  // node 2 on every bus: drives J2, J4, J6
  int cycles = 0;
  CycleResult r = CycleResult::Ok;
  while (r != CycleResult::CommLost && cycles < 10) {
    r = rig.step(in, out);
    ++cycles;
  }
  EXPECT_EQ(r, CycleResult::CommLost);
  EXPECT_LE(cycles, 3);
  EXPECT_EQ(out.drive[1].freshness, Freshness::Missing);
  // The first lost drive ends the loop; on a loaded host a frame of one of the others may
  // have come late (not missing) once, so its third missing cycle is a cycle later: count on.
  for (int k = 0; k < 5 && !(rig.master->health(1).lost && rig.master->health(3).lost && rig.master->health(5).lost); ++k)
    (void)rig.step(in, out);
  EXPECT_NE(out.drive[0].freshness, Freshness::Late);  // J1 still answers (a slow host may make it Missing once)
  EXPECT_TRUE(rig.master->health(1).lost);
  EXPECT_FALSE(rig.master->health(0).lost);
  int lost_events = 0;
  for (const auto& e : drain(*rig.master)) lost_events += e.kind == MasterEvent::Kind::CommLost ? 1 : 0;
  EXPECT_EQ(lost_events, 3);
  EXPECT_LT(rig.master->health(1).success_rate(), 1.0);
  rig.fakes->set_silent(2, false);
  for (int k = 0; k < 3; ++k) r = rig.step(in, out);
  EXPECT_FALSE(rig.master->health(1).lost);
  bool restored = false;
  for (const auto& e : drain(*rig.master)) restored = restored || e.kind == MasterEvent::Kind::CommRestored;
  EXPECT_TRUE(restored);
}

TEST(Master, malformed_and_unknown_frames_are_counted_and_ignored) {
  Rig rig({});
  ASSERT_TRUE(rig.master) << rig.error;
  std::string err;
  ASSERT_TRUE(rig.master->startup(err)) << err;
  auto intruder = open_bus(rig.bus_urls[0], {}, err);
  ASSERT_TRUE(intruder) << err;
  Targets in{};
  Actuals out{};
  can_frame bad{};
  bad.can_id = canopen::tpdo_id(0, 1);  // TPDO1 of node 1 with 3 bytes instead of 8
  bad.len = 3;
  ASSERT_EQ(intruder->send(bad), SendStatus::Ok);
  bad.can_id = canopen::tpdo_id(0, 0x55);  // no such drive
  bad.len = 8;
  ASSERT_EQ(intruder->send(bad), SendStatus::Ok);
  bad.can_id = 0x7E5;  // LSS: not ours
  ASSERT_EQ(intruder->send(bad), SendStatus::Ok);
  bad.can_id = canopen::emcy_id(1);  // EMCY with 2 bytes
  bad.len = 2;
  ASSERT_EQ(intruder->send(bad), SendStatus::Ok);
  for (int k = 0; k < 5; ++k) {
    const auto r = rig.step(in, out);
    EXPECT_TRUE(r == CycleResult::Ok || r == CycleResult::Degraded) << to_string(r);
  }
  EXPECT_EQ(rig.master->counters().malformed_frames, 2U);
  EXPECT_EQ(rig.master->counters().unknown_cob_ids, 2U);
  EXPECT_EQ(out.drive[0].state, State::OperationEnabled);
}

TEST(Master, drive_fault_gives_emcy_event_and_is_not_silently_re_enabled) {
  Rig rig({});
  ASSERT_TRUE(rig.master) << rig.error;
  std::string err;
  ASSERT_TRUE(rig.master->startup(err)) << err;
  Targets in{};
  Actuals out{};
  for (int k = 0; k < 3; ++k) ASSERT_NE(rig.step(in, out), CycleResult::CommLost);
  (void)drain(*rig.master);
  rig.fakes->set_fault(1, true);
  CycleResult r = CycleResult::Ok;
  for (int k = 0; k < 5 && r != CycleResult::DriveFault; ++k) r = rig.step(in, out);
  EXPECT_EQ(r, CycleResult::DriveFault);
  EXPECT_EQ(out.drive[0].state, State::Fault);
  for (int k = 0; k < 3; ++k) (void)rig.step(in, out);
  bool emcy = false, state_change = false;
  for (const auto& e : drain(*rig.master)) {
    if (e.kind == MasterEvent::Kind::Emcy) {
      emcy = true;
      EXPECT_EQ(e.code, 0x2310);
      EXPECT_EQ(canopen::emcy_entry(e.code).name, "overcurrent");
    }
    state_change = state_change || (e.kind == MasterEvent::Kind::StateChange && e.code == static_cast<std::uint16_t>(State::Fault));
  }
  EXPECT_TRUE(emcy);
  EXPECT_TRUE(state_change);
  rig.fakes->set_fault(1, false);
  for (int k = 0; k < 5; ++k) (void)rig.step(in, out);
  EXPECT_EQ(out.drive[0].state, State::Fault);  // no reset without a new startup()
  ASSERT_TRUE(rig.master->startup(err)) << err;  // startup resets the fault
  EXPECT_NE(rig.step(in, out), CycleResult::DriveFault);
  EXPECT_EQ(out.drive[0].state, State::OperationEnabled);
}

TEST(Master, late_tpdos_are_reported_late_not_missing) {
  RigOptions o;
  o.buses = 1;
  o.drives_per_bus = 1;
  // Wide margins so a loaded host (CTest -j, other builds) cannot turn late into missing:
  // the drive answers 10 ms after SYNC, the cycle's deadline is 1 ms, the period 40 ms.
  o.master.period = 40ms;  // startup deadline 30 ms > the drive's 10 ms answer time
  o.tpdo_delay = 10ms;
  Rig rig(o);
  ASSERT_TRUE(rig.master) << rig.error;
  std::string err;
  ASSERT_TRUE(rig.master->startup(err)) << err;
  Targets in{};
  Actuals out{};
  // Counted, not timed: a loaded host may hold the drive's answer past the next cycle (then
  // that cycle reads it Missing) or the master past its deadline; run until 9 Late answers
  // and 9 cycles in a row without a fresh one (at most 300 cycles, 12 s).
  int late = 0, not_fresh_streak = 0, cycles = 0;
  for (; cycles < 300 && (late < 9 || not_fresh_streak < 9); ++cycles) {
    const auto t0 = Clock::now();
    (void)rig.master->cycle(in, out, t0 + 1ms);  // deadline before the drive answers
    std::this_thread::sleep_until(t0 + 40ms);
    const Freshness f = out.drive[0].freshness;
    late += f == Freshness::Late ? 1 : 0;
    not_fresh_streak = f == Freshness::Fresh ? 0 : not_fresh_streak + 1;
  }
  EXPECT_GE(late, 9) << "in " << cycles << " cycles";
  EXPECT_GE(rig.master->health(0).late_frames, 9U);
  EXPECT_GT(rig.master->health(0).max_late, 1ms);
  // A late frame is a missed one for comm_lost (issue 12, hole 3): the count goes on.
  EXPECT_GE(rig.master->health(0).consecutive_missed, 9U) << "in " << cycles << " cycles";
}

TEST(Master, refuses_six_drives_on_one_1mbit_bus_at_1khz) {
  RigOptions o;
  o.buses = 1;
  o.drives_per_bus = 6;
  o.master.period = 1ms;
  Rig rig(o);
  EXPECT_FALSE(rig.master);
  EXPECT_NE(rig.error.find("worst-cycle load > 70 %"), std::string::npos) << rig.error;
  EXPECT_NE(rig.error.find("SYNC + 6 RPDO"), std::string::npos) << rig.error;
}

TEST(Master, configuration_errors_name_the_drive) {
  std::string err;
  auto make = [&](auto mutate) {
    std::vector<std::unique_ptr<CanBus>> buses;
    buses.push_back(open_bus("sim:cfg-" + std::to_string(getpid()), {}, err));
    DriveConfig d;
    d.name = "J1";
    d.node_id = 1;
    d.scaling = {4096, 100, 1, 76.0, 8.0};
    std::vector<DriveConfig> drives{d, d};
    drives[1].name = "J2";
    drives[1].node_id = 2;
    MasterConfig mc;
    mutate(drives, mc);
    auto m = Master::configure(std::move(buses), {}, mc, drives, err);
    (void)unlink_sim_bus("cfg-" + std::to_string(getpid()), err);
    return m != nullptr;
  };
  EXPECT_TRUE(make([](auto&, auto&) {}));
  EXPECT_FALSE(make([](auto& d, auto&) { d[1].node_id = 1; }));
  EXPECT_NE(err.find("drive J2: node id 1 already used"), std::string::npos) << err;
  EXPECT_FALSE(make([](auto& d, auto&) { d[0].node_id = 0; }));
  EXPECT_NE(err.find("drive J1: node id 0"), std::string::npos) << err;
  EXPECT_FALSE(make([](auto& d, auto&) { d[0].scaling.polarity = 0; }));
  EXPECT_NE(err.find("polarity"), std::string::npos) << err;
  EXPECT_FALSE(make([](auto& d, auto&) { d[0].pdos.tpdo[1].trans_type = 7; }));
  EXPECT_NE(err.find("does not divide"), std::string::npos) << err;
  EXPECT_FALSE(make([](auto& d, auto&) { d[0].bus_index = 3; }));
  EXPECT_FALSE(make([](auto& d, auto&) { d[0].pdos.tpdo[0].mapping = {cia402::mapped::kStatusword}; }));
  EXPECT_NE(err.find("0x6064"), std::string::npos) << err;
}

TEST(Master, sdo_errors_carry_the_abort_code_and_startup_names_a_silent_drive) {
  RigOptions o;
  o.buses = 1;
  o.master.sdo_timeout = 30ms;
  Rig rig(o);
  ASSERT_TRUE(rig.master) << rig.error;
  std::string err;
  std::uint32_t v = 0;
  EXPECT_TRUE(rig.master->sdo_read(0, 0x1000, 0, v, err)) << err;
  EXPECT_EQ(v, 0x00020192U);
  EXPECT_FALSE(rig.master->sdo_read(0, 0x1234, 0, v, err));
  EXPECT_NE(err.find("0x06020000 Object does not exist in the object dictionary"), std::string::npos) << err;
  EXPECT_NE(err.find("drive J1 (node 1 on "), std::string::npos) << err;
  rig.fakes->set_silent(2, true);
  EXPECT_FALSE(rig.master->startup(err));
  EXPECT_NE(err.find("drive J2 (node 2"), std::string::npos) << err;
  EXPECT_NE(err.find("no answer within 30 ms"), std::string::npos) << err;
}

TEST(Master, startup_refuses_a_drive_whose_rated_current_disagrees_with_the_scaling) {
  RigOptions o;
  o.buses = 1;
  o.rated_current_mA = 7000;  // scaling says 8 A
  Rig rig(o);
  ASSERT_TRUE(rig.master) << rig.error;
  std::string err;
  EXPECT_FALSE(rig.master->startup(err));
  EXPECT_NE(err.find("motor rated current 0x6075 = 7000 mA"), std::string::npos) << err;
}

TEST(Master, startup_timeout_says_what_the_drive_should_have_done) {
  RigOptions o;
  o.buses = 1;
  o.stubborn_node = 2;
  o.master.state_timeout = 200ms;
  Rig rig(o);
  ASSERT_TRUE(rig.master) << rig.error;
  std::string err;
  EXPECT_FALSE(rig.master->startup(err));
  EXPECT_NE(err.find("drive J2 (node 2"), std::string::npos) << err;
  EXPECT_NE(err.find("in switch_on_disabled"), std::string::npos) << err;
  EXPECT_NE(err.find("controlword 0x0006 should give ready_to_switch_on"), std::string::npos) << err;
  EXPECT_EQ(err.find("drive J1"), std::string::npos) << err;  // J1 did reach Operation enabled
}

}  // namespace


TEST(Master, bus_down_while_collecting_is_a_bus_error) {
  std::string err;
  const std::string name = std::string("sim:down-").append(std::to_string(getpid()));
  std::atomic<bool> down{false};
  std::vector<std::unique_ptr<CanBus>> mb, fb;
  mb.push_back(std::make_unique<BreakableBus>(open_bus(name, {}, err), down));
  fb.push_back(open_bus(name, {}, err));
  FakeDriveSet fakes(std::move(fb), {{1, 0}});
  DriveConfig d;
  d.name = "J1";
  d.node_id = 1;
  d.scaling = {4096, 100, 1, 76.0, 8.0};
  MasterConfig mc;
  mc.period = 4ms;
  auto m = Master::configure(std::move(mb), {}, mc, {d}, err);
  ASSERT_TRUE(m) << err;
  fakes.start();
  ASSERT_TRUE(m->startup(err)) << err;
  Targets in{};
  Actuals out{};
  down = true;
  EXPECT_EQ(m->cycle(in, out, Clock::now() + 3ms), CycleResult::BusError);
  down = false;
  std::this_thread::sleep_for(4ms);
  EXPECT_NE(m->cycle(in, out, Clock::now() + 3ms), CycleResult::BusError);
  fakes.stop();
  (void)unlink_sim_bus(name, err);
}

// The link state comes from the cycle's own bus I/O: down from the first Down a send
// reports, for every cycle it stays down, on the bus that is down only, even while frames
// still arrive (a socket's queue from before the down); up from the first frame sent again.
TEST(Master, a_bus_that_reports_down_is_down_every_cycle_until_a_frame_goes_through) {
  std::string err;
  const std::string a = std::string("sim:linka-").append(std::to_string(getpid()));
  const std::string b = std::string("sim:linkb-").append(std::to_string(getpid()));
  std::atomic<bool> down{false}, never{false};
  std::vector<std::unique_ptr<CanBus>> mb, fb;
  mb.push_back(std::make_unique<BreakableBus>(open_bus(a, {}, err), never));
  mb.push_back(std::make_unique<BreakableBus>(open_bus(b, {}, err), down, /*receive_down=*/false));
  fb.push_back(open_bus(a, {}, err));
  fb.push_back(open_bus(b, {}, err));
  const auto other = open_bus(b, {}, err);  // a node whose frames still reach the master
  FakeDriveSet fakes(std::move(fb), {{1, 0}, {2, 1}});
  std::vector<DriveConfig> drives(2);
  for (std::uint8_t i = 0; i < 2; ++i) {
    drives[i].name = "J" + std::to_string(i + 1);
    drives[i].node_id = static_cast<std::uint8_t>(i + 1);
    drives[i].bus_index = i;
    drives[i].scaling = {4096, 100, 1, 76.0, 8.0};
  }
  MasterConfig mc;
  mc.period = 4ms;
  mc.sync_last = true;  // forcefreed's schedule: collect() only drains, the sends come after
  auto m = Master::configure(std::move(mb), {}, mc, drives, err);
  ASSERT_TRUE(m) << err;
  fakes.start();
  ASSERT_TRUE(m->startup(err, false)) << err;
  Targets in{};
  Actuals out{};
  (void)m->cycle(in, out, Clock::now() + 3ms);
  EXPECT_EQ(m->buses_down(), 0u);
  down = true;
  EXPECT_EQ(m->send_targets(in), CycleResult::BusError);  // the RPDOs and the SYNC report Down
  for (int i = 0; i < 5; ++i) {
    const std::uint8_t operational[] = {0x05};
    ASSERT_EQ(other->send(make_frame(0x702, operational)), SendStatus::Ok);  // node 2's heartbeat
    (void)m->collect(out, Clock::now() + 3ms);  // receives it
    EXPECT_EQ(m->buses_down(), 2u) << "cycle " << i << ", after collect(): bus 1 down, bus 0 up";  // what the daemon reads
    EXPECT_EQ(m->send_targets(in), CycleResult::BusError);
    EXPECT_EQ(m->buses_down(), 2u) << "cycle " << i << ": bus 1 down, bus 0 up";
    std::this_thread::sleep_for(1ms);
  }
  down = false;
  (void)m->cycle(in, out, Clock::now() + 3ms);
  EXPECT_EQ(m->buses_down(), 0u) << "the first frame sent again: up";
  fakes.stop();
  (void)unlink_sim_bus(a, err);
  (void)unlink_sim_bus(b, err);
}
