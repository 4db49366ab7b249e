// daemon/contact_check.hpp on the industrial robot file: (CD1)-(CD3) per mode (playback and
// identify, teach with its guiding thresholds, none in hold), the auto joint threshold, a
// lower bound (the band counts against the estimate), and the persistence rule (a one-cycle
// glitch or a stale cycle is no contact).
#include "daemon/contact_check.hpp"

#include "config/robot_loader.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <optional>

namespace ff::daemon {
namespace {

struct Fixture {
  std::optional<model::Model> m;
  model::ExternalTorqueEstimate tau;
  model::WrenchEstimate w;
  Fixture() {
    const auto r = config::load_robot_file(std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml");
    if (!r.robot) throw std::runtime_error(config::format_errors(r.errors));
    std::string err;
    m = model::Model::build(*r.robot, &err);
    if (!m) throw std::runtime_error(err);
    tau.tau_ext_Nm = tau.band_Nm = model::VecJ::Zero(m->joints());
  }
  ContactReport judge(Mode mode) const { return judge_contact(*m, mode, tau, w); }
};

TEST(ContactCheck, the_auto_joint_threshold_is_ten_percent_of_the_peak_torque) {
  Fixture f;
  // J1: Kt 76 Nm/A x 9 A peak (paper 000 Table II).
  EXPECT_DOUBLE_EQ(joint_contact_threshold_Nm(*f.m, 0), 0.1 * 76.0 * 9.0);
}

TEST(ContactCheck, a_force_beyond_its_band_and_threshold_is_a_contact_in_playback_and_identify_only) {
  Fixture f;
  f.w.wrench << 0.0, 25.0, 0.0, 0.0, 0.0, 0.0;  // 25 N, no band: beyond 20 N
  for (Mode m : {Mode::playback, Mode::identify}) EXPECT_EQ(f.judge(m).kind, ContactKind::force) << mode_name(m);
  for (Mode m : {Mode::hold, Mode::disabled, Mode::fault, Mode::teach}) EXPECT_EQ(f.judge(m).kind, ContactKind::none) << mode_name(m);
  // The band counts against it: 25 N +- (4, 3, 0) N is at least 20 N: not beyond.
  f.w.band << 4.0, 3.0, 0.0, 0.0, 0.0, 0.0;
  EXPECT_EQ(f.judge(Mode::playback).kind, ContactKind::none);
  const ContactReport r = f.judge(Mode::playback);
  EXPECT_DOUBLE_EQ(r.force_N, 25.0);
  EXPECT_DOUBLE_EQ(r.force_band_N, 5.0);
  EXPECT_EQ(r.F_N[1], 25.0);
}

TEST(ContactCheck, teach_uses_the_guiding_thresholds) {
  Fixture f;
  f.w.wrench << 100.0, 0.0, 0.0, 0.0, 0.0, 0.0;  // a hand: beyond 20 N, below 500 N
  EXPECT_EQ(f.judge(Mode::playback).kind, ContactKind::force);
  EXPECT_EQ(f.judge(Mode::teach).kind, ContactKind::none);
  f.w.wrench[0] = 510.0;
  const ContactReport r = f.judge(Mode::teach);
  EXPECT_EQ(r.kind, ContactKind::force);
  EXPECT_EQ(r.threshold, 500.0);
  // Joints: 8 x the threshold while guiding.
  f.w.wrench.setZero();
  const double t = joint_contact_threshold_Nm(*f.m, 1);
  f.tau.tau_ext_Nm[1] = -2.0 * t;
  EXPECT_EQ(f.judge(Mode::playback).kind, ContactKind::joint);
  EXPECT_EQ(f.judge(Mode::teach).kind, ContactKind::none);
  f.tau.tau_ext_Nm[1] = -8.5 * t;
  const ContactReport j = f.judge(Mode::teach);
  EXPECT_EQ(j.kind, ContactKind::joint);
  EXPECT_EQ(j.joint, 1);
  EXPECT_DOUBLE_EQ(j.threshold, 8.0 * t);
  EXPECT_EQ(j.tau_ext_Nm, -8.5 * t);
}

TEST(ContactCheck, the_joint_with_the_largest_excess_is_named_and_a_nan_never_is) {
  Fixture f;
  f.tau.tau_ext_Nm[0] = joint_contact_threshold_Nm(*f.m, 0) + 10.0;   // 10 Nm beyond
  f.tau.tau_ext_Nm[3] = -joint_contact_threshold_Nm(*f.m, 3) - 20.0;  // 20 Nm beyond: named
  f.tau.tau_ext_Nm[5] = std::numeric_limits<double>::quiet_NaN();
  const ContactReport r = f.judge(Mode::playback);
  EXPECT_EQ(r.kind, ContactKind::joint);
  EXPECT_EQ(r.joint, 3);
  // Only NaN: no contact, no joint blamed for it.
  f.tau.tau_ext_Nm.setZero();
  f.tau.tau_ext_Nm[5] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(f.judge(Mode::playback).kind, ContactKind::none);
  f.w.wrench[0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(f.judge(Mode::playback).kind, ContactKind::none);
}

TEST(ContactCheck, the_force_limit_stops_playback_on_the_estimate_itself) {
  auto r = config::load_robot_file(std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml");
  ASSERT_TRUE(r.robot);
  r.robot->contact.force_threshold_N = 500.0;
  r.robot->contact.teach_force_threshold_N = 500.0;
  r.robot->contact.max_force_N = 40.0;
  std::string err;
  const auto m = model::Model::build(*r.robot, &err);
  ASSERT_TRUE(m) << err;
  model::ExternalTorqueEstimate tau;
  tau.tau_ext_Nm = tau.band_Nm = model::VecJ::Zero(m->joints());
  model::WrenchEstimate w;
  w.wrench << 0.0, 0.0, -45.0, 0.0, 0.0, 0.0;
  w.band << 0.0, 0.0, 30.0, 0.0, 0.0, 0.0;  // a large band does not hide it from the limit
  const ContactReport p = judge_contact(*m, Mode::playback, tau, w);
  EXPECT_EQ(p.kind, ContactKind::force_limit);
  EXPECT_EQ(p.threshold, 40.0);
  EXPECT_EQ(judge_contact(*m, Mode::identify, tau, w).kind, ContactKind::none);  // playback only
  EXPECT_EQ(judge_contact(*m, Mode::teach, tau, w).kind, ContactKind::none);
  w.wrench[2] = -35.0;
  EXPECT_EQ(judge_contact(*m, Mode::playback, tau, w).kind, ContactKind::none);
  // The limit judges the estimate (limit_wrench) when one is given, not the detection
  // residual, and the report then carries the estimate's force.
  model::WrenchEstimate estimate;
  estimate.wrench << 0.0, 0.0, -42.0, 0.0, 0.0, 0.0;
  const ContactReport q = judge_contact(*m, Mode::playback, tau, w, &estimate);
  EXPECT_EQ(q.kind, ContactKind::force_limit);
  EXPECT_DOUBLE_EQ(q.force_N, 42.0);
  EXPECT_DOUBLE_EQ(q.F_N[2], -42.0);
  w.wrench[2] = -45.0;
  estimate.wrench[2] = -35.0;
  EXPECT_EQ(judge_contact(*m, Mode::playback, tau, w, &estimate).kind, ContactKind::none);
}

TEST(ContactCheck, a_detection_needs_consecutive_fresh_cycles) {
  ContactReport hit, none;
  hit.kind = ContactKind::force;
  ContactConfirmation c;
  c.set_cycles(3);
  EXPECT_FALSE(c.update(hit, true));
  EXPECT_FALSE(c.update(none, true));  // a one-cycle glitch
  EXPECT_FALSE(c.update(hit, true));
  EXPECT_FALSE(c.update(hit, false));  // stale data does not count, and restarts the count
  EXPECT_FALSE(c.update(hit, true));
  EXPECT_FALSE(c.update(hit, true));
  EXPECT_TRUE(c.update(hit, true));
  c.set_cycles(0);  // at least one
  c.reset();
  EXPECT_TRUE(c.update(hit, true));
}

}  // namespace
}  // namespace ff::daemon
