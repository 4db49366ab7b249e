// Kt calibration from static holds with a known payload (ffmodel identify --payload-log; thesis
// 001 eq. 6.4 without the F/T sensor), in-process on PlantSim data (kt_holds_sim.hpp): the truth's
// torque constants are off by -15 %..+15 % on several joints, static friction (Stribeck
// breakaway, Karnopp stiction) and current noise are present. Asserted: the identified Kt is
// within 4 reported standard errors of the truth on every observable joint, that standard error
// is not below what the current noise alone allows and small enough to tell the correction
// from the config (the test fails if friction at rest did not cancel); joints the payload does
// not load are reported not observable with the reason; fewer than 3 poses is an error.
#include "kt_holds_sim.hpp"

#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/kt_calibration.hpp"
#include "tools/ffmodel/lab/student_t.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace ff {
namespace {

using ffmodel::KtCalibration;
using ffmodel::KtOptions;
using ffmodel::KtPayload;

constexpr double kDeg = 3.14159265358979323846 / 180.0;
// J1 and J6 are off too: the payload (COM on the J6 axis) cannot show it, so they must be
// reported not observable rather than corrected.
const std::vector<double> kRatio = {1.15, 1.15, 0.85, 1.0, 1.12, 0.88};

// The arm's rated payload (paper 000 II: 6 kg), a 0.1 m radius cylinder 0.3 m long standing on the
// flange: COM on the J6 axis.
model::PayloadDescription payload_6kg() {
  model::PayloadDescription p;
  p.mass_kg = 6.0;
  p.com_m = Eigen::Vector3d(0.0, 0.0, 0.15);
  p.inertia_com_kg_m2 = Eigen::Vector3d(0.06, 0.06, 0.03).asDiagonal();
  return p;
}

// The simulated position control has no integral action: a stuck joint stays where static friction
// caught it (J6: 1.4 deg apart between the two approaches) and the payload deflects the wrist
// (J5: 0.7 deg). The poses are >= 10 deg apart, so 2 deg still separates them.
constexpr double kPoseTolDeg = 2.0;

lab::StaticHoldOptions hold_options(const model::Model& m) {
  lab::StaticHoldOptions o;
  o.speed_threshold_rad_s.assign(static_cast<std::size_t>(m.joints()), lab::kHoldSpeedRadS);
  o.max_drift_rad = ffmodel::kKtDefaultPoseTolDeg * kDeg;
  return o;
}

KtOptions kt_options(const model::Model& m) {
  KtOptions o;
  o.pose_tolerance_rad = kPoseTolDeg * kDeg;
  for (int j = 0; j < m.joints(); ++j) o.joints0.push_back(j);
  return o;
}

KtCalibration run(const testing::KtHoldData& d) {
  const auto ho = hold_options(d.config);
  KtPayload pl{d.payload.mass_kg, d.payload.com_m};
  return ffmodel::calibrate_kt(d.config, lab::find_static_holds(d.without, ho), lab::find_static_holds(d.with, ho), pl,
                               kt_options(d.config));
}

// Standard error of Kt that the current noise alone allows (each hold's mean has sigma/sqrt(N);
// y = mean over 2 directions of (with - without)): se(Kt) = Kt^2 sqrt(var_y / sum x^2).
double noise_only_se(const KtCalibration& c, const testing::KtHoldData& d, int j, double kt_true) {
  const auto ju = static_cast<std::size_t>(j);
  double sxx = 0.0, var_y = 0.0;
  int n = 0;
  for (const auto& p : c.poses)
    for (int id : c.joints[ju].poses)
      if (id == p.id) {
        sxx += p.x_Nm[ju] * p.x_Nm[ju];
        double v = 0.0;
        for (std::size_t k : p.with) v += d.noise_A[ju] * d.noise_A[ju] / static_cast<double>(c.with[k].end - c.with[k].begin);
        for (std::size_t k : p.without)
          v += d.noise_A[ju] * d.noise_A[ju] / static_cast<double>(c.without[k].end - c.without[k].begin);
        var_y += v / 4.0;  // two holds per log, averaged
        ++n;
      }
  return kt_true * kt_true * std::sqrt(var_y / n / sxx);
}

TEST(KtCalibration, identifies_kt_from_holds_with_stiction_and_noise) {
  testing::HoldProgram prog;
  prog.poses = testing::industrial_hold_poses();
  // FF_KT_SEEDS=N runs seeds 11..10+N (default 3; 40 were run while writing this test).
  const int seeds = std::getenv("FF_KT_SEEDS") ? std::atoi(std::getenv("FF_KT_SEEDS")) : 3;
  for (std::uint64_t seed = 11; seed < 11 + static_cast<std::uint64_t>(seeds); ++seed) {
    const auto d = testing::simulate_kt_holds(kRatio, payload_6kg(), prog, seed);
    const KtCalibration c = run(d);
    // Every pose, both approaches, both logs.
    ASSERT_EQ(c.poses.size(), prog.poses.size()) << "seed " << seed;
    EXPECT_EQ(c.without.size(), 2 * prog.poses.size());
    EXPECT_EQ(c.with.size(), 2 * prog.poses.size());
    EXPECT_TRUE(c.unpaired.empty());
    ASSERT_EQ(c.joints.size(), 6u);
    for (const auto& r : c.joints) {
      const int j = r.joint0;
      const double kt_cfg = d.config.friction(j).kt_effective_Nm_per_A();
      const double kt_true = kt_cfg * kRatio[static_cast<std::size_t>(j)];
      if (j == 0 || j == 5) {
        EXPECT_FALSE(r.observable) << "J" << j + 1;
        EXPECT_FALSE(r.written);
        EXPECT_NE(r.reason.find("no moment"), std::string::npos) << r.reason;
        std::printf("seed %llu J%d: not observable (%s)\n", static_cast<unsigned long long>(seed), j + 1, r.reason.c_str());
        continue;
      }
      ASSERT_TRUE(r.observable) << "J" << j + 1 << ": " << r.reason;
      const double se_noise = noise_only_se(c, d, j, kt_true);
      std::printf("seed %llu J%d: Kt config %.3f true %.3f identified %.3f +- %.3f (noise alone %.3f), error %+.2f se, poses %zu\n",
                  static_cast<unsigned long long>(seed), j + 1, kt_cfg, kt_true, r.kt_Nm_per_A, r.std_error_Nm_per_A,
                  se_noise, (r.kt_Nm_per_A - kt_true) / r.std_error_Nm_per_A, r.poses.size());
      EXPECT_GE(r.poses.size(), 3u);
      // Consistent with its own standard error at 99.9 % (Student t, poses - 1 degrees of freedom)
      // and useful as a calibration (largest error over 40 seeds: 2.3 %).
      const double t999 = lab::student_t_quantile(0.9995, r.dof);
      EXPECT_LE(std::abs(r.kt_Nm_per_A - kt_true), t999 * r.std_error_Nm_per_A) << "J" << j + 1;
      EXPECT_LE(std::abs(r.kt_Nm_per_A - kt_true), 0.03 * kt_true) << "J" << j + 1;
      EXPECT_NEAR(r.ci95_Nm_per_A, lab::student_t_quantile(0.975, r.dof) * r.std_error_Nm_per_A, 1e-12);
      EXPECT_GE(r.std_error_Nm_per_A, 0.5 * se_noise) << "J" << j + 1 << ": claims more precision than the noise allows";
      if (kRatio[static_cast<std::size_t>(j)] != 1.0) {
        // Precise enough to see the correction (smallest over 40 seeds: 6.9 se) and to be written.
        EXPECT_GE(std::abs(r.kt_Nm_per_A - kt_cfg), 5.0 * r.std_error_Nm_per_A) << "J" << j + 1;
        EXPECT_TRUE(r.written) << "J" << j + 1 << ": " << r.reason;
        EXPECT_NEAR(r.kt_drive_Nm_per_A, r.kt_Nm_per_A, 1e-12);  // no torque_constant effect in the config
      } else {
        // True Kt = config: kept, not churned (largest |error| over 40 seeds 1.8 se < t_0.975(4) = 2.8).
        EXPECT_FALSE(r.written) << "J" << j + 1;
        EXPECT_NE(r.reason.find("inside the 95 % interval"), std::string::npos) << r.reason;
      }
    }
  }
}

// The same data seen through listed windows gives the same result as automatic detection.
TEST(KtCalibration, listed_windows_match_automatic_detection) {
  testing::HoldProgram prog;
  prog.poses = testing::industrial_hold_poses();
  prog.poses.resize(4);
  const auto d = testing::simulate_kt_holds(kRatio, payload_6kg(), prog, 21);
  const KtCalibration a = run(d);
  const auto ho = hold_options(d.config);
  lab::StaticHoldScan w, wo;
  for (const auto& h : a.without) wo.holds.push_back(lab::static_hold_in_window(d.without, h.t_begin_s, h.t_end_s, ho));
  for (const auto& h : a.with) w.holds.push_back(lab::static_hold_in_window(d.with, h.t_begin_s, h.t_end_s, ho));
  const KtCalibration b = ffmodel::calibrate_kt(d.config, wo, w, {d.payload.mass_kg, d.payload.com_m}, kt_options(d.config));
  ASSERT_EQ(a.joints.size(), b.joints.size());
  for (std::size_t k = 0; k < a.joints.size(); ++k) {
    EXPECT_EQ(a.joints[k].observable, b.joints[k].observable);
    if (a.joints[k].observable) {
      EXPECT_NEAR(a.joints[k].kt_Nm_per_A, b.joints[k].kt_Nm_per_A, 1e-9);
    }
  }
  // A window over a move is refused with the joint and the time.
  const auto& h0 = a.without.front();
  try {
    lab::static_hold_in_window(d.without, h0.t_begin_s - 1.0, h0.t_end_s, ho);
    ADD_FAILURE() << "a window over a move was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("moves at t"), std::string::npos) << e.what();
  }
  EXPECT_THROW(lab::static_hold_in_window(d.without, 1e6, 1e6 + 1.0, ho), std::invalid_argument);
}

TEST(KtCalibration, fewer_than_three_poses_is_refused) {
  testing::HoldProgram prog;
  prog.poses = testing::industrial_hold_poses();
  prog.poses.resize(2);
  const auto d = testing::simulate_kt_holds(kRatio, payload_6kg(), prog, 31);
  try {
    run(d);
    ADD_FAILURE() << "2 poses accepted";
  } catch (const ffmodel::CliError& e) {
    EXPECT_EQ(e.code(), ffmodel::kExitInvalid);
    EXPECT_NE(std::string(e.what()).find(">= 3 poses"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("found 2"), std::string::npos) << e.what();
  }
}

// Synthetic holds (no simulation): pairing, approach matching and the observability rules.
lab::StaticHold hold(std::vector<double> q, std::vector<double> i, std::vector<int> approach) {
  lab::StaticHold h;
  h.q_rad = std::move(q);
  h.effort = std::move(i);
  h.effort_se.assign(h.q_rad.size(), 1e-3);
  h.drift_rad.assign(h.q_rad.size(), 0.0);
  h.approach = std::move(approach);
  h.begin = 0;
  h.end = 1000;
  return h;
}

TEST(KtCalibration, synthetic_pairing_and_observability) {
  const auto m = testing::build(testing::industrial_description());
  model::Workspace ws(m);
  const KtPayload pl{4.0, Eigen::Vector3d(0.05, 0.0, 0.12)};
  model::Model loaded = m;
  model::PayloadDescription pd;
  pd.mass_kg = pl.mass_kg;
  pd.com_m = pl.com_m;
  loaded.set_payload(pd);
  model::Workspace ws2(loaded);
  const double true_kt2 = 1.1 * m.friction(1).kt_effective_Nm_per_A();  // J2 only, others exact
  auto kt_true = [&](int j) { return j == 1 ? true_kt2 : m.friction(j).kt_effective_Nm_per_A(); };
  lab::StaticHoldScan wo, w;
  const auto poses = testing::industrial_hold_poses();
  for (std::size_t p = 0; p < 4; ++p) {
    const model::VecJ q = poses[p];
    model::gravity_torque(m, ws, q);
    model::gravity_torque(loaded, ws2, q);
    for (int side : {1, -1}) {
      std::vector<double> qq(q.data(), q.data() + 6), i0(6), i1(6);
      // Stuck friction +-0.3 A depending on the approach: the same in both logs, so it cancels.
      for (int j = 0; j < 6; ++j) {
        i0[static_cast<std::size_t>(j)] = ws.tau[j] / kt_true(j) + 0.3 * side;
        i1[static_cast<std::size_t>(j)] = ws2.tau[j] / kt_true(j) + 0.3 * side;
      }
      const std::vector<int> ap(6, side);
      wo.holds.push_back(hold(qq, i0, ap));
      w.holds.push_back(hold(qq, i1, ap));
    }
  }
  // A pose held without the payload only.
  w.holds.pop_back();
  w.holds.pop_back();
  KtOptions o;
  o.joints0 = {0, 1, 2};
  const KtCalibration c = ffmodel::calibrate_kt(m, wo, w, pl, o);
  ASSERT_EQ(c.poses.size(), 3u);
  ASSERT_EQ(c.unpaired.size(), 1u);
  EXPECT_NE(c.unpaired[0].find("only without the payload"), std::string::npos) << c.unpaired[0];
  ASSERT_EQ(c.joints.size(), 3u);
  EXPECT_FALSE(c.joints[0].observable);
  EXPECT_NE(c.joints[0].reason.find("no moment about J1"), std::string::npos) << c.joints[0].reason;
  ASSERT_TRUE(c.joints[1].observable) << c.joints[1].reason;
  EXPECT_NEAR(c.joints[1].kt_Nm_per_A, true_kt2, 1e-6 * true_kt2);
  EXPECT_EQ(c.poses[0].approach[1], "both");
  ASSERT_TRUE(c.joints[2].observable);
  // J3 approached the other way with the payload at poses 1 and 2: its static friction would not
  // cancel there, so only pose 3 is left for it.
  for (std::size_t k = 0; k < 4; ++k) {
    wo.holds[k].approach[2] = 1;
    w.holds[k].approach[2] = -1;
  }
  const KtCalibration c2 = ffmodel::calibrate_kt(m, wo, w, pl, o);
  EXPECT_FALSE(c2.joints[2].observable);
  EXPECT_NE(c2.joints[2].reason.find("differing approach directions"), std::string::npos) << c2.joints[2].reason;
  EXPECT_EQ(c2.poses[0].approach[2], "mismatch");
}

TEST(StudentT, quantiles_match_the_tables) {
  // Two-sided 95 % points of Student's t (any statistics table).
  EXPECT_NEAR(lab::student_t_quantile(0.975, 1), 12.706, 1e-3);
  EXPECT_NEAR(lab::student_t_quantile(0.975, 2), 4.303, 1e-3);
  EXPECT_NEAR(lab::student_t_quantile(0.975, 4), 2.776, 1e-3);
  EXPECT_NEAR(lab::student_t_quantile(0.975, 10), 2.228, 1e-3);
  EXPECT_NEAR(lab::student_t_quantile(0.9995, 5), 6.869, 1e-3);
  EXPECT_NEAR(lab::student_t_quantile(0.975, 1e7), 1.960, 1e-3);
  EXPECT_NEAR(lab::student_t_quantile(0.025, 4), -2.776, 1e-3);
  EXPECT_NEAR(lab::student_t_cdf(0.0, 3), 0.5, 1e-15);
  EXPECT_TRUE(std::isnan(lab::student_t_quantile(1.0, 3)));
}

}  // namespace
}  // namespace ff
