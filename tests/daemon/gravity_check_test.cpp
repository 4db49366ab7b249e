// daemon/gravity_check.hpp: the decision (GC1) on its own (consistent, a Kt x 1.5 detected,
// a model 12 % wrong passes, a pose without gravity cannot tell), and in the cycle against
// the in-process demo plant whose truth keeps the shipped Kt and masses while the robot
// file the cycle runs is wrong: teach refused with the numbers, a gravity_check event, hold
// kept; with the right file teach is allowed once the check has its verdict. The unverified
// window (GC3): its formula against the RNEA, and an upright arm with a Kt x 1.5 on J2 that
// GC1 and GC2 cannot see: teach ends in hold where J2's gravity grows, and the next probe
// there refuses; with the right file the next probe lets teach go on over the whole range.
#include "daemon/gravity_check.hpp"

#include "config/plant_loader.hpp"
#include "daemon/cycle.hpp"
#include "cycle_rig.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <functional>
#include <memory>

namespace ff::daemon {
namespace {

using namespace std::chrono_literals;
constexpr double kDeg = 3.14159265358979323846 / 180.0;

// (GC1) on a joint whose gravity torque dominates its friction: fc 20 Nm, delta 0.15,
// floor 4.6 Nm, r 0.2, G 500 Nm.
constexpr double kFc = 20.0, kDelta = 0.15, kFloor = 4.6, kR = 0.2;

TEST(GravityCheck, a_torque_the_model_explains_is_consistent) {
  double band = 0.0;
  // At rest friction holds anything within +-(1 + delta) fc of G.
  EXPECT_EQ(judge_gravity_joint(500.0, 500.0, kFc, kDelta, kFloor, kR, &band), GravityVerdict::consistent);
  EXPECT_DOUBLE_EQ(band, kFc * (1 + kDelta) + kFloor + kR * 500.0);
  EXPECT_EQ(judge_gravity_joint(500.0 - kFc, 500.0, kFc, kDelta, kFloor, kR, &band), GravityVerdict::consistent);
  EXPECT_EQ(judge_gravity_joint(500.0 + kFc, 500.0, kFc, kDelta, kFloor, kR, &band), GravityVerdict::consistent);
}

TEST(GravityCheck, a_kt_one_and_a_half_times_too_large_is_detected) {
  // The file's Kt is 1.5 x the drive's: the drive delivers 1/1.5 of every command, the arm
  // sags until the hold law commands 1.5 x the torque that holds it, G - f with f the
  // friction (at most fc either way; after a sag it helps: f = +fc). The measured torque is
  // that command (the current through the same Kt).
  const double G = 500.0;
  for (const double f : {0.0, -kFc, +kFc}) {
    double band = 0.0;
    EXPECT_EQ(judge_gravity_joint(1.5 * (G + f), G, 1.5 * kFc, kDelta, kFloor, kR, &band), GravityVerdict::inconsistent)
        << "friction " << f << " band " << band;
  }
  // ... and one 1.5 x too small reads 2/3 of the torque.
  EXPECT_EQ(judge_gravity_joint(G / 1.5, G, kFc / 1.5, kDelta, kFloor, kR, nullptr), GravityVerdict::inconsistent);
}

TEST(GravityCheck, a_model_twelve_percent_wrong_still_passes) {
  const double G = 500.0;
  for (const double scale : {1.12, 1.0 / 1.12}) {  // Kt, mass or payload 12 % off either way
    for (const double f : {0.0, -kFc, +kFc}) {
      EXPECT_NE(judge_gravity_joint(scale * (G + f), G, kFc * scale, kDelta, kFloor, kR, nullptr), GravityVerdict::inconsistent)
          << scale << " " << f;
      EXPECT_NE(judge_gravity_joint(G + f, scale * G, kFc, kDelta, kFloor, kR, nullptr), GravityVerdict::inconsistent)
          << scale << " " << f;
    }
  }
}

TEST(GravityCheck, the_static_friction_of_the_paper_arms_j2_hides_a_kt_one_and_a_half_times_too_large) {
  // J2 of config/robots/industrial-6kg-1400mm.yaml: fc 0.873 A x 76 Nm/A = 66 Nm, G up to
  // about 300 Nm (measured in the cycle below). With Kt x 1.5 the arm sags only when G / 3
  // exceeds the static friction, and then to 1.5 (G - fc): inside (GC1) for every G the arm
  // reaches (a Kt x 1.5 needs G > 733 Nm). This is what the check cannot do: teach lets
  // such an arm fall (README "Reliability").
  const double fc = 66.0, floor = 0.005 * 1.5 * 76 * 12;
  for (const double G : {60.0, 200.0, 300.0, 700.0}) {
    const double f = G / 3 > fc ? fc : G / 3;  // the sag stops at the friction edge, or never starts
    EXPECT_NE(judge_gravity_joint(1.5 * (G - f), G, 1.5 * fc, kDelta, floor, kR, nullptr), GravityVerdict::inconsistent) << G;
  }
  EXPECT_EQ(judge_gravity_joint(1.5 * (800.0 - fc), 800.0, 1.5 * fc, kDelta, floor, kR, nullptr), GravityVerdict::inconsistent);
}

TEST(GravityCheck, a_pose_without_gravity_cannot_tell) {
  // G ~ 0: a Kt x 1.5 changes nothing measurable.
  EXPECT_EQ(judge_gravity_joint(1.5 * 2.0, 2.0, 1.5 * kFc, kDelta, kFloor, kR, nullptr), GravityVerdict::cannot_tell);
  EXPECT_EQ(judge_gravity_joint(0.0, 0.0, kFc, kDelta, kFloor, kR, nullptr), GravityVerdict::cannot_tell);
  // ... while a torque friction cannot explain is inconsistent whatever G is.
  EXPECT_EQ(judge_gravity_joint(200.0, 0.0, kFc, kDelta, kFloor, kR, nullptr), GravityVerdict::inconsistent);
  // NaN never passes.
  EXPECT_EQ(judge_gravity_joint(std::nan(""), 0.0, kFc, kDelta, kFloor, kR, nullptr), GravityVerdict::inconsistent);
}

// The cycle with a robot file that differs from the plant's truth by `edit`.
struct Rig : testing::CycleRig {
  int hold_cycles = 1000;
  int tick = 0;

