// daemon/cycle.hpp against the in-process demo plant (config/plants/demo.yaml): modes,
// refusals, the enabling keepalive, faults and reset, the paper's teaching acceptance
// (a push of 40 % of the Coulomb torque moves a joint in teach, not in hold; released at
// speed it stops with k = 0.9 and, the guarantee capping k, with k = 1.0), and no allocation
// in any mode.
#include "daemon/cycle.hpp"

#include "alloc_counter.hpp"
#include "config/plant_loader.hpp"
#include "drivers/canopen.hpp"
#include "plant_drive_io.hpp"

#include <gtest/gtest.h>

#include <memory>
#include <sys/resource.h>
#include <thread>

namespace ff::daemon {
namespace {

using namespace std::chrono_literals;
constexpr std::int64_t kPeriodNs = 1'000'000;

struct Rig {
  std::optional<model::Model> model, truth;
  std::unique_ptr<model::PlantSim> plant;
  std::unique_ptr<testing::PlantDriveIo> io;
  std::unique_ptr<ControlCycle> cycle;
  std::int64_t now = 1'000'000'000;
  std::uint32_t seq = 0;

  explicit Rig(const model::VecJ* q0 = nullptr) {
    const auto r = config::load_plant_file(std::string(FF_SOURCE_DIR) + "/config/plants/demo.yaml");
    if (!r.plant) throw std::runtime_error(config::format_errors(r.errors));
    std::string err;
    if (!config::build_plant(*r.plant, model, truth, &err)) throw std::runtime_error(err);
    plant = std::make_unique<model::PlantSim>(*truth, r.plant->options);
    model::VecJ q = model::VecJ::Zero(model->joints());
    q[1] = 0.3;  // J2 forward, J3 level: gravity loads J2 and J3
    if (q0) q = *q0;
    plant->reset(q);
    io = std::make_unique<testing::PlantDriveIo>(*plant, 1ms);
    cycle = std::make_unique<ControlCycle>(*model, *io, CycleConfig{}, true);
  }
  void run(int cycles, std::function<void()> each = nullptr) {
    for (int i = 0; i < cycles; ++i) {
      if (each) each();
      cycle->step(now, now + kPeriodNs / 2, 0);
      now += kPeriodNs;
    }
  }
  CommandReply send(Command c) {
    c.seq = ++seq;
    EXPECT_TRUE(cycle->commands().push(c));
    run(1);
    CommandReply r;
    while (cycle->replies().pop(r))
      if (r.seq == c.seq) return r;
    ADD_FAILURE() << "no reply";
    return r;
  }
  CommandReply mode(Mode m) {
    Command c;
    c.kind = CommandKind::set_mode;
    c.mode = m;
    return send(c);
  }
  void keepalive(std::uint64_t client = 7) {
    Command c;
    c.kind = CommandKind::keepalive;
    c.client = client;
    c.seq = ++seq;
    cycle->commands().push(c);
  }
  void drain() {
    CommandReply r;
    while (cycle->replies().pop(r)) {
    }
    TelemetrySample s;
    while (cycle->telemetry().pop(s)) {
    }
    Event e;
    while (cycle->events().pop(e)) {
    }
  }
  std::vector<Event> events() {
    std::vector<Event> out;
    Event e;
    while (cycle->events().pop(e)) out.push_back(e);
    return out;
  }
  Status status() const {
    Status st;
    EXPECT_TRUE(cycle->status().load(st));
    return st;
  }
  double q(int j) const { return plant->state().q_rad[j]; }
  double dq(int j) const { return plant->state().dq_rad_s[j]; }
};

TEST(Cycle, starts_disabled_with_brakes_holding_and_no_torque) {
  Rig rig;
  const double q1 = rig.q(1);
  rig.run(500);
  EXPECT_EQ(rig.cycle->mode(), Mode::disabled);
  EXPECT_EQ(rig.q(1), q1);
  EXPECT_EQ(rig.io->last_tau(1), 0.0);
}

TEST(Cycle, teach_from_disabled_is_refused_with_a_reason) {
  Rig rig;
  rig.run(5);
  const CommandReply r = rig.mode(Mode::teach);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("enable first"), std::string_view::npos);
}

TEST(Cycle, an_expired_command_is_refused_unexecuted) {
  Rig rig;
  rig.run(5);
  Command c;
  c.kind = CommandKind::set_mode;
  c.mode = Mode::hold;
  c.expires_ns = rig.now - 1;
  const CommandReply r = rig.send(c);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("expired"), std::string_view::npos);
  EXPECT_EQ(rig.cycle->mode(), Mode::disabled);
  c.expires_ns = rig.now + kPeriodNs;
  EXPECT_TRUE(rig.send(c).ok);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
}

