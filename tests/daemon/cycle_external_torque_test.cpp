// The cycle publishes the momentum observer's external-torque estimate (model/
// external_torque.hpp) in telemetry and status: in hold on the demo plant it stays within its
// band with no push, and reads a push on the wrist joint within its band. The flange wrench
// (model/wrench.hpp) reads a push at the flange. Contact detection (daemon/contact_check.hpp):
// a push in playback or identify stops the motion in hold with a contact event carrying the
// estimate; a free playback completes; teach uses the higher guiding threshold; the force
// limit stops playback above contact.max_force_N. The sensing hold (docs/physics.md X8): a push
// on the held arm shows only when its joints are dithered; it waits for the gravity check,
// lets teach, playback and identify start, stays still after a contact stop, allocates nothing.
#include "alloc_counter.hpp"
#include "config/plant_loader.hpp"
#include "daemon/cycle.hpp"
#include "cycle_rig.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <vector>

namespace ff::daemon {
namespace {

using namespace std::chrono_literals;

struct Rig : testing::CycleRig {
  explicit Rig(const std::function<void(model::RobotDescription&)>& tweak = nullptr) {
    config::PlantDescription p = testing::load_plant("demo.yaml");
    if (tweak) tweak(p.model);  // the controller's robot file (its contact: settings)
    model::VecJ q = model::VecJ::Zero(static_cast<int>(p.model.joints.size()));
    q[1] = 0.3;
    q[4] = 0.5;
    start(p, q);
  }
  void after_cycle() override {
    TelemetrySample s;
    while (cycle->telemetry().pop(s)) last = s;
    Event e;
    while (cycle->events().pop(e)) events.push_back(e);
  }
  void run(int cycles) {
    for (int i = 0; i < cycles; ++i) step();
  }
  bool mode(Mode m) { return set_mode(m).ok; }
  const Event* find(EventKind k) const {
    for (const Event& e : events)
      if (e.kind == k) return &e;
    return nullptr;
  }
  std::vector<Event> events;
  TelemetrySample last{};
};

TEST(CycleExternalTorque, hold_reads_no_push_within_the_band_and_a_wrist_push_within_it) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(1500);
  const int n = rig.model->joints();
  // Noise allowance: the drives' current noise through the observer's 20 ms lag.
  constexpr double kNoise_Nm = 0.5;
  Status st = rig.status();
  for (int j = 0; j < n; ++j) {
    EXPECT_LE(std::abs(st.last.tau_ext_est_Nm[j]), st.last.tau_ext_band_Nm[j] + kNoise_Nm) << "joint " << j;
    EXPECT_EQ(rig.last.tau_ext_est_Nm[j], st.last.tau_ext_est_Nm[j]);  // telemetry carries it too
  }
  // A hand pressing on J6, ramped over 1 s (a step would throw the light wrist past its
  // speed limit against the hold's inertia-scaled stiffness), then held for 0.5 s.
  model::VecJ push = model::VecJ::Zero(n);
  for (int k = 1; k <= 1500; ++k) {
    push[5] = 3.0 * std::min(k / 1000.0, 1.0);  // 2x its Coulomb torque
    rig.plant->set_external_torque(push);
    rig.run(1);
  }
  st = rig.status();
  EXPECT_EQ(st.last.mode, Mode::hold);
  EXPECT_NEAR(st.last.tau_ext_est_Nm[5], 3.0, st.last.tau_ext_band_Nm[5] + kNoise_Nm);
  EXPECT_GT(st.last.tau_ext_est_Nm[5], 1.5);
}

// A smooth move of every joint (q0 + A_j (1 - cos(pi t / T)) / 2), then at rest at its end.
// Every joint moves: a joint at rest has its static friction in its band (docs/physics.md X6),
// tens of N at the flange on the heavy joints, which no contact below it can exceed.
class MoveTrajectory : public JointTrajectory {
 public:
  MoveTrajectory(const std::array<double, kJ>& q0, const std::array<double, kJ>& amplitude_rad, double duration_s)
      : q0_(q0), a_(amplitude_rad), T_(duration_s) {}
  double duration_s() const noexcept override { return T_; }
  void sample(double t_s, double* q, double* dq, double* ddq, int n) const noexcept override {
    const double t = std::clamp(t_s, 0.0, T_), w = M_PI / T_;
    const bool moving = t_s < T_;
    for (int j = 0; j < n; ++j) {
      q[j] = q0_[j] + a_[j] * (1.0 - std::cos(w * t)) / 2.0;
      dq[j] = moving ? a_[j] * w * std::sin(w * t) / 2.0 : 0.0;
      ddq[j] = moving ? a_[j] * w * w * std::cos(w * t) / 2.0 : 0.0;
    }
  }