  Rig(const model::VecJ& q0, const std::function<void(model::RobotDescription&)>& edit) {
    config::PlantDescription p = testing::load_plant("demo.yaml");
    if (edit) edit(p.model);  // the controller's robot file; the truth stays the plant's
    start(p, q0);
    io->command_through(&*model);  // the file's Kt scales the commands, as on ffsim
  }
  void before_cycle() override {
    if (tick++ % 20 == 0) keepalive();
  }
  void run(int cycles) {
    for (int i = 0; i < cycles; ++i) step();
  }
  CommandReply mode(Mode m) { return set_mode(m); }
  std::vector<Event> events() { return take_events(); }
  CommandReply teach_retrying(bool* probed = nullptr) {
    return teach_as_ffctl([this] { run(50); }, probed);
  }
  // hold, wait for the check's verdict (settle + window + the drives' enabling), ask for teach
  // (the probe, GC2, runs on that request).
  CommandReply hold_then_teach(GravityReport* seen = nullptr) {
    if (cycle->mode() != Mode::hold) {
      run(5);
      EXPECT_TRUE(mode(Mode::hold).ok);
    }
    run(hold_cycles);
    keepalive();
    Status st;
    EXPECT_TRUE(cycle->status().load(st));
    if (seen) *seen = st.gravity;
    CommandReply r = teach_retrying();
    EXPECT_TRUE(cycle->status().load(st));
    if (r.gravity.verdict == GravityVerdict::none) r.gravity = st.gravity;  // allowed: the verdict it was allowed on
    return r;
  }
};

model::VecJ pose(std::initializer_list<double> deg) {
  model::VecJ q = model::VecJ::Zero(6);
  int j = 0;
  for (double d : deg) q[j++] = d * kDeg;
  return q;
}

void print(const char* what, const CommandReply& r) {
  std::printf("  %-34s teach %s; verdict %s J%d measured %.1f Nm model %.1f Nm band +-%.1f Nm\n", what,
              r.ok ? "allowed" : "refused", std::string(gravity_verdict_name(r.gravity.verdict)).c_str(), r.gravity.joint + 1,
              r.gravity.tau_meas_Nm, r.gravity.tau_model_Nm, r.gravity.band_Nm);
}

const model::VecJ kCampaignPose = pose({0, 0, 0, 0, 0, 0});  // ffsim's default start pose
const model::VecJ kForward = pose({0, 60, 0, 0, 0, 0});       // J2 forward: G_J2 about 260 Nm
const model::VecJ kReach = pose({0, 90, -90, 0, 0, 0});       // the arm stretched out: G_J2 about 295 Nm

TEST(GravityCheckCycle, the_right_file_teaches_once_the_check_has_its_verdict) {
  Rig rig(kReach, nullptr);
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.keepalive();
  // Right after the enable: no verdict yet, teach refused with the retry reason.
  const CommandReply early = rig.mode(Mode::teach);
  EXPECT_FALSE(early.ok);
  EXPECT_EQ(early.reason, kGravitySettlingReason);
  rig.run(400);
  rig.keepalive();
  Status st;
  ASSERT_TRUE(rig.cycle->status().load(st));
  EXPECT_EQ(st.gravity.verdict, GravityVerdict::consistent);
  // The first teach request starts the probe (GC2): refused while the arm moves its 1 deg.
  const model::VecJ q_before = rig.plant->state().q_rad;
  const CommandReply first = rig.mode(Mode::teach);
  EXPECT_FALSE(first.ok);
  EXPECT_EQ(first.reason, kGravityProbingReason);
  double moved_rad = 0.0;
  for (int k = 0; k < 50; ++k) {  // 1 s, half of the probe
    rig.run(20);
    moved_rad = std::max(moved_rad, (rig.plant->state().q_rad - q_before).cwiseAbs().maxCoeff());
  }
  EXPECT_GT(moved_rad, 0.5 * kDeg);  // it did move ...
  EXPECT_LT(moved_rad, 1.5 * kDeg);  // ... by about its amplitude
  rig.keepalive();
  bool probed = false;
  const CommandReply r = rig.teach_retrying(&probed);
  EXPECT_TRUE(probed);
  EXPECT_TRUE(r.ok) << r.reason;
  EXPECT_EQ(rig.cycle->mode(), Mode::teach);
  ASSERT_TRUE(rig.cycle->status().load(st));
  EXPECT_EQ(st.gravity.verdict, GravityVerdict::consistent);
  // Back in hold the probe is not repeated: teach is allowed at once.
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(400);
  rig.keepalive();
  EXPECT_TRUE(rig.mode(Mode::teach).ok);
}

// What a hold cannot see (the static-friction test above) the probe (GC2) sees: a Kt x 1.5
// on J2 with J2 forward, and a link 3 1.5 x too heavy with the arm stretched out. Hold stays.
TEST(GravityCheckCycle, the_probe_finds_a_kt_of_j2_one_and_a_half_times_too_large_and_keeps_hold) {
  Rig rig(kForward, [](model::RobotDescription& d) { d.joints[1].kt_joint_Nm_per_A *= 1.5; });
  const CommandReply r = rig.hold_then_teach();
  print("probe: kt J2 x 1.5, J2 at 60 deg", r);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.reason, kGravityInconsistentReason);
  EXPECT_EQ(r.gravity.verdict, GravityVerdict::inconsistent);
  EXPECT_EQ(r.gravity.joint, 1);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  int gravity_events = 0;
  for (const Event& e : rig.events())
    if (e.kind == EventKind::gravity_check && e.gravity.verdict == GravityVerdict::inconsistent) ++gravity_events;
  EXPECT_EQ(gravity_events, 1);  // once per verdict
  // Retries within the enabling session are refused at once; released and taken again, the
  // next teach probes again (a hand may have pushed), and is refused again. Hold holds.
  rig.run(500);
  rig.keepalive();
  EXPECT_EQ(rig.mode(Mode::teach).reason, kGravityInconsistentReason);
  Command release;
  release.kind = CommandKind::release;
  release.client = 7;
  release.seq = ++rig.seq;
  rig.cycle->commands().push(release);
  rig.run(100);
  rig.keepalive();
  bool probed = false;
  EXPECT_EQ(rig.teach_retrying(&probed).reason, kGravityInconsistentReason);
  EXPECT_TRUE(probed);
  const double q2 = rig.plant->state().q_rad[1];
  rig.run(1500);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  EXPECT_NEAR(rig.plant->state().q_rad[1], q2, 0.5 * kDeg);
}

// The probe's band keeps r = 0.2 of G (a file 10-15 % wrong must teach): a link 3 alone 1.5 x
// too heavy moves G_J2 by about 18 % and passes (the figures below); every link 1.5 x does not.
TEST(GravityCheckCycle, the_probe_finds_every_link_mass_one_and_a_half_times_too_large) {
  Rig rig(kReach, [](model::RobotDescription& d) {
    for (auto& j : d.joints) j.mass_kg *= 1.5;
  });
  const CommandReply r = rig.hold_then_teach();
  print("probe: every mass x 1.5, stretched", r);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.reason, kGravityInconsistentReason);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
}