TEST(Cycle, hold_keeps_the_pose_against_gravity) {
  Rig rig;
  rig.run(5);
  const double q1 = rig.q(1), q2 = rig.q(2);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(2000);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  EXPECT_NEAR(rig.q(1), q1, 2e-3);
  EXPECT_NEAR(rig.q(2), q2, 2e-3);
}

TEST(Cycle, teach_needs_the_keepalive_and_falls_back_to_hold_without_it) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(100);
  EXPECT_FALSE(rig.mode(Mode::teach).ok);
  rig.keepalive();
  ASSERT_TRUE(rig.mode(Mode::teach).ok);
  // Keepalives at 50 Hz keep teach.
  rig.run(1000, [&, k = 0]() mutable {
    if (k++ % 20 == 0) rig.keepalive();
  });
  EXPECT_EQ(rig.cycle->mode(), Mode::teach);
  rig.drain();
  rig.run(205);  // 200 ms timeout
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  bool saw_loss = false;
  Event e;
  while (rig.cycle->events().pop(e)) saw_loss |= e.kind == EventKind::keepalive_lost;
  EXPECT_TRUE(saw_loss);
}

TEST(Cycle, silent_drive_faults_within_three_cycles_and_reset_waits_for_the_cause) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(50);
  rig.io->set_silent(3, true);
  int cycles = 0;
  while (rig.cycle->mode() != Mode::fault && cycles < 10) {
    rig.run(1);
    ++cycles;
  }
  EXPECT_EQ(rig.cycle->mode(), Mode::fault);
  EXPECT_LE(cycles, 3);
  Command reset;
  reset.kind = CommandKind::reset;
  EXPECT_FALSE(rig.send(reset).ok);
  rig.io->set_silent(3, false);
  rig.run(2);
  EXPECT_TRUE(rig.send(reset).ok);
  EXPECT_EQ(rig.cycle->mode(), Mode::disabled);  // never back to torque by itself
}

TEST(Cycle, reset_clears_a_drive_fault_with_a_cia402_fault_reset) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(20);
  rig.io->set_fault(2, true);  // stays until the drive gets a fault reset
  rig.run(2);
  ASSERT_EQ(rig.cycle->mode(), Mode::fault);
  Command reset;
  reset.kind = CommandKind::reset;
  reset.seq = ++rig.seq;
  ASSERT_TRUE(rig.cycle->commands().push(reset));
  rig.run(5);
  CommandReply r;
  bool replied = false;
  while (rig.cycle->replies().pop(r))
    if (r.seq == reset.seq) replied = r.ok;
  EXPECT_TRUE(replied);
  EXPECT_EQ(rig.cycle->mode(), Mode::disabled);
}

TEST(Cycle, estop_is_a_fault_left_by_reset_to_disabled) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  Command c;
  c.kind = CommandKind::estop;
  EXPECT_TRUE(rig.send(c).ok);
  rig.run(1);
  EXPECT_EQ(rig.cycle->mode(), Mode::fault);
  EXPECT_FALSE(rig.mode(Mode::hold).ok);
  c.kind = CommandKind::reset;
  EXPECT_TRUE(rig.send(c).ok);
  EXPECT_EQ(rig.cycle->mode(), Mode::disabled);
}

// An EMCY as MasterDriveIo reports it: name and text from the drivers' table.
DriveEvent emcy(int joint, std::uint16_t code, std::uint8_t error_register = 0x03) {
  const drivers::canopen::CodeEntry& c = drivers::canopen::emcy_entry(code);
  DriveEvent e;
  e.kind = DriveEventKind::emcy;
  e.joint = joint;
  e.node = static_cast<std::uint8_t>(joint + 1);
  e.code = code;
  e.error_register = error_register;
  e.name = c.name;
  e.text = c.text;
  return e;
}

