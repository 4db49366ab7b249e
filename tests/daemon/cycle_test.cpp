// daemon/cycle.hpp against the in-process demo plant (config/plants/demo.yaml): modes,
// refusals, the enabling keepalive, faults and reset, the paper's teaching acceptance
// (a push of 40 % of the Coulomb torque moves a joint in teach, not in hold; released at
// speed it stops with k = 0.9 and, the guarantee capping k, with k = 1.0), and no allocation
// in any mode (the external-torque estimate and flange wrench every cycle, a contact stop).
#include "daemon/cycle.hpp"

#include "alloc_counter.hpp"
#include "config/plant_loader.hpp"
#include "drivers/canopen.hpp"
#include "cycle_rig.hpp"

#include <gtest/gtest.h>

#include <functional>
#include <limits>
#include <memory>
#include <sys/resource.h>
#include <thread>

namespace ff::daemon {
namespace {

using namespace std::chrono_literals;
constexpr std::int64_t kPeriodNs = testing::kCyclePeriodNs;

struct Rig : testing::CycleRig {
  explicit Rig(const model::VecJ* q0 = nullptr, const std::function<void(model::RobotDescription&)>& tweak = nullptr) {
    config::PlantDescription p = testing::load_plant("demo.yaml");
    if (tweak) tweak(p.model);
    model::VecJ q = model::VecJ::Zero(static_cast<int>(p.model.joints.size()));
    q[1] = 0.3;  // J2 forward, J3 level: gravity loads J2 and J3
    if (q0) q = *q0;
    start(p, q);
  }
  void run(int cycles, std::function<void()> each = nullptr) {
    for (int i = 0; i < cycles; ++i) {
      if (each) each();
      step();
    }
  }
  CommandReply mode(Mode m) { return set_mode(m); }
  // Teach as ffctl asks for it (keepalives every 20 ms while it waits).
  CommandReply teach() {
    keepalive();
    return teach_as_ffctl([this] {
      run(50, [&, i = 0]() mutable {
        if (i++ % 20 == 0) keepalive();
      });
    });
  }
  std::vector<Event> events() { return take_events(); }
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
  rig.run(300);  // the gravity check's verdict (daemon/gravity_check.hpp) comes first
  EXPECT_FALSE(rig.mode(Mode::teach).ok);
  ASSERT_TRUE(rig.teach().ok);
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
    EXPECT_TRUE(rig.teach().ok);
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

// ---- Safety holes of issue 12 and the locks and recovery of issue 10 ----

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// Stands still at q0; from nan_after_s on it returns NaN (a broken trajectory or a law gone
// wrong: finite measurements, a non-finite command). Counts live instances (leak checks).
class TestTrajectory : public JointTrajectory {
 public:
  static inline int alive = 0;
  TestTrajectory(const std::array<double, kJ>& q0, double duration_s, double nan_after_s = 1e9)
      : q0_(q0), duration_s_(duration_s), nan_after_s_(nan_after_s) {
    ++alive;
  }
  ~TestTrajectory() override { --alive; }
  double duration_s() const noexcept override { return duration_s_; }
  void sample(double t_s, double* q, double* dq, double* ddq, int n) const noexcept override {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (int j = 0; j < n; ++j) {
      q[j] = t_s >= nan_after_s_ ? nan : q0_[j];
      dq[j] = ddq[j] = 0.0;
    }
  }