 private:
  std::array<double, kJ> q0_, a_;
  double T_;
};

// Hold for 0.3 s (or hold_cycles), then play (or identify) a 2 s move of every joint (J1 0.4
// rad, ...).
void start_motion(Rig& rig, CommandKind kind, int hold_cycles = 300) {
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(hold_cycles);
  std::array<double, kJ> q0{};
  for (int j = 0; j < rig.model->joints(); ++j) q0[j] = rig.q(j);
  Command c;
  c.kind = kind;
  c.trajectory = new MoveTrajectory(q0, {0.4, 0.2, -0.3, 0.3, 0.2, 0.3}, 2.0);
  ASSERT_TRUE(rig.send(c).ok);
  ASSERT_EQ(rig.cycle->mode(), kind == CommandKind::play ? Mode::playback : Mode::identify);
}

model::Vec6 force(double fx, double fy, double fz) {
  model::Vec6 w = model::Vec6::Zero();
  w << fx, fy, fz, 0.0, 0.0, 0.0;
  return w;
}

// cos of the angle between the estimated and the applied force.
double alignment(const ContactReport& c, const model::Vec6& applied) {
  const Eigen::Vector3d est(c.F_N[0], c.F_N[1], c.F_N[2]);
  return est.dot(applied.head<3>()) / (est.norm() * applied.head<3>().norm());
}

// Also from a sensing hold (docs/physics.md X8): the motion starts from a dithering arm.
TEST(CycleContact, a_free_playback_and_identify_complete_without_a_detection) {
  for (const double dither_rad_s : {0.0, 0.05}) {
    for (CommandKind kind : {CommandKind::play, CommandKind::identify}) {
      SCOPED_TRACE(dither_rad_s);
      Rig rig([&](model::RobotDescription& d) { d.contact.hold_dither_speed_rad_s = dither_rad_s; });
      start_motion(rig, kind, dither_rad_s > 0 ? 1000 : 300);
      double max_force_N = 0.0;
      for (int k = 0; k < 2200; ++k) {
        rig.run(1);
        const Eigen::Vector3d F(rig.last.wrench_est[0], rig.last.wrench_est[1], rig.last.wrench_est[2]);
        max_force_N = std::max(max_force_N, F.norm());
      }
      EXPECT_EQ(rig.find(EventKind::contact), nullptr) << "max |F| " << max_force_N << " N";
      EXPECT_NE(rig.find(EventKind::trajectory_done), nullptr);
      EXPECT_EQ(rig.cycle->mode(), Mode::hold);
      EXPECT_EQ(rig.status().contact.kind, ContactKind::none);
      EXPECT_TRUE(std::isfinite(rig.last.wrench_condition));
    }
  }
}

TEST(CycleContact, a_push_in_playback_or_identify_stops_in_hold_with_the_estimated_force) {
  for (CommandKind kind : {CommandKind::play, CommandKind::identify}) {
    Rig rig;
    start_motion(rig, kind);
    rig.run(600);  // moving
    // A 60 N push at the flange, sideways and down (thesis 001 9.2 detects 20 N).
    const model::Vec6 push = force(0.0, 45.0, -40.0);
    rig.plant->set_external_wrench(push);
    int cycles = 0;
    while (rig.cycle->mode() != Mode::hold && cycles < 500) {
      rig.run(1);
      ++cycles;
    }
    ASSERT_EQ(rig.cycle->mode(), Mode::hold)
        << "no detection: F " << rig.last.wrench_est[0] << " " << rig.last.wrench_est[1] << " " << rig.last.wrench_est[2]
        << " band " << rig.last.wrench_band[0] << " " << rig.last.wrench_band[1] << " " << rig.last.wrench_band[2]
        << " cond " << rig.last.wrench_condition;
    const Event* e = rig.find(EventKind::contact);
    ASSERT_NE(e, nullptr);
    // Detection judges the observer's detection residual, which follows the step as
    // 1 - exp(-K_c t) (K_c = 150 1/s: 6.7 ms); (CD2) fires once it exceeds 20 N plus the band
    // of the moving arm (about 34 N here): 2.3 time constants and the 3 ms confirmation. The
    // issue's target: within 20 ms (it was 48 ms when detection judged the K = 50 estimate).
    std::printf("%s: 60 N step detected after %d ms (%s), |F| %.1f +- %.1f N\n", kind == CommandKind::play ? "playback" : "identify",
                cycles, std::string(contact_kind_name(e->contact.kind)).c_str(), e->contact.force_N, e->contact.force_band_N);
    EXPECT_LE(cycles, 20);
    EXPECT_NE(e->contact.kind, ContactKind::none);
    EXPECT_NE(e->reason.find("contact"), std::string_view::npos) << e->reason;
    EXPECT_GT(alignment(e->contact, push), 0.8) << e->contact.F_N[0] << " " << e->contact.F_N[1] << " " << e->contact.F_N[2];
    EXPECT_EQ(rig.find(EventKind::trajectory_done), nullptr);  // stopped, not finished
    const Status st = rig.status();
    EXPECT_EQ(st.contact.kind, e->contact.kind);  // latched in status
    EXPECT_EQ(st.contact.F_N, e->contact.F_N);
    // It stays in hold against the push: no motion resumes by itself.
    rig.run(500);
    EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  }
}

TEST(CycleContact, teach_takes_the_hand_below_the_guiding_threshold_and_stops_beyond_it) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(300);
  rig.keepalive();
  // The first teach request runs the gravity probe (daemon/gravity_check.hpp, GC2): again.
  bool teach = rig.mode(Mode::teach);
  for (int k = 0; k < 160 && !teach; ++k) {
    for (int i = 0; i < 50; ++i) {
      if (i % 20 == 0) rig.keepalive();
      rig.run(1);
    }
    teach = rig.mode(Mode::teach);
  }
  ASSERT_TRUE(teach);
  auto run_teach = [&](int cycles) {
    for (int k = 0; k < cycles && rig.cycle->mode() == Mode::teach; ++k) {
      if (k % 20 == 0) rig.keepalive();
      rig.run(1);
    }
  };
  // 40 N: a contact in playback (20 N), a guiding hand in teach (500 N).
  const model::Vec6 hand = force(0.0, 40.0, 0.0);
  rig.plant->set_external_wrench(hand);
  double max_est_N = 0.0;
  for (int k = 0; k < 300 && rig.cycle->mode() == Mode::teach; ++k) {
    run_teach(1);
    max_est_N = std::max(max_est_N, std::hypot(rig.last.wrench_est[0], rig.last.wrench_est[1], rig.last.wrench_est[2]));
  }
  EXPECT_EQ(rig.cycle->mode(), Mode::teach) << (rig.find(EventKind::contact) ? rig.find(EventKind::contact)->reason : "");
  EXPECT_GT(max_est_N, rig.model->contact().force_threshold_N);  // above the playback threshold
  EXPECT_EQ(rig.find(EventKind::contact), nullptr);
  // Far beyond the guiding threshold: a collision while guiding.
  const model::Vec6 hit = force(0.0, 1000.0, 0.0);
  rig.plant->set_external_wrench(hit);
  run_teach(200);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  const Event* e = rig.find(EventKind::contact);
  ASSERT_NE(e, nullptr);
  EXPECT_GT(alignment(e->contact, hit), 0.8);
  if (e->contact.kind == ContactKind::force) {
    EXPECT_EQ(e->contact.threshold, rig.model->contact().teach_force_threshold_N);
  }
}