const Event* find(const std::vector<Event>& ev, EventKind k) {
  for (const Event& e : ev)
    if (e.kind == k) return &e;
  return nullptr;
}

// The fake drive does not change its statusword: the EMCY alone must fault the cycle.
TEST(Cycle, an_emcy_in_hold_faults_and_the_events_and_status_carry_its_code_and_text) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(50);
  rig.drain();
  rig.io->report(emcy(2, 0x2310));
  const std::int64_t t_emcy = rig.now;
  rig.run(1);
  EXPECT_EQ(rig.cycle->mode(), Mode::fault);
  rig.run(2);
  for (int j = 0; j < rig.model->joints(); ++j) EXPECT_EQ(rig.io->last_tau(j), 0.0) << "joint " << j;
  const std::vector<Event> ev = rig.events();
  const Event* d = find(ev, EventKind::drive_event);
  ASSERT_NE(d, nullptr);
  EXPECT_EQ(d->drive.kind, DriveEventKind::emcy);
  EXPECT_EQ(d->code, 0x2310u);
  EXPECT_EQ(d->drive.code, 0x2310);
  EXPECT_EQ(d->drive.text, "Continuous over current");
  EXPECT_EQ(d->drive.error_register, 0x03);
  EXPECT_EQ(d->drive.node, 3);
  EXPECT_EQ(d->joint, 2);
  EXPECT_EQ(d->t_ns, t_emcy);
  EXPECT_EQ(d->from, Mode::hold);  // the mode it came in
  const Event* f = find(ev, EventKind::fault);
  ASSERT_NE(f, nullptr);
  EXPECT_EQ(f->code, static_cast<std::uint32_t>(kFaultDrive));
  EXPECT_EQ(f->joint, 2);
  EXPECT_EQ(f->reason, "drive EMCY");
  EXPECT_EQ(f->drive.code, 0x2310);
  const Event* m = find(ev, EventKind::mode_changed);
  ASSERT_NE(m, nullptr);
  EXPECT_EQ(m->to, Mode::fault);
  EXPECT_EQ(m->drive.code, 0x2310);
  Status st = rig.status();
  EXPECT_EQ(st.fault_latched, static_cast<std::uint32_t>(kFaultDrive));
  EXPECT_EQ(st.fault_emcy.kind, DriveEventKind::emcy);
  EXPECT_EQ(st.fault_emcy.code, 0x2310);
  // The EMCY is an edge: once it has passed, reset goes to disabled and forgets it.
  Command reset;
  reset.kind = CommandKind::reset;
  EXPECT_TRUE(rig.send(reset).ok);
  EXPECT_EQ(rig.cycle->mode(), Mode::disabled);
  st = rig.status();
  EXPECT_EQ(st.fault_emcy.kind, DriveEventKind::none);
  EXPECT_EQ(st.fault_latched, 0u);
}

TEST(Cycle, an_emcy_while_disabled_an_error_reset_and_nmt_are_reported_without_a_fault) {
  Rig rig;
  rig.run(5);
  rig.drain();
  rig.io->report(emcy(0, 0x4310, 0x09));  // no torque: nothing to take away
  rig.run(2);
  EXPECT_EQ(rig.cycle->mode(), Mode::disabled);
  std::vector<Event> ev = rig.events();
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].kind, EventKind::drive_event);
  EXPECT_EQ(ev[0].drive.text, "Excess temperature drive");
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(50);
  rig.drain();
  rig.io->report(emcy(1, 0x0000, 0x00));  // error reset / no error
  DriveEvent nmt;
  nmt.kind = DriveEventKind::nmt;
  nmt.joint = 4;
  nmt.code = 0x7F;
  rig.io->report(nmt);
  rig.run(2);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  ev = rig.events();
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0].drive.code, 0x0000);
  EXPECT_EQ(ev[0].drive.text, "Error reset or no error");
  EXPECT_EQ(ev[1].drive.kind, DriveEventKind::nmt);
  EXPECT_EQ(ev[1].joint, 4);
  EXPECT_EQ(find(ev, EventKind::fault), nullptr);
}