// A disable forgets the probe: the next enable probes again.
TEST(GravityCheckCycle, the_probe_runs_again_after_a_disable) {
  Rig rig(kForward, nullptr);
  ASSERT_TRUE(rig.hold_then_teach().ok);
  ASSERT_TRUE(rig.mode(Mode::disabled).ok);
  rig.run(50);
  ASSERT_TRUE(rig.mode(Mode::hold).ok);
  rig.run(rig.hold_cycles);
  rig.keepalive();
  EXPECT_EQ(rig.mode(Mode::teach).reason, kGravityProbingReason);
}

// A Kt x 1.5 on J2 hides in its static friction (above); x 3 at a pose with much gravity does not.
TEST(GravityCheckCycle, a_kt_of_j2_three_times_too_large_refuses_teach_and_keeps_hold) {
  Rig rig(kForward, [](model::RobotDescription& d) { d.joints[1].kt_joint_Nm_per_A *= 3; });
  const CommandReply r = rig.hold_then_teach();
  print("kt J2 x 3, J2 at 60 deg", r);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.reason, kGravityInconsistentReason);
  EXPECT_EQ(r.gravity.verdict, GravityVerdict::inconsistent);
  EXPECT_EQ(r.gravity.joint, 1);
  EXPECT_GT(std::abs(r.gravity.tau_meas_Nm - r.gravity.tau_model_Nm), r.gravity.band_Nm);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  int gravity_events = 0, refusals = 0;
  for (const Event& e : rig.events()) {
    if (e.kind == EventKind::gravity_check) {
      ++gravity_events;
      EXPECT_EQ(e.joint, 1);
      EXPECT_EQ(e.gravity.verdict, GravityVerdict::inconsistent);
    }
    if (e.kind == EventKind::refused && e.gravity.verdict == GravityVerdict::inconsistent) ++refusals;
  }
  EXPECT_EQ(gravity_events, 1);  // once per verdict, not once per window
  EXPECT_EQ(refusals, 1);
  // Hold stays and holds: the arm does not fall.
  const double q2 = rig.plant->state().q_rad[1];
  rig.run(2000);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
  EXPECT_NEAR(rig.plant->state().q_rad[1], q2, 0.5 * kDeg);
}