TEST(CycleContact, force_limited_playback_stops_above_the_maximum_contact_force) {
  Rig rig([](model::RobotDescription& d) {
    d.contact.force_threshold_N = 500.0;  // detection out of the way: only the limit acts
    d.contact.teach_force_threshold_N = 500.0;
    for (auto& j : d.joints) j.compensation.contact_threshold_Nm = 4000.0;
    d.contact.max_force_N = 30.0;
  });
  start_motion(rig, CommandKind::play);
  rig.run(600);
  const model::Vec6 push = force(0.0, 0.0, -60.0);
  rig.plant->set_external_wrench(push);
  rig.run(300);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  const Event* e = rig.find(EventKind::contact);
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->contact.kind, ContactKind::force_limit);
  EXPECT_EQ(e->contact.threshold, 30.0);
  EXPECT_GT(e->contact.force_N, 30.0);
  EXPECT_NE(e->reason.find("force limit"), std::string_view::npos) << e->reason;
}

TEST(CycleContact, the_flange_wrench_reads_a_push_in_hold_with_its_band_and_condition) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(500);
  const model::Vec6 push = force(30.0, 0.0, -20.0);
  for (int k = 1; k <= 1000; ++k) {  // ramped, as a hand would
    rig.plant->set_external_wrench(push * std::min(k / 500.0, 1.0));
    rig.run(1);
  }
  const Status st = rig.status();
  EXPECT_EQ(st.last.mode, Mode::hold);
  EXPECT_TRUE(std::isfinite(st.last.wrench_condition));
  EXPECT_GT(st.last.wrench_condition, 1.0);
  for (int i = 0; i < 3; ++i) {
    EXPECT_GE(st.last.wrench_band[i], 0.0);
    // Within its band plus the observer's noise allowance, per axis.
    EXPECT_NEAR(st.last.wrench_est[i], push[i], st.last.wrench_band[i] + 5.0) << "axis " << i;
  }
  EXPECT_EQ(rig.last.wrench_est, st.last.wrench_est);  // telemetry carries it too
}