// The statusword fault may come a cycle before the EMCY that explains it.
TEST(Cycle, an_emcy_after_a_drive_fault_is_recorded_as_the_faults_emcy) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(50);
  rig.io->set_fault(1, true);
  rig.run(1);
  ASSERT_EQ(rig.cycle->mode(), Mode::fault);
  EXPECT_EQ(rig.status().fault_emcy.kind, DriveEventKind::none);
  rig.io->report(emcy(1, 0x3210, 0x05));
  rig.io->report(emcy(1, 0x2310));  // a second one does not replace the first
  rig.run(1);
  const Status st = rig.status();
  EXPECT_EQ(st.fault_emcy.code, 0x3210);
  EXPECT_EQ(st.fault_emcy.text, "DC link over-voltage");
}

TEST(Cycle, drive_events_are_taken_at_most_kDriveEventsPerCycle_a_cycle_and_none_is_lost) {
  Rig rig;
  rig.run(5);
  rig.drain();
  for (int i = 0; i < 40; ++i) rig.io->report(emcy(i % 6, static_cast<std::uint16_t>(0x1000 + i)));
  rig.run(1);
  EXPECT_EQ(rig.events().size(), static_cast<std::size_t>(ControlCycle::kDriveEventsPerCycle));
  rig.run(2);
  const std::vector<Event> rest = rig.events();
  ASSERT_EQ(rest.size(), 40u - ControlCycle::kDriveEventsPerCycle);
  EXPECT_EQ(rest.back().drive.code, 0x1000 + 39);
}

TEST(Cycle, an_emcy_fault_allocates_nothing) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(100);
  rig.io->report(emcy(3, 0x8110));
  std::size_t allocations = 0;
  {
    ff::testing::AllocationScope scope;
    rig.run(20);
    allocations = scope.count();
  }
  EXPECT_EQ(rig.cycle->mode(), Mode::fault);
  EXPECT_EQ(rig.status().fault_emcy.code, 0x8110);
  EXPECT_EQ(allocations, 0u);
}

// Paper 000 III.B and IV.A with the demo plant, joint 1 (a yaw joint: no gravity torque
// about it, dither compensation). Push = 40 % of its Coulomb torque.
struct PushResult {
  double moved_rad, speed_at_release, coast_rad, stop_s;
};
PushResult push_joint1(Mode mode, double k) {
  Rig rig;
  const int j = 0;
  const double fc_Nm = rig.model->friction(j).terms({0, 0.1, 0, 40, 0}, {}).coulomb_Nm;
  rig.run(5);
  EXPECT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(300);
  if (mode == Mode::teach) {
    Command c;
    c.kind = CommandKind::set_k;
    c.value = k;
    EXPECT_TRUE(rig.send(c).ok);
    rig.keepalive();
    EXPECT_TRUE(rig.mode(Mode::teach).ok);
  }
  const double q0 = rig.q(j);
  model::VecJ push = model::VecJ::Zero(rig.model->joints());
  push[j] = 0.4 * fc_Nm;
  rig.plant->set_external_torque(push);
  int tick = 0;
  auto ka = [&] {
    if (tick++ % 20 == 0) rig.keepalive();
  };
  rig.run(1500, ka);
  PushResult r{};
  r.moved_rad = rig.q(j) - q0;
  r.speed_at_release = rig.dq(j);
  rig.plant->set_external_torque(model::VecJ::Zero(rig.model->joints()));
  const double q_release = rig.q(j);
  int stop_cycle = -1;
  for (int c = 0; c < 3000; ++c) {
    rig.run(1, ka);
    if (stop_cycle < 0 && std::abs(rig.dq(j)) < 1e-3) stop_cycle = c;
  }
  r.coast_rad = rig.q(j) - q_release;
  r.stop_s = stop_cycle < 0 ? -1.0 : stop_cycle * 1e-3;
  EXPECT_EQ(rig.cycle->mode(), mode);
  return r;
}