 private:
  std::array<double, kJ> q0_;
  double duration_s_, nan_after_s_;
};

std::array<double, kJ> pose_of(const Rig& rig) {
  std::array<double, kJ> q{};
  for (int j = 0; j < rig.model->joints(); ++j) q[j] = rig.q(j);
  return q;
}

// hold, enabled (300 cycles), then the given mode: teach (with keepalives from `tick`),
// playback or identify (a trajectory standing still for 10 s).
void enter_mode(Rig& rig, Mode m) {
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(300);
  if (m == Mode::teach) {
    ASSERT_TRUE(rig.teach().ok);
  } else if (m == Mode::playback || m == Mode::identify) {
    Command c;
    c.kind = m == Mode::playback ? CommandKind::play : CommandKind::identify;
    c.trajectory = new TestTrajectory(pose_of(rig), 10.0);
    ASSERT_TRUE(rig.send(c).ok);
  }
  ASSERT_EQ(rig.cycle->mode(), m);
}

Command lock(int joint, bool on = true) {
  Command c;
  c.kind = CommandKind::lock_joint;
  c.joint = joint;
  c.ivalue = on ? 1 : 0;
  return c;
}

// Issue 12 hole 1: the command was zeroed and the fault bit overwritten the next cycle.
TEST(CycleSafety, a_non_finite_command_latches_a_fault_that_stays) {
  Rig rig;
  enter_mode(rig, Mode::hold);
  Command c;
  c.kind = CommandKind::play;
  c.trajectory = new TestTrajectory(pose_of(rig), 10.0, 0.05);
  ASSERT_TRUE(rig.send(c).ok);
  rig.run(100);
  EXPECT_EQ(rig.cycle->mode(), Mode::fault);
  rig.run(200);
  EXPECT_EQ(rig.cycle->mode(), Mode::fault);  // latched: it does not clear itself
  const Status st = rig.status();
  EXPECT_NE(st.fault_latched & kFaultNonFinite, 0u) << st.fault_latched;
  for (int j = 0; j < rig.model->joints(); ++j) EXPECT_EQ(rig.io->last_tau(j), 0.0) << j;
  // The law is finite again once at rest (no trajectory): reset leaves it.
  Command reset;
  reset.kind = CommandKind::reset;
  EXPECT_TRUE(rig.send(reset).ok);
  EXPECT_EQ(rig.cycle->mode(), Mode::disabled);
}

// Issue 12 hole 2: a drive that leaves Operation enabled without a Fault (drive-side quick
// stop or disable) was caught only in hold.
TEST(CycleSafety, a_drive_leaving_operation_enabled_faults_in_every_torque_mode) {
  for (Mode m : {Mode::hold, Mode::teach, Mode::playback, Mode::identify}) {
    Rig rig;
    enter_mode(rig, m);
    rig.drain();
    rig.io->set_dropped(2, true);
    int cycles = 0;
    while (rig.cycle->mode() != Mode::fault && cycles < 100) {
      if (m == Mode::teach && cycles % 20 == 0) rig.keepalive();
      rig.run(1);
      ++cycles;
    }
    EXPECT_EQ(rig.cycle->mode(), Mode::fault) << mode_name(m);
    EXPECT_LE(cycles, 2) << mode_name(m);
    const Status st = rig.status();
    EXPECT_NE(st.fault_latched & kFaultDrive, 0u) << mode_name(m);
    const std::vector<Event> ev = rig.events();
    const Event* f = find(ev, EventKind::fault);
    ASSERT_NE(f, nullptr) << mode_name(m);
    EXPECT_EQ(f->joint, 2) << mode_name(m);
    // The drive's state is its own: once it is back, reset leaves the fault.
    rig.io->set_dropped(2, false);
    Command reset;
    reset.kind = CommandKind::reset;
    EXPECT_TRUE(rig.send(reset).ok) << mode_name(m);
  }
}

// Issue 12 hole 5: a full replies ring dropped the retired trajectory unfreed.
TEST(CycleSafety, a_full_reply_ring_hands_the_retired_trajectory_back_later) {
  {
    Rig rig;
    rig.run(5);
    for (std::size_t i = 0; i < rig.cycle->replies().capacity(); ++i) rig.keepalive();
    rig.run(1);  // 64 replies: the ring is full, nobody drains it
    Command c;
    c.kind = CommandKind::play;  // refused in disabled: the trajectory comes back
    c.seq = ++rig.seq;
    c.trajectory = new TestTrajectory(pose_of(rig), 1.0);
    ASSERT_TRUE(rig.cycle->commands().push(c));
    rig.run(1);
    EXPECT_EQ(TestTrajectory::alive, 1);
    int returned = 0;
    for (int round = 0; round < 3; ++round) {  // the server drains; the cycle runs on
      CommandReply r;
      while (rig.cycle->replies().pop(r)) {
        returned += r.retired != nullptr;
        delete r.retired;
      }
      rig.run(1);
    }
    EXPECT_EQ(returned, 1);
    EXPECT_EQ(TestTrajectory::alive, 0);
  }
  EXPECT_EQ(TestTrajectory::alive, 0);
}

// Issue 12 hole 6 at the cycle's side: request_estop() needs no ring slot.
TEST(CycleSafety, request_estop_faults_the_next_cycle_even_with_the_command_ring_full) {
  Rig rig;
  enter_mode(rig, Mode::hold);
  Command c;
  c.kind = CommandKind::capture_pose;
  while (rig.cycle->commands().push(c)) {
  }
  rig.cycle->request_estop();
  rig.run(1);
  EXPECT_EQ(rig.cycle->mode(), Mode::fault);
  EXPECT_NE(rig.status().fault_latched & kFaultEstop, 0u);
  rig.drain();
  Command reset;
  reset.kind = CommandKind::reset;
  EXPECT_TRUE(rig.send(reset).ok);
  EXPECT_EQ(rig.cycle->mode(), Mode::disabled);
}

// Issue 10 item 3. The hand: an external torque that drives the dragged joint's speed along
// a profile (ramp to 30 deg/s in 0.5 s, 1 s at 30 deg/s, ramp down), like an operator.
struct DragResult {
  double dragged_peak_deg_s = 0.0;
  std::array<double, kJ> lock_dev_deg{};
};
// The hand here is a joint torque that keeps the joint at 30 deg/s against the teach speed
// limit's damping: up to several Coulomb torques (dragging J2 with J3 locked reads as 260 N at
// the flange), beyond the guiding thresholds of the contact detection (docs/teaching.md
// section 6), which would end teach. This test is about the locks: the thresholds are raised
// out of its way.
DragResult drag_with_locks(int dragged, JointMask locks) {
  Rig rig(nullptr, [](model::RobotDescription& d) {
    d.contact.teach_force_threshold_N = 2000.0;
    d.contact.teach_joint_ratio = 100.0;
  });
  enter_mode(rig, Mode::teach);
  for (int j = 0; j < rig.model->joints(); ++j) {
    if (locks & joint_bit(j)) {
      EXPECT_TRUE(rig.send(lock(j)).ok);
    }
  }
  std::array<double, kJ> q0 = pose_of(rig);
  DragResult r;
  const double v_max = 30.0 * kDeg;
  const double fc_Nm = rig.model->friction(dragged).terms({0, 0.1, 0, 40, 0}, {}).coulomb_Nm;
  int k = 0;
  model::VecJ ext = model::VecJ::Zero(rig.model->joints());
  rig.run(2000, [&] {
    if (k % 20 == 0) rig.keepalive();
    const double t = k++ * 1e-3;
    const double v_ref = v_max * std::clamp(std::min(t / 0.5, (2.0 - t) / 0.5), 0.0, 1.0);
    ext[dragged] = fc_Nm * ((v_ref > 0.0 ? 1.0 : 0.0) + 10.0 * (v_ref - rig.dq(dragged)) / v_max);
    rig.plant->set_external_torque(ext);
    r.dragged_peak_deg_s = std::max(r.dragged_peak_deg_s, std::abs(rig.dq(dragged)) / kDeg);
    for (int j = 0; j < rig.model->joints(); ++j)
      if (locks & joint_bit(j)) r.lock_dev_deg[j] = std::max(r.lock_dev_deg[j], std::abs(rig.q(j) - q0[j]) / kDeg);
  });
  EXPECT_EQ(rig.cycle->mode(), Mode::teach);
  return r;
}

TEST(CycleLocks, a_locked_joint_stays_within_0_2_deg_while_another_is_dragged_at_30_deg_s) {
  struct Case {
    int dragged;
    JointMask locks;
  };
  for (const Case& c : {Case{0, joint_bit(1) | joint_bit(2)}, Case{1, joint_bit(2) | joint_bit(4)}, Case{2, joint_bit(1)},
                        Case{3, joint_bit(4) | joint_bit(5)}}) {
    const DragResult r = drag_with_locks(c.dragged, c.locks);
    EXPECT_GT(r.dragged_peak_deg_s, 25.0) << "J" << c.dragged + 1 << " was not dragged at ~30 deg/s";
    for (int j = 0; j < kJ; ++j) {
      if (!(c.locks & joint_bit(j))) continue;
      std::printf("drag J%d at peak %.1f deg/s: locked J%d deviates %.4f deg\n", c.dragged + 1, r.dragged_peak_deg_s,
                  j + 1, r.lock_dev_deg[j]);
      EXPECT_LT(r.lock_dev_deg[j], 0.2) << "drag J" << c.dragged + 1 << ", locked J" << j + 1;
    }
  }
}

TEST(CycleLocks, locks_clear_on_fault_reset_and_disable_and_status_shows_them) {
  Rig rig;
  enter_mode(rig, Mode::hold);
  ASSERT_TRUE(rig.send(lock(1)).ok);
  ASSERT_TRUE(rig.send(lock(3)).ok);
  EXPECT_EQ(rig.status().locked_mask, joint_bit(1) | joint_bit(3));
  EXPECT_NE(rig.status().last.flags[1] & kJointLocked, 0);
  Command c;
  c.kind = CommandKind::estop;
  EXPECT_TRUE(rig.send(c).ok);
  rig.run(1);
  ASSERT_EQ(rig.cycle->mode(), Mode::fault);
  EXPECT_EQ(rig.status().locked_mask, 0u);
  c.kind = CommandKind::reset;
  EXPECT_TRUE(rig.send(c).ok);
  EXPECT_EQ(rig.status().locked_mask, 0u);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  ASSERT_TRUE(rig.send(lock(2)).ok);
  EXPECT_EQ(rig.status().locked_mask, joint_bit(2));
  ASSERT_TRUE(rig.mode(Mode::disabled).ok);
  rig.run(1);
  EXPECT_EQ(rig.status().locked_mask, 0u);
  EXPECT_EQ(rig.status().last.flags[2] & kJointLocked, 0);
}

// Issue 10 item 4: J5 (range +-120 deg, hard-limit fault 0.05 rad beyond) resting outside.
constexpr int kJ5 = 4;
double j5_push_Nm(const Rig& rig) { return 2.0 * rig.model->friction(kJ5).terms({0, 0.1, 0, 40, 0}, {}).coulomb_Nm; }

// In teach, pushes J5 for `cycles`: with a constant torque `tau`, or (v_ref != 0) like a hand
// that moves it at v_ref. Returns the outermost q reached (towards +).
double push_j5(Rig& rig, double tau, int cycles, double v_ref = 0.0) {
  const double fc = j5_push_Nm(rig) / 2.0;
  model::VecJ ext = model::VecJ::Zero(rig.model->joints());
  double q_max = rig.q(kJ5);
  int k = 0;
  rig.run(cycles, [&] {
    if (k++ % 20 == 0) rig.keepalive();
    ext[kJ5] = v_ref == 0.0 ? tau : fc * (0.5 * (v_ref > 0 ? 1.0 : -1.0) + 2.0 * (v_ref - rig.dq(kJ5)) / std::abs(v_ref));
    rig.plant->set_external_torque(ext);
    q_max = std::max(q_max, rig.q(kJ5));
  });
  rig.plant->set_external_torque(model::VecJ::Zero(rig.model->joints()));
  return q_max;
}

// Teach J5 back in: an outward push is walled, an inward hand at 10 deg/s moves it in; true
// once it is inside, out of recovery, and teach went on without a fault.
bool teach_j5_back_in(Rig& rig) {
  EXPECT_TRUE(rig.teach().ok);
  const double q_before = rig.q(kJ5);
  const double q_out = push_j5(rig, +j5_push_Nm(rig), 500);  // outward, 2 x Coulomb: the wall holds
  std::printf("J5 in recovery at %.2f deg pushed outward with 2 x Coulomb: %.3f deg further out\n", q_before / kDeg,
              (q_out - q_before) / kDeg);
  EXPECT_LT(q_out - q_before, 0.5 * kDeg) << "moved outward in recovery";
  EXPECT_EQ(rig.cycle->mode(), Mode::teach);
  EXPECT_NE(rig.status().recovery_mask & joint_bit(kJ5), 0u);
  for (int i = 0; i < 20 && (rig.status().recovery_mask & joint_bit(kJ5)); ++i) push_j5(rig, 0.0, 100, -10.0 * kDeg);
  push_j5(rig, 0.0, 200, -10.0 * kDeg);  // on into the range
  int k = 0;
  rig.run(500, [&] {
    if (k++ % 20 == 0) rig.keepalive();
  });
  EXPECT_EQ(rig.cycle->mode(), Mode::teach) << "fault " << rig.status().fault_latched;
  return rig.q(kJ5) < rig.model->joint(kJ5).pos_max_rad && rig.status().recovery_mask == 0;
}

TEST(CycleRecovery, a_joint_outside_its_range_at_start_up_can_be_enabled_and_taught_back_in) {
  model::VecJ q0 = model::VecJ::Zero(6);
  q0[1] = 0.3;
  q0[kJ5] = 125.0 * kDeg;  // beyond the hard-limit fault at 120 deg + 0.05 rad
  Rig rig(&q0);
  rig.run(20);
  EXPECT_EQ(rig.cycle->mode(), Mode::disabled);  // no fault, no dead end
  Status st = rig.status();
  EXPECT_EQ(st.recovery_mask, joint_bit(kJ5));
  EXPECT_NE(st.last.flags[kJ5] & kJointRecovery, 0);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(300);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  EXPECT_NEAR(rig.q(kJ5), 125.0 * kDeg, 0.2 * kDeg);
  // No play or identify in recovery.
  Command c;
  c.kind = CommandKind::play;
  c.trajectory = new TestTrajectory(pose_of(rig), 1.0);
  const CommandReply r = rig.send(c);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("recovery"), std::string_view::npos) << r.reason;
  delete r.retired;
  EXPECT_TRUE(teach_j5_back_in(rig));
  std::printf("J5 taught back in from 125 deg to %.2f deg (limit 120)\n", rig.q(kJ5) / kDeg);
}

TEST(CycleRecovery, after_a_hard_limit_fault_reset_is_allowed_and_teach_brings_the_joint_back) {
  model::VecJ q0 = model::VecJ::Zero(6);
  q0[1] = 0.3;
  q0[kJ5] = 118.0 * kDeg;
  Rig rig(&q0);
  enter_mode(rig, Mode::hold);
  // A strong push in hold drives J5 past the hard-limit margin: fault, brakes.
  model::VecJ ext = model::VecJ::Zero(6);
  ext[kJ5] = 12.0;  // 4 x Coulomb: past the hold law's stiffness (M_jj wn^2, armature included)
  rig.plant->set_external_torque(ext);
  for (int i = 0; i < 4000 && rig.cycle->mode() != Mode::fault; ++i) rig.run(1);
  rig.plant->set_external_torque(model::VecJ::Zero(6));
  ASSERT_EQ(rig.cycle->mode(), Mode::fault);
  EXPECT_NE(rig.status().fault_latched & kFaultHardLimit, 0u);
  rig.run(50);
  ASSERT_GT(rig.q(kJ5), rig.model->joint(kJ5).pos_max_rad + 0.05);  // rests beyond the hard limit
  EXPECT_EQ(rig.status().recovery_mask, joint_bit(kJ5));
  Command reset;
  reset.kind = CommandKind::reset;
  const CommandReply rr = rig.send(reset);
  EXPECT_TRUE(rr.ok) << rr.reason;
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(300);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  EXPECT_TRUE(teach_j5_back_in(rig));
}

TEST(Cycle, step_allocates_nothing_in_any_mode) {
  model::VecJ q0 = model::VecJ::Zero(6);
  q0[1] = 0.3;
  q0[kJ5] = 125.0 * kDeg;  // J5 in recovery: its law runs in teach
  Rig rig(&q0);
  rig.run(5);
  std::size_t allocations = 0;
  unsigned modes_seen = 0;
  bool locked_in_teach = false, recovery_in_teach = false;
  int t = 0;
  bool keepalives = false;
  const std::function<void()> each = [&] {  // built outside the counted scopes
    if (keepalives && t++ % 20 == 0) rig.keepalive();
    modes_seen |= 1u << static_cast<unsigned>(rig.cycle->mode());
    if (rig.cycle->mode() == Mode::teach) {
      Status st;
      rig.cycle->status().load(st);
      locked_in_teach |= st.locked_mask != 0;
      recovery_in_teach |= st.recovery_mask != 0;
    }
  };
  auto count_run = [&](int n, bool with_keepalives = false) {
    keepalives = with_keepalives;
    ff::testing::AllocationScope scope;
    rig.run(n, [&each] { each(); });  // a small capture: no std::function allocation
    allocations += scope.count();
  };
  auto push = [&](Command c) {
    c.seq = ++rig.seq;
    ASSERT_TRUE(rig.cycle->commands().push(c));
  };
  count_run(200);  // disabled
  Command c;
  c.kind = CommandKind::set_mode;
  c.mode = Mode::hold;
  push(c);
  count_run(500);  // enabling, hold: the gravity check's windows (daemon/gravity_check.hpp) ran
  EXPECT_NE(rig.status().gravity.verdict, GravityVerdict::pending);
  EXPECT_NE(rig.status().gravity.verdict, GravityVerdict::none);
  rig.keepalive();
  c.mode = Mode::teach;
  push(c);
  count_run(2600, true);  // the first teach request runs the gravity probe (GC2), in hold
  rig.keepalive();
  push(c);
  push(lock(1));
  count_run(1000, true);  // teach, J2 locked, J5 in recovery
  c.mode = Mode::hold;
  push(c);
  count_run(10);
  // Playback and identify need J5 back in range: a fresh rig inside its range.
  rig.drain();
  Rig rig2;
  rig2.run(5);
  ASSERT_TRUE(rig2.mode(Mode::hold).ok);
  rig2.run(300);
  auto* play = new TestTrajectory(pose_of(rig2), 0.3);
  auto* ident = new TestTrajectory(pose_of(rig2), 0.3);
  unsigned modes2 = 0;
  std::size_t allocations2 = 0;
  const std::function<void()> each2 = [&] { modes2 |= 1u << static_cast<unsigned>(rig2.cycle->mode()); };
  bool contact_stopped = false;
  {
    Command p;
    p.kind = CommandKind::play;
    p.trajectory = play;
    p.seq = ++rig2.seq;
    rig2.cycle->commands().push(p);
    ff::testing::AllocationScope scope;
    rig2.run(400, each2);
    p.kind = CommandKind::identify;
    p.trajectory = ident;
    p.seq = ++rig2.seq;
    rig2.cycle->commands().push(p);
    rig2.run(100, each2);
    // A collision in identify (daemon/contact_check.hpp): detected, event, hold, this cycle.
    Eigen::Matrix<double, 6, 1> hit = Eigen::Matrix<double, 6, 1>::Zero();
    hit[2] = -300.0;
    rig2.plant->set_external_wrench(hit);
    rig2.run(100, each2);
    contact_stopped = rig2.cycle->mode() == Mode::hold;
    rig2.plant->set_external_wrench(Eigen::Matrix<double, 6, 1>::Zero());
    rig2.run(100, each2);
    allocations2 = scope.count();
  }
  CommandReply r;
  while (rig2.cycle->replies().pop(r)) delete r.retired;  // the play trajectory, retired by identify
  rig.io->set_silent(0, true);
  count_run(50);  // fault
  EXPECT_EQ(rig.cycle->mode(), Mode::fault);
  for (Mode m : {Mode::disabled, Mode::hold, Mode::teach, Mode::fault})
    EXPECT_NE(modes_seen & (1u << static_cast<unsigned>(m)), 0u) << mode_name(m) << " never entered";
  for (Mode m : {Mode::playback, Mode::identify})
    EXPECT_NE(modes2 & (1u << static_cast<unsigned>(m)), 0u) << mode_name(m) << " never entered";
  EXPECT_TRUE(locked_in_teach);
  EXPECT_TRUE(recovery_in_teach);
  EXPECT_TRUE(contact_stopped);
  EXPECT_NE(rig2.status().contact.kind, ContactKind::none);
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(allocations2, 0u);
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
    rig.teach();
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