// The sensing hold (contact.hold_dither_speed_deg_s, docs/physics.md X8), on the demo plant.
struct SensingHold {
  double error = 0.0;           // |mean F_est - F| / |F| over the push's last 0.5 s
  double excursion_rad = 0.0;   // largest joint excursion from the hold pose before the push
  int moving_while_pending = 0;  // cycles a joint moved faster than 0.01 rad/s, check pending
  bool status_says_sensing = false;  // Status::sensing_hold at the end
};

// Hold (dither speed v, 0: still) for 1.5 s, then a push of 30 N out and 20 N down at the
// flange, ramped in over 0.5 s and held 1.5 s; the estimate averaged over the last 0.5 s
// (4 dither periods at 8 Hz).
SensingHold held_push(double dither_speed_rad_s) {
  Rig rig([&](model::RobotDescription& d) { d.contact.hold_dither_speed_rad_s = dither_speed_rad_s; });
  SensingHold out;
  rig.run(5);
  EXPECT_TRUE(rig.mode(Mode::hold));
  const int n = rig.model->joints();
  std::vector<double> q0(static_cast<size_t>(n));
  for (int j = 0; j < n; ++j) q0[static_cast<size_t>(j)] = rig.q(j);
  for (int k = 0; k < 1500; ++k) {
    rig.run(1);
    if (k < 200) continue;  // the enable's settling
    const bool pending = rig.status().gravity.verdict == GravityVerdict::pending;
    for (int j = 0; j < n; ++j) {
      out.excursion_rad = std::max(out.excursion_rad, std::abs(rig.q(j) - q0[static_cast<size_t>(j)]));
      if (pending && std::abs(rig.dq(j)) > 0.01) ++out.moving_while_pending;
    }
  }
  const model::Vec6 push = force(30.0, 0.0, -20.0);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int samples = 0;
  for (int k = 1; k <= 2000; ++k) {
    rig.plant->set_external_wrench(push * std::min(k / 500.0, 1.0));
    rig.run(1);
    if (k > 1500) {
      sum += Eigen::Vector3d(rig.last.wrench_est[0], rig.last.wrench_est[1], rig.last.wrench_est[2]);
      ++samples;
    }
  }
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  out.status_says_sensing = rig.status().sensing_hold;
  out.error = (sum / samples - push.head<3>()).norm() / push.head<3>().norm();
  return out;
}

// Still, the heavy joints' static friction takes the push and the estimate reads almost none
// of it; dithered (0.05 rad/s at 8 Hz: +-1 mrad), the joints slide and it reads the push. The
// dither waits for the gravity check's verdict on the still arm and stays within 2a.
TEST(CycleSensingHold, a_push_on_the_held_arm_shows_when_its_joints_are_dithered) {
  const SensingHold still = held_push(0.0), dithered = held_push(0.05);
  std::printf("held push |F_est - F| / |F|: still %.3f (excursion %.3f mrad), dithered %.3f (excursion %.3f mrad)\n",
              still.error, 1e3 * still.excursion_rad, dithered.error, 1e3 * dithered.excursion_rad);
  EXPECT_GT(still.error, 0.5);
  EXPECT_LT(dithered.error, 0.1);
  const double a = 0.05 / (2 * M_PI * 8.0);
  EXPECT_LT(still.excursion_rad, 0.1 * a);
  EXPECT_GT(dithered.excursion_rad, a);
  EXPECT_LT(dithered.excursion_rad, 2.5 * a);
  EXPECT_EQ(dithered.moving_while_pending, 0);
  EXPECT_FALSE(still.status_says_sensing);
  EXPECT_TRUE(dithered.status_says_sensing);
}

