// daemon/fault_monitor.hpp on its own: every cause, evaluated after the law (a non-finite
// command latches), per-mode drive supervision, recovery bounds, EMCY latching and reset.
#include "daemon/fault_monitor.hpp"

#include "config/plant_loader.hpp"

#include <gtest/gtest.h>

#include <limits>

namespace ff::daemon {
namespace {

struct MonitorRig {
  std::optional<model::Model> model, truth;
  std::unique_ptr<FaultMonitor> fm;
  std::array<JointActual, kJ> act{};
  model::VecJ tau;
  std::array<double, kJ> bound{};
  FaultInputs in;

  MonitorRig() {
    const auto r = config::load_plant_file(std::string(FF_SOURCE_DIR) + "/config/plants/demo.yaml");
    if (!r.plant) throw std::runtime_error(config::format_errors(r.errors));
    std::string err;
    if (!config::build_plant(*r.plant, model, truth, &err)) throw std::runtime_error(err);
    fm = std::make_unique<FaultMonitor>(*model, FaultLimits{});
    tau = model::VecJ::Zero(model->joints());
    for (int j = 0; j < model->joints(); ++j) {
      act[j].fresh = true;
      act[j].enabled = true;
    }
    in.act = &act;
    in.tau_cmd_Nm = &tau;
    in.recovery_bound_rad = &bound;
    in.now_ns = 10'000'000'000;
  }
  bool eval(Mode m) {
    in.mode = m;
    fm->begin_cycle();
    return fm->evaluate(in);
  }
};

TEST(FaultMonitor, a_non_finite_command_enters_fault_and_stays_latched) {
  for (Mode m : {Mode::hold, Mode::teach, Mode::playback, Mode::identify}) {
    MonitorRig r;
    EXPECT_FALSE(r.eval(m));
    r.tau[3] = std::numeric_limits<double>::quiet_NaN();
    EXPECT_TRUE(r.eval(m)) << mode_name(m);
    EXPECT_EQ(r.fm->latched(), static_cast<std::uint32_t>(kFaultNonFinite));
    EXPECT_EQ(r.fm->blamed_joint(), 3);
    r.tau[3] = 0.0;  // fault: zero torque, the cause is gone, the latch is not
    EXPECT_FALSE(r.eval(Mode::fault));
    EXPECT_EQ(r.fm->present(), 0u);
    EXPECT_EQ(r.fm->latched(), static_cast<std::uint32_t>(kFaultNonFinite));
    r.fm->clear_latched();
    EXPECT_EQ(r.fm->latched(), 0u);
  }
}

TEST(FaultMonitor, a_drive_that_left_operation_enabled_is_a_drive_fault_in_every_torque_mode) {
  for (Mode m : {Mode::hold, Mode::teach, Mode::playback, Mode::identify}) {
    MonitorRig r;
    EXPECT_FALSE(r.eval(m));  // enabled: seen
    r.act[1].enabled = false;
    EXPECT_TRUE(r.eval(m)) << mode_name(m);
    EXPECT_EQ(r.fm->latched(), static_cast<std::uint32_t>(kFaultDrive));
    EXPECT_EQ(r.fm->blamed_joint(), 1);
  }
  // With torque off, a disabled drive is what was asked for.
  MonitorRig r;
  r.act[1].enabled = false;
  EXPECT_FALSE(r.eval(Mode::disabled));
}

TEST(FaultMonitor, a_drive_that_never_reaches_operation_enabled_faults_after_the_enable_timeout) {
  MonitorRig r;
  for (auto& a : r.act) a.enabled = false;
  r.in.enable_started_ns = r.in.now_ns;
  EXPECT_FALSE(r.eval(Mode::teach));  // still enabling
  r.in.now_ns += FaultLimits{}.enable_timeout_ns + 1;
  EXPECT_TRUE(r.eval(Mode::teach));
  EXPECT_EQ(r.fm->latched(), static_cast<std::uint32_t>(kFaultDrive));
  EXPECT_EQ(r.fm->blamed_joint(), 0);
}

TEST(FaultMonitor, every_measurement_cause_is_named_and_blames_the_first_joint) {
  struct Case {
    void (*set)(MonitorRig&);
    std::uint32_t cause;
    int joint;
  };
  const Case cases[] = {
      {[](MonitorRig& r) { r.act[2].fault = true; }, kFaultDrive, 2},
      {[](MonitorRig& r) { r.act[4].missed = 3; }, kFaultDataLost, 4},
      {[](MonitorRig& r) { r.act[0].dq_rad_s = std::numeric_limits<double>::infinity(); }, kFaultNonFinite | kFaultSpeed, 0},
      {[](MonitorRig& r) { r.act[1].q_rad = r.model->joint(1).pos_max_rad + 0.06; }, kFaultHardLimit, 1},
      {[](MonitorRig& r) { r.act[5].dq_rad_s = 1.3 * r.model->joint(5).speed_max_rad_s; }, kFaultSpeed, 5},
      {[](MonitorRig& r) { r.in.missed_deadlines = 6; }, kFaultOverrun, -1},
      {[](MonitorRig& r) { r.in.estop = true; }, kFaultEstop, -1},
      {[](MonitorRig& r) { r.in.bus_error = true; }, kFaultBus, -1},
  };
  for (const Case& c : cases) {
    MonitorRig r;
    EXPECT_FALSE(r.eval(Mode::hold));
    c.set(r);
    EXPECT_TRUE(r.eval(Mode::hold)) << c.cause;
    EXPECT_EQ(r.fm->latched(), c.cause);
    EXPECT_EQ(r.fm->blamed_joint(), c.joint) << c.cause;
  }
}

TEST(FaultMonitor, a_joint_in_recovery_faults_only_beyond_its_bound_plus_the_margin) {
  MonitorRig r;
  const double max = r.model->joint(4).pos_max_rad, m = FaultLimits{}.hard_limit_margin_rad;
  r.act[4].q_rad = max + 0.1;  // resting beyond the hard limit
  EXPECT_TRUE(r.eval(Mode::hold));  // not in recovery: a hard-limit fault
  MonitorRig rr;
  rr.act[4].q_rad = max + 0.1;
  rr.in.recovery = joint_bit(4);
  rr.bound[4] = max + 0.1;
  EXPECT_FALSE(rr.eval(Mode::teach));
  rr.act[4].q_rad = max + 0.1 + 0.9 * m;  // a little further out: within the margin
  EXPECT_FALSE(rr.eval(Mode::teach));
  rr.act[4].q_rad = max + 0.1 + 1.1 * m;
  EXPECT_TRUE(rr.eval(Mode::teach));
  EXPECT_EQ(rr.fm->latched(), static_cast<std::uint32_t>(kFaultHardLimit));
  // The other side of the range.
  MonitorRig rl;
  const double min = rl.model->joint(4).pos_min_rad;
  rl.act[4].q_rad = min - 0.2;
  rl.in.recovery = joint_bit(4);
  rl.bound[4] = min - 0.2;
  EXPECT_FALSE(rl.eval(Mode::hold));
  rl.act[4].q_rad = min - 0.2 - 1.1 * m;
  EXPECT_TRUE(rl.eval(Mode::hold));
}

TEST(FaultMonitor, an_emcy_trips_only_with_torque_on_and_a_late_one_explains_the_fault) {
  MonitorRig r;
  DriveEvent e;
  e.kind = DriveEventKind::emcy;
  e.joint = 2;
  e.code = 0x2310;
  r.in.mode = Mode::disabled;
  r.fm->begin_cycle();
  r.fm->note_drive_event(e, false);
  EXPECT_FALSE(r.fm->evaluate(r.in));  // no torque: reported, not a fault
  r.in.mode = Mode::hold;
  r.fm->begin_cycle();
  r.fm->note_drive_event(e, true);
  EXPECT_TRUE(r.fm->evaluate(r.in));
  EXPECT_EQ(r.fm->blamed_joint(), 2);
  EXPECT_EQ(r.fm->fault_emcy().code, 0x2310);
  // A statusword fault without EMCY, then the EMCY a cycle later.
  MonitorRig s;
  EXPECT_FALSE(s.eval(Mode::hold));
  s.act[1].fault = true;
  EXPECT_TRUE(s.eval(Mode::hold));
  EXPECT_FALSE(s.fm->has_emcy());
  s.in.mode = Mode::fault;
  s.fm->begin_cycle();
  e.code = 0x3210;
  s.fm->note_drive_event(e, false);
  EXPECT_FALSE(s.fm->evaluate(s.in));
  EXPECT_EQ(s.fm->fault_emcy().code, 0x3210);
}

// A bus whose link is down: a present cause with its reason for every cycle it stays down
// (in fault too, so reset is refused); gone, reason and all, the first cycle it is up.
TEST(FaultMonitor, a_bus_link_down_is_present_with_its_reason_until_the_link_is_up) {
  MonitorRig r;
  EXPECT_FALSE(r.eval(Mode::hold));
  r.in.buses_down = 1u << 0;
  r.in.bus_down_reason = "bus_down: vcan0 is down";
  EXPECT_TRUE(r.eval(Mode::hold));
  EXPECT_EQ(r.fm->latched(), static_cast<std::uint32_t>(kFaultBusDown));
  for (int i = 0; i < 100; ++i) {  // fault, zero torque: still down, still present
    EXPECT_FALSE(r.eval(Mode::fault));
    ASSERT_EQ(r.fm->present(), static_cast<std::uint32_t>(kFaultBusDown)) << "cycle " << i;
    ASSERT_EQ(r.fm->present_reason(), "bus_down: vcan0 is down");
  }
  r.in.buses_down = 0;
  r.in.bus_down_reason = {};
  EXPECT_FALSE(r.eval(Mode::fault));
  EXPECT_EQ(r.fm->present(), 0u);
  EXPECT_TRUE(r.fm->present_reason().empty());
  EXPECT_EQ(r.fm->latched(), static_cast<std::uint32_t>(kFaultBusDown));
}

}  // namespace
}  // namespace ff::daemon
