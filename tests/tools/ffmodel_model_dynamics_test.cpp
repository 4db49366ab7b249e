// Process tests of `ffmodel model` and `ffmodel dynamics` on the shipped robots; the Panda
// gravity at the README's q0 cross-checks RNEA, DH and the shipped Panda file; a plausibility
// grid for the industrial robot's gravity torques (paper 000 Table V: J2 and J3 need tens of Nm).
#include "run_process.hpp"

#include "config/robot_loader.hpp"
#include "model/rnea.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <string>

namespace {

using ff::testing::run_process;
using Json = nlohmann::json;

const std::string kExe = FFMODEL_EXE;
const std::string kIndustrial = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";
const std::string kPanda = std::string(FF_SOURCE_DIR) + "/config/robots/franka-panda.yaml";

TEST(FfmodelModel, json_of_both_shipped_robots_parses_and_has_every_joint) {
  for (const auto& [cfg, n] : {std::pair{kIndustrial, 6}, std::pair{kPanda, 7}}) {
    const auto r = run_process(kExe + " model --config " + cfg + " --json");
    ASSERT_EQ(r.rc, 0) << r.err;
    const Json j = Json::parse(r.out);
    ASSERT_EQ(j["joints"].size(), static_cast<std::size_t>(n));
    for (const auto& jt : j["joints"]) {
      EXPECT_EQ(jt["parent_R_fixed"].size(), 3u);
      EXPECT_TRUE(jt["kt_joint_Nm_per_A"].is_number());
      EXPECT_TRUE(jt["inertia"]["mass_kg"].is_number());
      EXPECT_TRUE(jt["inertia_bare"]["mass_kg"].is_number());
      EXPECT_TRUE(jt["friction"]["effects"].is_array());
    }
  }
  const auto t = run_process(kExe + " model --config " + kIndustrial);
  EXPECT_EQ(t.rc, 0);
  EXPECT_NE(t.out.find("table in A over deg/s"), std::string::npos) << t.out;
}

TEST(FfmodelModel, config_error_is_file_line_col_exit_2) {
  const auto r = run_process(kExe + " model --config " + std::string(FF_SOURCE_DIR) +
                             "/tests/fixtures/config/negative_mass.yaml");
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("negative_mass.yaml:"), std::string::npos) << r.err;
  const auto colon = r.err.find("negative_mass.yaml:");
  ASSERT_NE(colon, std::string::npos);
  EXPECT_TRUE(std::isdigit(static_cast<unsigned char>(r.err[colon + 19]))) << r.err;
}

TEST(FfmodelDynamics, panda_gravity_at_readme_q0_matches_readme_row) {
  // README "Sanity checks" 1: model gravity g(q0) at the first CSV row.
  const std::string q0 = "-0.9584,0.5622,-1.4576,-2.2141,-2.5711,3.0661,-0.164597";
  const double readme[7] = {0.00, -14.51, -11.94, 12.96, -0.76, 0.25, -0.04};
  const auto r = run_process(kExe + " dynamics --config " + kPanda + " --q " + q0 + " --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  for (int i = 0; i < 7; ++i) {
    EXPECT_NEAR(j["gravity_Nm"][i].get<double>(), readme[i], 0.6) << "joint " << i + 1;
    // At rest the full inverse dynamics is the gravity torque.
    EXPECT_NEAR(j["tau_Nm"][i].get<double>(), j["gravity_Nm"][i].get<double>(), 1e-9);
  }
  EXPECT_TRUE(j["teach"]["tau_Nm"].is_array());
  EXPECT_TRUE(j["friction_A"][0].is_null());  // Panda friction is in Nm
}