// From a sensing hold, teach is reached as from a still one: the gravity check weighed the
// still arm before the dither started, and its probe (GC2) runs in place of the dither.
TEST(CycleSensingHold, teach_starts_from_a_dithering_hold) {
  Rig rig([](model::RobotDescription& d) { d.contact.hold_dither_speed_rad_s = 0.05; });
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(1500);
  EXPECT_GT(std::abs(rig.dq(0)) + std::abs(rig.dq(1)) + std::abs(rig.dq(2)), 0.0);
  rig.keepalive();
  const CommandReply r = rig.teach_as_ffctl([&rig] {
    for (int i = 0; i < 50; ++i) {
      if (i % 20 == 0) rig.keepalive();  // the enabling device, at 50 Hz
      rig.step();
    }
  });
  EXPECT_TRUE(r.ok) << r.reason;
  EXPECT_EQ(rig.cycle->mode(), Mode::teach);
}

// A joint held within the dither's reach (2a) of a position limit holds still; the others
// dither.
TEST(CycleSensingHold, a_joint_next_to_its_limit_is_not_dithered) {
  Rig rig([](model::RobotDescription& d) { d.contact.hold_dither_speed_rad_s = 0.05; });
  const double a = 0.05 / (2 * M_PI * 8.0);
  model::VecJ q = rig.plant->state().q_rad;
  q[4] = rig.model->joint(4).pos_max_rad - 0.5 * a;  // J5 inside its range, within 2a of the limit
  rig.plant->reset(q);
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(1000);
  ASSERT_TRUE(rig.status().sensing_hold);
  double j5 = 0.0, j1 = 0.0;
  for (int k = 0; k < 500; ++k) {
    rig.run(1);
    j5 = std::max(j5, std::abs(rig.q(4) - q[4]));
    j1 = std::max(j1, std::abs(rig.q(0) - q[0]));
  }
  EXPECT_GT(j1, a);         // J1 dithers
  EXPECT_LT(j5, 0.2 * a);   // J5 holds
  EXPECT_LT(rig.q(4), rig.model->joint(4).pos_max_rad);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
}

// A reaction's hold stays still: after a contact stopped the playback, the sensing hold
// dithers only once the operator asks for hold again.
TEST(CycleSensingHold, a_contact_stop_stays_still_until_the_operator_asks_for_hold) {
  Rig rig([](model::RobotDescription& d) { d.contact.hold_dither_speed_rad_s = 0.05; });
  start_motion(rig, CommandKind::play, 1000);
  rig.run(600);
  rig.plant->set_external_wrench(force(0.0, 45.0, -40.0));
  for (int k = 0; k < 500 && rig.cycle->mode() != Mode::hold; ++k) rig.run(1);
  ASSERT_EQ(rig.cycle->mode(), Mode::hold);
  ASSERT_NE(rig.find(EventKind::contact), nullptr);
  rig.plant->set_external_wrench(model::Vec6::Zero());
  rig.run(1000);
  EXPECT_FALSE(rig.status().sensing_hold);
  double speed = 0.0;
  for (int k = 0; k < 200; ++k) {
    rig.run(1);
    for (int j = 0; j < rig.model->joints(); ++j) speed = std::max(speed, std::abs(rig.dq(j)));
  }
  EXPECT_LT(speed, 0.005);  // still
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(1000);
  EXPECT_TRUE(rig.status().sensing_hold);
}

// The sensing hold on the real-time path: no allocation while it dithers (after the check's
// verdict, with a push on the arm).
TEST(CycleSensingHold, allocates_nothing) {
  Rig rig([](model::RobotDescription& d) { d.contact.hold_dither_speed_rad_s = 0.05; });
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(600);
  ASSERT_NE(rig.status().gravity.verdict, GravityVerdict::pending);
  rig.plant->set_external_wrench(force(20.0, 0.0, -10.0));
  double moved = 0.0;
  std::size_t allocations = 0;
  {
    ff::testing::AllocationScope scope;
    for (int k = 0; k < 1000; ++k) {
      rig.step();
      moved = std::max(moved, std::abs(rig.dq(0)));
    }
    allocations = scope.count();
  }
  EXPECT_GT(moved, 0.01);  // it dithered
  EXPECT_EQ(allocations, 0u);
}

}  // namespace
}  // namespace ff::daemon