TEST(GravityCheckCycle, a_model_twelve_percent_wrong_still_teaches) {
  for (const double s : {1.12, 1.0 / 1.12}) {
    Rig kt(kForward, [s](model::RobotDescription& d) {
      for (auto& j : d.joints) j.kt_joint_Nm_per_A *= s;
    });
    const CommandReply a = kt.hold_then_teach();
    print(s > 1 ? "kt every joint x 1.12" : "kt every joint / 1.12", a);
    EXPECT_TRUE(a.ok) << a.reason;
    Rig mass(kForward, [s](model::RobotDescription& d) {
      for (auto& j : d.joints) j.mass_kg *= s;
    });
    const CommandReply b = mass.hold_then_teach();
    print(s > 1 ? "every mass x 1.12" : "every mass / 1.12", b);
    EXPECT_TRUE(b.ok) << b.reason;
  }
}

// What the check sees for the campaign's two plausible wrong files, and for other errors,
// at several poses: figures, not targets (the targets are the tests above). Per case: the
// verdict after 3 s of hold and the probe (GC2), when GC1's first came, and how far the arm
// sagged in hold before the probe.
void figure(const char* what, const model::VecJ& q0, const std::function<void(model::RobotDescription&)>& edit) {
  Rig rig(q0, edit);
  rig.run(5);
  rig.mode(Mode::hold);
  int first = -1;
  double sag = 0.0;
  int j_sag = 0;
  for (int k = 0; k < 3000; ++k) {
    rig.run(1);
    CommandReply drained;  // the keepalives' replies: the ring must not fill
    while (rig.cycle->replies().pop(drained)) {
    }
    Status st;
    rig.cycle->status().load(st);
    if (first < 0 && st.gravity.verdict != GravityVerdict::pending) first = k;
    for (int j = 0; j < 6; ++j)
      if (std::abs(rig.plant->state().q_rad[j] - q0[j]) > sag) sag = std::abs(rig.plant->state().q_rad[j] - q0[j]), j_sag = j;
  }
  const CommandReply r = rig.hold_then_teach();
  std::printf("  %-30s %-12s J%d measured %7.1f model %7.1f band +-%6.1f Nm; verdict after %d ms; sag J%d %.2f deg\n", what,
              std::string(gravity_verdict_name(r.gravity.verdict)).c_str(), r.gravity.joint + 1, r.gravity.tau_meas_Nm,
              r.gravity.tau_model_Nm, r.gravity.band_Nm, first, j_sag + 1, sag / kDeg);
}

