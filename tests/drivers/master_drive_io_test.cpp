// MasterDriveIo (daemon/master_drive_io.hpp) against the scripted fake drives: the daemon's
// power control through the master (drives come up disabled, enable/disable/quick stop from
// the cycle, fault reset only on an explicit enable request, torque forced to zero unless
// enabled) and the SI process image.
#include "daemon/master_drive_io.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <thread>

#include "breakable_bus.hpp"
#include "config/robot_loader.hpp"
#include "daemon/cycle.hpp"
#include "fake_drives.hpp"

using namespace ff;
using namespace std::chrono_literals;
using drivers::cia402::State;
using daemon::JointActual;
using daemon::PowerRequest;

namespace {

model::RobotDescription demo_robot() {
  auto r = config::load_robot_file(std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml");
  EXPECT_TRUE(r.robot.has_value());
  return *r.robot;
}

struct IoRig {
  std::string bus = "mdio-" + std::to_string(getpid());
  std::unique_ptr<drivers::testing::FakeDriveSet> fakes;
  std::unique_ptr<daemon::MasterDriveIo> io;
  std::string error;
  std::array<JointActual, daemon::kJ> act{};
  std::chrono::milliseconds period{4};

  // tpdo_delay: every fake drive answers a SYNC this much later (> period: always late).
  explicit IoRig(const model::RobotDescription& robot, std::chrono::microseconds tpdo_delay = {}) {
    std::vector<std::unique_ptr<drivers::CanBus>> fb;
    fb.push_back(drivers::open_bus("sim:" + bus, {}, error));
    if (!fb.back()) return;
    std::vector<drivers::testing::FakeDriveSpec> specs;
    for (const auto& j : robot.joints) {
      drivers::testing::FakeDriveSpec s;
      s.node_id = static_cast<std::uint8_t>(j.node_id);
      s.rated_current_mA = static_cast<std::uint32_t>(std::lround(1000 * j.rated_current_A));
      s.tpdo_delay = tpdo_delay;
      specs.push_back(s);
    }
    fakes = std::make_unique<drivers::testing::FakeDriveSet>(std::move(fb), specs);
    daemon::MasterDriveIoOptions o;
    o.master.period = period;
    o.master.sdo_timeout = 500ms;
    io = daemon::make_master_drive_io(robot, "sim:" + bus, o, error);
    if (io) fakes->start();
  }
  ~IoRig() {
    if (fakes) fakes->stop();
    io.reset();
    std::string e;
    (void)drivers::unlink_sim_bus(bus, e);
  }
  daemon::DriveIoStatus step(const std::array<double, daemon::kJ>& tau, PowerRequest p) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto deadline = std::chrono::duration_cast<std::chrono::nanoseconds>((t0 + period * 3 / 4).time_since_epoch()).count();
    auto st = io->read(act, deadline);
    const auto w = io->write(tau, p);
    st.bus_error = st.bus_error || w.bus_error;
    std::this_thread::sleep_until(t0 + period);
    return st;
  }
  // Steps until pred(act) holds for every joint (fresh data), at most n cycles.
  template <class P>
  int until(const std::array<double, daemon::kJ>& tau, PowerRequest p, P pred, int n = 50) {
    for (int k = 1; k <= n; ++k) {
      (void)step(tau, p);
      bool all = true;
      for (int j = 0; j < io->joints(); ++j) all = all && act[j].fresh && pred(act[j], j);
      if (all) return k;
    }
    return -1;
  }
};

TEST(MasterDriveIo, bus_assignment_splits_joints_in_order) {
  const auto robot = demo_robot();
  std::vector<drivers::DriveConfig> d;
  std::string e;
  ASSERT_TRUE(daemon::drive_configs_from_description(robot, 3, d, e)) << e;
  ASSERT_EQ(d.size(), 6U);
  const int want[6] = {0, 0, 1, 1, 2, 2};
  for (int j = 0; j < 6; ++j) {
    EXPECT_EQ(d[j].bus_index, want[j]) << j;
    EXPECT_EQ(d[j].node_id, robot.joints[j].node_id);
    EXPECT_EQ(d[j].scaling.kt_joint_Nm_per_A, robot.joints[j].kt_joint_Nm_per_A);
  }
  ASSERT_TRUE(daemon::drive_configs_from_description(robot, 1, d, e)) << e;
  for (const auto& c : d) EXPECT_EQ(c.bus_index, 0);
  auto dup = robot;
  dup.joints[1].node_id = dup.joints[0].node_id;
  EXPECT_FALSE(daemon::drive_configs_from_description(dup, 1, d, e));
  EXPECT_NE(e.find("already used"), std::string::npos) << e;
  auto bad = robot;
  bad.joints[2].node_id = 0;
  EXPECT_FALSE(daemon::drive_configs_from_description(bad, 1, d, e));
  EXPECT_NE(e.find("joint 3"), std::string::npos) << e;
}

TEST(MasterDriveIo, rejects_unknown_bus_kind) {
  std::string e;
  EXPECT_EQ(daemon::make_master_drive_io(demo_robot(), "can0", e), nullptr);
  EXPECT_NE(e.find("socketcan:"), std::string::npos) << e;
}

TEST(MasterDriveIo, comes_up_disabled_and_enables_only_on_request) {
  const auto robot = demo_robot();
  IoRig rig(robot);
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  std::array<double, daemon::kJ> tau{};
  for (int j = 0; j < 6; ++j) tau[j] = 0.5 * robot.joints[j].kt_joint_Nm_per_A;  // 0.5 A
  // Disabled: drives stay in Switch on disabled, the torque target is forced to zero.
  for (int k = 0; k < 10; ++k) (void)rig.step(tau, PowerRequest::disable);
  for (int j = 0; j < 6; ++j) {
    EXPECT_EQ(rig.act[j].state, static_cast<std::uint8_t>(State::SwitchOnDisabled)) << j;
    EXPECT_FALSE(rig.act[j].enabled);
    EXPECT_EQ(rig.act[j].current_A, 0.0) << j;  // the fake echoes the torque target as current
    EXPECT_EQ(rig.io->master().power_state(j), State::SwitchOnDisabled);
  }
  // Enable: the state machine is walked up (2, 3, 4) within a few cycles.
  const int k = rig.until(tau, PowerRequest::enable, [](const JointActual& a, int) { return a.enabled; });
  ASSERT_GT(k, 0);
  EXPECT_LE(k, 10);
  // Torque flows once enabled (one cycle of RPDO delay).
  const int kt = rig.until(tau, PowerRequest::enable, [](const JointActual& a, int) { return std::abs(a.current_A - 0.5) < 0.01; });
  ASSERT_GT(kt, 0);
  for (int j = 0; j < 6; ++j) {
    EXPECT_FALSE(rig.act[j].fault);
    EXPECT_EQ(rig.act[j].missed, 0U);
  }
  // Temperature arrives every 40th SYNC and stays valid in between.
  for (int n = 0; n < 45; ++n) (void)rig.step(tau, PowerRequest::enable);
  for (int j = 0; j < 6; ++j) {
    EXPECT_TRUE(rig.act[j].temp_valid) << j;
    EXPECT_NEAR(rig.act[j].temp_C, 35.0 + robot.joints[j].node_id / 10.0, 1e-9);  // fake: 350 + node
  }
  // Disable walks down to Switch on disabled.
  ASSERT_GT(rig.until(tau, PowerRequest::disable, [](const JointActual& a, int) {
    return a.state == static_cast<std::uint8_t>(State::SwitchOnDisabled) && a.current_A == 0.0;
  }), 0);
  ASSERT_TRUE(rig.io->shut_down(rig.error)) << rig.error;
}

TEST(MasterDriveIo, fault_is_reset_only_by_a_new_enable_request) {
  const auto robot = demo_robot();
  IoRig rig(robot);
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  std::array<double, daemon::kJ> tau{};
  ASSERT_GT(rig.until(tau, PowerRequest::enable, [](const JointActual& a, int) { return a.enabled; }), 0);
  rig.fakes->set_fault(3, true);
  ASSERT_GT(rig.until(tau, PowerRequest::enable, [](const JointActual& a, int j) { return j != 2 || a.fault; }), 0);
  rig.fakes->set_fault(3, false);  // cause gone; the request is still the old one
  for (int k = 0; k < 15; ++k) (void)rig.step(tau, PowerRequest::enable);
  EXPECT_TRUE(rig.act[2].fault) << "re-enabled behind the daemon's back";
  EXPECT_TRUE(rig.act[0].enabled);
  // Disable: no fault reset either.
  for (int k = 0; k < 10; ++k) (void)rig.step(tau, PowerRequest::disable);
  EXPECT_TRUE(rig.act[2].fault);
  EXPECT_EQ(rig.act[0].state, static_cast<std::uint8_t>(State::SwitchOnDisabled));
  // A new enable request resets the fault and enables every drive.
  ASSERT_GT(rig.until(tau, PowerRequest::enable, [](const JointActual& a, int) { return a.enabled && !a.fault; }), 0);
  // Quick stop from Operation enabled.
  ASSERT_GT(rig.until(tau, PowerRequest::quick_stop, [](const JointActual& a, int) {
    return a.state == static_cast<std::uint8_t>(State::QuickStopActive);
  }), 0);
  ASSERT_GT(rig.until(tau, PowerRequest::disable, [](const JointActual& a, int) {
    return a.state == static_cast<std::uint8_t>(State::SwitchOnDisabled);
  }), 0);
}

std::vector<daemon::DriveEvent> pop_all(daemon::MasterDriveIo& io) {
  std::vector<daemon::DriveEvent> out;
  daemon::DriveEvent e;
  while (io.pop_event(e)) out.push_back(e);
  return out;
}

// The fake drive sends EMCY 0x2310 (error register 0x03) when it faults.
TEST(MasterDriveIo, reports_emcy_and_fault_entry_with_the_text_of_the_drivers_tables) {
  const auto robot = demo_robot();
  IoRig rig(robot);
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  std::array<double, daemon::kJ> tau{};
  ASSERT_GT(rig.until(tau, PowerRequest::enable, [](const JointActual& a, int) { return a.enabled; }), 0);
  // Start-up and enabling walk every drive through several states: none of them is an event.
  for (const auto& e : pop_all(*rig.io)) EXPECT_NE(e.kind, daemon::DriveEventKind::state) << e.name;
  rig.fakes->set_fault(3, true);
  ASSERT_GT(rig.until(tau, PowerRequest::enable, [](const JointActual& a, int j) { return j != 2 || a.fault; }), 0);
  int emcy = 0, fault = 0;
  for (const auto& e : pop_all(*rig.io)) {
    if (e.kind == daemon::DriveEventKind::emcy) {
      ++emcy;
      EXPECT_EQ(e.joint, 2);
      EXPECT_EQ(e.node, 3);
      EXPECT_EQ(e.code, 0x2310);
      EXPECT_EQ(e.error_register, 0x03);
      EXPECT_EQ(e.name, "overcurrent");
      EXPECT_EQ(e.text, "Continuous over current");
    } else if (e.kind == daemon::DriveEventKind::state) {
      ++fault;
      EXPECT_EQ(e.joint, 2);
      EXPECT_EQ(e.name, "fault");
    }
  }
  EXPECT_EQ(emcy, 1);
  EXPECT_EQ(fault, 1);
}

TEST(MasterDriveIo, silent_drive_counts_missed_cycles) {
  const auto robot = demo_robot();
  IoRig rig(robot);
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  std::array<double, daemon::kJ> tau{};
  for (int k = 0; k < 5; ++k) (void)rig.step(tau, PowerRequest::disable);
  (void)pop_all(*rig.io);  // start-up's NMT states
  rig.fakes->set_silent(5, true);
  for (int k = 0; k < 4; ++k) (void)rig.step(tau, PowerRequest::disable);
  EXPECT_FALSE(rig.act[4].fresh);
  EXPECT_GE(rig.act[4].missed, 3U);
  EXPECT_TRUE(rig.act[0].fresh);
  EXPECT_EQ(rig.io->last_result(), drivers::CycleResult::CommLost);
  // One comm_lost for the silent drive (after stop_after_missed cycles), one comm_restored
  // when it talks again.
  auto lost = pop_all(*rig.io);
  ASSERT_EQ(lost.size(), 1U);
  EXPECT_EQ(lost[0].kind, daemon::DriveEventKind::comm);
  EXPECT_EQ(lost[0].code, 1);
  EXPECT_EQ(lost[0].joint, 4);
  EXPECT_EQ(lost[0].name, "comm_lost");
  rig.fakes->set_silent(5, false);
  for (int k = 0; k < 3; ++k) (void)rig.step(tau, PowerRequest::disable);
  auto back = pop_all(*rig.io);
  ASSERT_EQ(back.size(), 1U);
  EXPECT_EQ(back[0].kind, daemon::DriveEventKind::comm);
  EXPECT_EQ(back[0].code, 0);
}

// Issue 12 hole 3: the master's comm_lost counted late cycles, the cycle's data_lost only
// missing ones, so a drive that was always late never faulted. One rule now
// (drivers::counts_as_missed): the master collects with its deadline already past, so the
// drives' TPDOs come late (one cycle old, or missing on a loaded machine; a late frame the
// master reads as the next cycle's may make a cycle fresh). Whatever the timing, the cycle's
// count is the master's count every cycle, and the drives are lost (comm_lost, missed >= 3).
TEST(MasterDriveIo, a_drive_that_is_always_late_counts_missed_like_the_masters_comm_lost) {
  const auto robot = demo_robot();
  IoRig rig(robot, std::chrono::microseconds(6000));  // answers 1.5 periods after each SYNC
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  std::array<double, daemon::kJ> tau{};
  for (int k = 0; k < 5; ++k) (void)rig.step(tau, PowerRequest::disable);
  (void)pop_all(*rig.io);
  const std::uint64_t late_before = rig.io->master().health(0).late;
  int lost_joint = -1;
  for (int k = 0; k < 200 && lost_joint < 0; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto past = std::chrono::duration_cast<std::chrono::nanoseconds>(t0.time_since_epoch()).count() - 1'000'000;
    (void)rig.io->read(rig.act, past);
    (void)rig.io->write(tau, PowerRequest::disable);
    std::this_thread::sleep_until(t0 + rig.period);
    for (int j = 0; j < rig.io->joints(); ++j) {
      const auto& h = rig.io->master().health(static_cast<std::size_t>(j));
      EXPECT_EQ(rig.act[j].missed, h.consecutive_missed) << "joint " << j << " cycle " << k;  // one count
      if (h.lost && lost_joint < 0) lost_joint = j;
    }
  }
  ASSERT_GE(lost_joint, 0) << "no drive was lost";
  EXPECT_GE(rig.act[lost_joint].missed, 3U);  // >= --max-missed: the cycle faults data_lost
  bool comm_lost = false;
  for (const auto& e : pop_all(*rig.io)) comm_lost |= e.kind == daemon::DriveEventKind::comm && e.code == 1;
  EXPECT_TRUE(comm_lost);
  // A loaded machine can make every frame missing (the reads came after the next SYNC) and
  // none late: the counts above held, but the late case itself was not exercised. Say so.
  if (rig.io->master().health(0).late == late_before)
    GTEST_SKIP() << "no frame was late on this run (all missing): the late case was not exercised";
}

// Issue 12 hole 4: the temperature's staleness count started at 2^31 - 1 and wrapped after
// ~25 days at 1 kHz, and a drive without temperature then read valid (at 0 degC).
TEST(MasterDriveIo, the_temperature_staleness_count_saturates_and_never_wraps_back_to_valid) {
  daemon::CyclesSince never;
  EXPECT_FALSE(never.within(100));
  daemon::CyclesSince c{daemon::CyclesSince::kNever - 5};
  for (int k = 0; k < 10; ++k) c.tick(false);  // past where a 32-bit count wraps
  EXPECT_EQ(c.n, daemon::CyclesSince::kNever);
  EXPECT_FALSE(c.within(100));
  c.tick(true);
  EXPECT_TRUE(c.within(0));
  for (int k = 0; k < 100; ++k) c.tick(false);
  EXPECT_TRUE(c.within(100));
  c.tick(false);
  EXPECT_FALSE(c.within(100));
}

// `ip link set vcan0 down` mid-hold, below the process: a bus that reports Down (as a raw CAN
// socket on a downed interface) -> the master's link state -> MasterDriveIo -> the cycle's
// fault monitor. The cycle faults; bus_down stays a present cause, named in status, for every
// cycle the link is down, so reset is refused with the interface's name (it was accepted in
// the first second before: the send errors of the sync-last schedule never reached the
// monitor). Once the link is up and the drives answer again, reset goes to disabled.
TEST(MasterDriveIo, a_bus_link_down_is_a_present_fault_cause_and_reset_waits_for_the_link) {
  const auto robot = demo_robot();
  const std::string bus = "sim:mdio-down-" + std::to_string(getpid());
  std::string err;
  std::atomic<bool> down{false};
  std::vector<std::unique_ptr<drivers::CanBus>> fb, mb;
  fb.push_back(drivers::open_bus(bus, {}, err));
  mb.push_back(std::make_unique<drivers::testing::BreakableBus>(drivers::open_bus(bus, {}, err), down));
  std::vector<drivers::testing::FakeDriveSpec> specs;
  for (const auto& j : robot.joints)
    specs.push_back({static_cast<std::uint8_t>(j.node_id), 0, {}, static_cast<std::uint32_t>(std::lround(1000 * j.rated_current_A)), false});
  drivers::testing::FakeDriveSet fakes(std::move(fb), specs);
  std::vector<drivers::DriveConfig> drives;
  ASSERT_TRUE(daemon::drive_configs_from_description(robot, 1, drives, err)) << err;
  drivers::MasterConfig mc;
  mc.period = 4ms;
  mc.sdo_timeout = 500ms;
  auto master = drivers::Master::configure(std::move(mb), {}, mc, std::move(drives), err);
  ASSERT_TRUE(master) << err;
  daemon::MasterDriveIo io(std::move(master));
  fakes.start();
  ASSERT_TRUE(io.bring_up(err)) << err;
  const std::optional<model::Model> model = model::Model::build(robot, &err);
  ASSERT_TRUE(model) << err;
  daemon::CycleConfig cc;
  cc.period = 4ms;
  daemon::ControlCycle cycle(*model, io, cc, true);
  std::uint32_t seq = 0;
  auto run = [&](int n) {
    for (int k = 0; k < n; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      const std::int64_t now = std::chrono::duration_cast<std::chrono::nanoseconds>(t0.time_since_epoch()).count();
      cycle.step(now, now + 3'000'000, 0);
      std::this_thread::sleep_until(t0 + 4ms);
    }
  };
  // The reply to a command (taken by the next step).
  auto send = [&](daemon::CommandKind kind, daemon::Mode m = daemon::Mode::disabled) {
    daemon::Command c;
    c.kind = kind;
    c.mode = m;
    c.seq = ++seq;
    EXPECT_TRUE(cycle.commands().push(c));
    daemon::CommandReply r;
    for (int k = 0; k < 400; ++k) {  // a drive fault reset replies once the drives are reset
      run(1);
      while (cycle.replies().pop(r))
        if (r.seq == c.seq) return r;
    }
    ADD_FAILURE() << "no reply";
    return r;
  };
  auto status = [&] {
    daemon::Status st;
    EXPECT_TRUE(cycle.status().load(st));
    return st;
  };
  const std::string reason = "bus_down: " + bus + " is down";
  run(20);
  ASSERT_TRUE(send(daemon::CommandKind::set_mode, daemon::Mode::hold).ok);
  run(20);
  ASSERT_EQ(cycle.mode(), daemon::Mode::hold);
  down = true;
  run(3);
  ASSERT_EQ(cycle.mode(), daemon::Mode::fault);
  EXPECT_NE(status().fault_latched & daemon::kFaultBusDown, 0u);
  for (int k = 0; k < 50; ++k) {  // down: present every cycle, named
    run(1);
    const daemon::Status st = status();
    ASSERT_NE(st.fault_causes & daemon::kFaultBusDown, 0u) << "cycle " << k;
    ASSERT_EQ(st.fault_reason, reason) << "cycle " << k;
  }
  const daemon::CommandReply refused = send(daemon::CommandKind::reset);
  EXPECT_FALSE(refused.ok);
  EXPECT_EQ(refused.reason, reason);
  EXPECT_EQ(cycle.mode(), daemon::Mode::fault);
  down = false;
  bool reset = false;
  for (int k = 0; k < 20 && !reset; ++k) reset = send(daemon::CommandKind::reset).ok;  // once the drives answer again
  EXPECT_TRUE(reset);
  EXPECT_EQ(cycle.mode(), daemon::Mode::disabled);  // never back to torque by itself
  EXPECT_EQ(status().fault_causes & daemon::kFaultBusDown, 0u);
  EXPECT_TRUE(status().fault_reason.empty());
  fakes.stop();
  (void)drivers::unlink_sim_bus(bus, err);
}

}  // namespace