TEST(FfmodelDynamics, industrial_friction_in_amperes_and_teach_breakdown) {
  const auto r = run_process(kExe + " dynamics --config " + kIndustrial +
                             " --q 0,30,-20,0,10,0 --dq 10,0,0,0,0,0 --deg --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  // Table IV J1 at 10 deg/s: fc + fv 10 + fb 100 + ft 1000 in A.
  const double i1 = 0.8210 + 1.966e-3 * 10 + 7.438e-6 * 100 - 1.824e-8 * 1000;
  EXPECT_NEAR(j["friction_A"][0].get<double>(), i1, 1e-9);
  EXPECT_NEAR(j["friction_Nm"][0].get<double>(), i1 * 76.0, 1e-7);
  const auto& t = j["teach"];
  for (const char* key : {"tau_Nm", "gravity_Nm", "friction_Nm", "dither_Nm", "limit_Nm", "damping_Nm", "flags"})
    EXPECT_EQ(t[key].size(), 6u) << key;
  // Unshaped first call: command = gravity + friction + dither + limit + damping (no saturation here).
  for (int i = 0; i < 6; ++i) {
    const double sum = t["gravity_Nm"][i].get<double>() + t["friction_Nm"][i].get<double>() +
                       t["dither_Nm"][i].get<double>() + t["limit_Nm"][i].get<double>() +
                       t["damping_Nm"][i].get<double>();
    EXPECT_NEAR(t["tau_Nm"][i].get<double>(), sum, 1e-9) << "joint " << i + 1;
  }
}

TEST(FfmodelDynamics, wrong_value_count_and_bad_numbers_exit_2) {
  auto r = run_process(kExe + " dynamics --config " + kIndustrial + " --q 0,0,0");
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("--q has 3 values, the robot has 6 joints"), std::string::npos) << r.err;
  r = run_process(kExe + " dynamics --config " + kIndustrial + " --q 0,0,0,0,0,0 --dq 1,2");
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("--dq has 2 values"), std::string::npos) << r.err;
  r = run_process(kExe + " dynamics --config " + kIndustrial + " --q 0,0,x,0,0,0");
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("value 3"), std::string::npos) << r.err;
  r = run_process(kExe + " dynamics --config " + kIndustrial);
  EXPECT_EQ(r.rc, 2);
  r = run_process(kExe + " dynamics --help");
  EXPECT_EQ(r.rc, 0);
  EXPECT_NE(r.out.find("usage: ffmodel dynamics"), std::string::npos);
  r = run_process(kExe + " nosuchcommand");
  EXPECT_EQ(r.rc, 2);
}

TEST(FfmodelDynamics, industrial_gravity_plausible_over_a_pose_grid) {
  // In-process over a grid inside the limits (the process output was cross-checked above):
  // paper 000 Table V's Coulomb torques J2 117 Nm, J3 41 Nm -- J2 and J3 need tens of Nm.
  const auto lr = ff::config::load_robot_file(kIndustrial);
  ASSERT_TRUE(lr.robot);
  std::string error;
  auto m = ff::model::Model::build(*lr.robot, &error);
  ASSERT_TRUE(m) << error;
  ff::model::Workspace ws(*m);
  double max2 = 0.0, max3 = 0.0;
  const int steps = 13;
  for (int a = 0; a < steps; ++a)
    for (int b = 0; b < steps; ++b)
      for (int c = 0; c < 5; ++c) {
        ff::model::VecJ q = ff::model::VecJ::Zero(6);
        auto lerp = [](double lo, double hi, int k, int n) { return lo + (hi - lo) * k / (n - 1); };
        q[1] = lerp(m->joint(1).pos_min_rad, m->joint(1).pos_max_rad, a, steps);
        q[2] = lerp(m->joint(2).pos_min_rad, m->joint(2).pos_max_rad, b, steps);
        q[4] = lerp(m->joint(4).pos_min_rad, m->joint(4).pos_max_rad, c, 5);
        ff::model::gravity_torque(*m, ws, q);
        max2 = std::max(max2, std::abs(ws.tau[1]));
        max3 = std::max(max3, std::abs(ws.tau[2]));
      }
  std::printf("industrial robot: max |G2| = %.1f Nm, max |G3| = %.1f Nm over %d poses\n", max2, max3,
              steps * steps * 5);
  EXPECT_GE(max2, 100.0);
  EXPECT_LE(max2, 500.0);
  EXPECT_GE(max3, 20.0);
  EXPECT_LE(max3, 200.0);
}

}  // namespace