TEST(GravityCheckCycle, figures_for_the_fault_campaign_files) {
  for (const auto& [name, q] : {std::pair{"pose all 0", kCampaignPose}, std::pair{"pose J2 60 deg", pose({0, 60, 0, 0, 0, 0})},
                                std::pair{"pose J2 90 J3 -90", pose({0, 90, -90, 0, 0, 0})}}) {
    std::printf("%s:\n", name);
    figure("right file", q, nullptr);
    for (double s : {1.5, 2.0, 3.0, 1 / 1.5})
      figure(("kt J2 x " + std::to_string(s)).c_str(), q, [s](model::RobotDescription& d) { d.joints[1].kt_joint_Nm_per_A *= s; });
    figure("kt J3 x 1.5", q, [](model::RobotDescription& d) { d.joints[2].kt_joint_Nm_per_A *= 1.5; });
    figure("mass link 3 x 1.5", q, [](model::RobotDescription& d) { d.joints[2].mass_kg *= 1.5; });
    figure("mass link 3 / 1.5", q, [](model::RobotDescription& d) { d.joints[2].mass_kg /= 1.5; });
    figure("every mass x 1.5", q, [](model::RobotDescription& d) {
      for (auto& j : d.joints) j.mass_kg *= 1.5;
    });
    figure("payload +4 kg (plant lacks it)", q, [](model::RobotDescription& d) { d.payload.mass_kg += 4.0; });
  }
}