TEST(CycleAcceptance, push_of_40_percent_coulomb_moves_in_teach_not_in_hold) {
  const PushResult hold = push_joint1(Mode::hold, 0.9);
  const PushResult teach = push_joint1(Mode::teach, 0.9);
  std::printf("J1 pushed with 0.4 fc for 1.5 s: hold moved %.4f rad, teach moved %.3f rad at %.3f rad/s\n",
              hold.moved_rad, teach.moved_rad, teach.speed_at_release);
  EXPECT_LT(std::abs(hold.moved_rad), 0.01);
  EXPECT_GT(teach.moved_rad, 0.1);
}

// With the paper's law k = 1.0 flapped (never stopped within 3 s). The robust law caps the
// compensation at c = (1 - eps)(1 - delta) of the model whatever k is (model/compensation.hpp,
// GUARANTEE), so k = 1.0 stops as k = 0.9 does.
TEST(CycleAcceptance, released_at_speed_stops_with_k_09_and_with_k_1_the_guarantee_caps_k) {
  const PushResult k09 = push_joint1(Mode::teach, 0.9);
  const PushResult k10 = push_joint1(Mode::teach, 1.0);
  std::printf("released at %.3f rad/s: k=0.9 coasts %.3f rad and stops after %.3f s; "
              "k=1.0 coasts %.3f rad, %s after %.3f s\n",
              k09.speed_at_release, k09.coast_rad, k09.stop_s, k10.coast_rad,
              k10.stop_s < 0 ? "still moving (flap)" : "stopped", k10.stop_s);
  EXPECT_GT(k09.speed_at_release, 0.1);
  EXPECT_GT(k09.stop_s, 0.0);
  EXPECT_LT(k09.stop_s, 0.5);
  EXPECT_GT(k10.stop_s, 0.0);
  EXPECT_LT(k10.stop_s, 0.5);
  EXPECT_NEAR(k10.coast_rad, k09.coast_rad, 1e-9);  // the same law: k = 1.0 is capped to c
}

TEST(Cycle, step_allocates_nothing_in_any_mode) {
  Rig rig;
  rig.run(5);
  std::size_t allocations = 0;
  auto count_run = [&](int n, std::function<void()> each = nullptr) {
    ff::testing::AllocationScope scope;
    rig.run(n, each);
    allocations += scope.count();
  };
  count_run(200);                      // disabled
  Command c;
  c.kind = CommandKind::set_mode;
  c.mode = Mode::hold;
  rig.cycle->commands().push(c);
  count_run(500);                      // enabling, hold
  rig.keepalive();
  c.mode = Mode::teach;
  rig.cycle->commands().push(c);
  int t = 0;
  count_run(1000, [&] {
    if (t++ % 20 == 0) rig.keepalive();
  });                                  // teach
  rig.io->set_silent(0, true);
  count_run(50);                       // fault
  EXPECT_EQ(rig.cycle->mode(), Mode::fault);
  EXPECT_EQ(allocations, 0u);
}

}  // namespace
}  // namespace ff::daemon

namespace ff::daemon {
namespace {

// After warm-up the cycle thread takes no page faults: minor faults of the thread
// (getrusage RUSAGE_THREAD) stay flat over 5000 cycles in hold and teach.
TEST(Cycle, takes_no_page_faults_after_warm_up) {
  Rig rig;
  long faults = -1;
  std::thread t([&] {
    rig.run(5);
    rig.mode(Mode::hold);
    rig.run(1000);
    rig.keepalive();
    rig.mode(Mode::teach);
    int k = 0;
    auto ka = [&] {
      if (k++ % 20 == 0) rig.keepalive();
    };
    rig.run(1000, ka);  // warm-up: every code path and buffer touched once
    rig.drain();
    rusage before{}, after{};
    getrusage(RUSAGE_THREAD, &before);
    for (int i = 0; i < 5000; ++i) {
      ka();
      rig.cycle->step(rig.now, rig.now + kPeriodNs / 2, 0);
      rig.now += kPeriodNs;
      if (i % 1000 == 999) rig.drain();
    }
    getrusage(RUSAGE_THREAD, &after);
    faults = after.ru_minflt - before.ru_minflt;
  });
  t.join();
  EXPECT_EQ(rig.cycle->mode(), Mode::teach);
  EXPECT_EQ(faults, 0);
}

}  // namespace
}  // namespace ff::daemon