TEST(GravityCheckCycle, an_upright_arm_cannot_tell_and_teaches_with_an_event) {
  // J2 and J3 such that the arm points up: the check cannot tell a Kt x 1.5 there.
  Rig rig(pose({0, 0, -90, 0, 0, 0}), [](model::RobotDescription& d) { d.joints[1].kt_joint_Nm_per_A *= 1.5; });
  const CommandReply r = rig.hold_then_teach();
  print("upright, kt J2 x 1.5", r);
  bool said = false;
  for (const Event& e : rig.events())
    if (e.kind == EventKind::gravity_check && e.gravity.verdict == GravityVerdict::cannot_tell) said = true;
  EXPECT_EQ(r.gravity.verdict, GravityVerdict::cannot_tell);
  EXPECT_TRUE(r.ok) << r.reason;
  EXPECT_TRUE(said);
}

// (GC3): turning one joint alone, its gravity torque is g0 cos D + g90 sin D, exactly; the
// window's edges are where |G| reaches the limit, and |G| stays below it in between.
TEST(GravityCheck, the_window_is_where_the_gravity_of_one_joint_turned_alone_stays_below_the_limit) {
  const auto r = config::load_plant_file(std::string(FF_SOURCE_DIR) + "/config/plants/demo.yaml");
  ASSERT_TRUE(r.plant) << config::format_errors(r.errors);
  std::string err;
  std::optional<model::Model> m, truth;
  ASSERT_TRUE(config::build_plant(*r.plant, m, truth, &err)) << err;
  model::Workspace ws(*m);
  const auto G = [&](const model::VecJ& q, int j) {
    model::gravity_torque(*m, ws, q);
    return ws.tau[j];
  };
  int windows = 0;
  for (const model::VecJ& q0 : {pose({0, 0, 0, 0, 0, 0}), pose({10, 35, -60, 20, 40, -30}), pose({-40, -20, 80, 0, -70, 10})}) {
    for (int j = 1; j < 6; ++j) {
      model::VecJ q = q0;
      const double g0 = G(q, j);
      q[j] += 90 * kDeg;
      const double g90 = G(q, j);
      double worst = 0.0;
      for (double d = -180; d <= 180; d += 7.5) {
        q = q0;
        q[j] += d * kDeg;
        worst = std::max(worst, std::abs(G(q, j) - (g0 * std::cos(d * kDeg) + g90 * std::sin(d * kDeg))));
      }
      EXPECT_LT(worst, 1e-9 * (1.0 + std::hypot(g0, g90))) << "joint " << j + 1;
      const double limit = std::abs(g0) + 0.5 * (std::hypot(g0, g90) - std::abs(g0));  // between |g0| and the amplitude
      double lo = 0.0, hi = 0.0;
      if (!gravity_window(q0[j], g0, g90, limit, &lo, &hi)) continue;
      ++windows;
      EXPECT_LT(lo, q0[j]);
      EXPECT_GT(hi, q0[j]);
      for (const double edge : {lo, hi}) {
        q = q0;
        q[j] = edge;
        EXPECT_NEAR(std::abs(G(q, j)), limit, 1e-6 * limit) << "joint " << j + 1;
      }
      for (int k = 1; k < 20; ++k) {
        q = q0;
        q[j] = lo + (hi - lo) * k / 20.0;
        EXPECT_LT(std::abs(G(q, j)), limit) << "joint " << j + 1;
      }
    }
  }
  EXPECT_GT(windows, 6);
  double lo = 0.0, hi = 0.0;
  EXPECT_FALSE(gravity_window(0.0, 10.0, 0.0, 20.0, &lo, &hi));  // |G| never reaches 20 Nm
  EXPECT_FALSE(gravity_window(0.0, 30.0, 0.0, 20.0, &lo, &hi));  // already beyond: no window
}

// The hole GC1 and GC2 leave: upright (ffsim's start pose) J2's gravity is within its band,
// so a Kt x 1.5 on J2 passes both, and in teach J2 falls (146 deg in the fault campaign,
// README). With GC3 teach goes on only while J2 stays where its gravity is too small to drop
// it; beyond, hold, and the next teach probes there and refuses with the numbers.
TEST(GravityCheckCycle, upright_a_kt_of_j2_one_and_a_half_too_large_ends_teach_in_hold_and_the_next_probe_refuses) {
  Rig rig(kCampaignPose, [](model::RobotDescription& d) { d.joints[1].kt_joint_Nm_per_A *= 1.5; });
  const CommandReply r = rig.hold_then_teach();
  print("upright, kt J2 x 1.5: first probe", r);
  ASSERT_TRUE(r.ok) << r.reason;
  (void)rig.events();
  double fell_deg = 0.0;
  const double q2_start = rig.plant->state().q_rad[1];
  for (int k = 0; k < 500 && rig.cycle->mode() == Mode::teach; ++k) rig.run(20);  // up to 10 s, nobody holds the arm
  ASSERT_EQ(rig.cycle->mode(), Mode::hold);
  bool window_event = false;
  for (const Event& e : rig.events())
    if (e.kind == EventKind::gravity_check && e.reason == kGravityWindowReason && e.joint == 1) window_event = true;
  EXPECT_TRUE(window_event);
  rig.run(1000);  // hold catches it
  fell_deg = std::abs(rig.plant->state().q_rad[1] - q2_start) / kDeg;
  std::printf("  upright, kt J2 x 1.5: teach ended in hold after J2 moved %.1f deg (without GC3: 146 deg)\n", fell_deg);
  EXPECT_GT(fell_deg, 1.0);
  EXPECT_LT(fell_deg, 30.0);
  rig.keepalive();
  bool probed = false;
  const CommandReply again = rig.teach_retrying(&probed);
  Status st;
  ASSERT_TRUE(rig.cycle->status().load(st));
  CommandReply shown = again;
  shown.gravity = st.gravity;
  print("upright, kt J2 x 1.5: probe where it stopped", shown);
  EXPECT_TRUE(probed);
  EXPECT_FALSE(again.ok);
  EXPECT_EQ(again.reason, kGravityInconsistentReason);
  EXPECT_EQ(st.gravity.joint, 1);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);
}

// The right file from the same pose: a push drives J2 out of its window (hold, event); the
// next teach probes there, can tell, and teach then follows the push without a window.
TEST(GravityCheckCycle, upright_the_right_file_leaves_its_window_once_then_teaches_the_whole_range) {
  Rig rig(kCampaignPose, nullptr);
  ASSERT_TRUE(rig.hold_then_teach().ok);
  (void)rig.events();
  const int n = rig.model->joints();
  model::VecJ push = model::VecJ::Zero(n);
  push[1] = 120.0;  // Nm on J2, beyond its static friction
  rig.plant->set_external_torque(push);
  for (int k = 0; k < 500 && rig.cycle->mode() == Mode::teach; ++k) rig.run(20);
  ASSERT_EQ(rig.cycle->mode(), Mode::hold);
  rig.plant->set_external_torque(model::VecJ::Zero(n));
  const double q2_hold = rig.plant->state().q_rad[1];
  bool window_event = false;
  for (const Event& e : rig.events())
    if (e.kind == EventKind::gravity_check && e.reason == kGravityWindowReason && e.joint == 1) window_event = true;
  EXPECT_TRUE(window_event);
  rig.run(1000);
  rig.keepalive();
  const CommandReply again = rig.teach_retrying();
  ASSERT_TRUE(again.ok) << again.reason;
  rig.plant->set_external_torque(push);
  rig.run(1500);
  rig.plant->set_external_torque(model::VecJ::Zero(n));
  std::printf("  upright, right file: J2 left its window at %.1f deg, then moved on to %.1f deg in teach\n", q2_hold / kDeg,
              rig.plant->state().q_rad[1] / kDeg);
  EXPECT_EQ(rig.cycle->mode(), Mode::teach);
  EXPECT_GT(std::abs(rig.plant->state().q_rad[1] - q2_hold), 5.0 * kDeg);
}

}  // namespace
}  // namespace ff::daemon
