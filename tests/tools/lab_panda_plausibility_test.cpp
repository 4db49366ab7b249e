// Plausibility on real data (label realdata): diagnose on the Franka Panda log of
// shared/data/real/panda_gaz2019 with the published model (config/robots/franka-panda.yaml)
// must claim nothing that breaks a physical bound. The bounds are checked here independently of
// the lab's table (lab/plausibility.cpp): payload mass in [0, 3 x 3 kg] (the Panda's rated
// payload) and COM within 0.5 m of the flange; an inertia change keeping M_jj + j > 0 at EVERY
// logged pose (mass matrix of the model); load_friction mu in [0, 0.5]; Stribeck extra <= 3 x the
// joint's Coulomb level; Kt ratio in [0.5, 2]. On commit 2c0de9b diagnose claimed a 1.7e12 kg
// payload on joint 7 and inertia changes of -0.05 to -0.20 kg m^2 on joints 1, 2, 4, 5, 6.
#include "config/robot_loader.hpp"
#include "model/rnea.hpp"
#include "tools/ffmodel/engine.hpp"
#include "tools/ffmodel/lab/candidates.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

namespace {

namespace fs = std::filesystem;
using namespace ff;

std::string csv_path() {
  const char* env = std::getenv("FF_SHARED_DIR");
  const fs::path dir = env ? fs::path(env) : fs::path(FF_SHARED_DIR);
  return (dir / "data/real/panda_gaz2019/panda_exciting_traj_1.csv").string();
}

double param(const ffmodel::CandidateFit& c, const char* k) {
  const auto it = c.params.find(k);
  return it == c.params.end() ? std::nan("") : it->second;
}

TEST(PandaPlausibility, no_claimed_candidate_breaks_a_physical_bound) {
  if (!fs::exists(csv_path())) GTEST_SKIP() << "real data absent: " << csv_path();
  const auto r = config::load_robot_file(std::string(FF_SOURCE_DIR) + "/config/robots/franka-panda.yaml");
  ASSERT_TRUE(r.robot) << config::format_errors(r.errors);
  std::string err;
  const auto m = model::Model::build(*r.robot, &err);
  ASSERT_TRUE(m) << err;
  const auto lg = ffmodel::lablib::read_log(csv_path(), *m, {}).value();
  const auto p = ffmodel::lablib::predict(*m, lg).value();
  std::vector<int> joints;
  for (int j = 0; j < m->joints(); ++j) joints.push_back(j);
  ffmodel::DiagnoseOptions o;
  o.rated_payload_kg = 3.0;  // Panda datasheet
  const auto d = ffmodel::lablib::diagnose_joints(*m, lg, p, joints, o).value();
  // The model's M_jj at every logged pose (min per joint).
  std::vector<double> mjj_min(static_cast<std::size_t>(m->joints()), 1e300);
  model::Workspace ws(*m);
  model::VecJ q(m->joints());
  for (std::size_t row = 0; row < lg.rows; ++row) {
    for (int j = 0; j < m->joints(); ++j) q[j] = lg.q_rad[static_cast<std::size_t>(j)][row];
    model::mass_matrix(*m, ws, q);
    for (int j = 0; j < m->joints(); ++j) mjj_min[static_cast<std::size_t>(j)] = std::min(mjj_min[static_cast<std::size_t>(j)], ws.M(j, j));
  }
  int claimed = 0, rejected = 0;
  for (const auto& jd : d.joints) {
    const int j = jd.joint0;
    const auto& f = m->friction(j);
    model::EffectInput in;
    in.temp_C = m->joint(j).fixed_temperature_C;
    in.dq_rad_s = 1.0;
    const double fc = ffmodel::lablib::detail::coulomb_level_Nm(f, in);
    std::string line;
    for (const auto& c : jd.candidates) {
      if (c.rejected) ++rejected;
      if (!c.claimed) continue;
      ++claimed;
      line += " " + c.effect;
      const std::string where = "joint " + std::to_string(j + 1) + " claims " + c.effect;
      if (c.effect == "payload") {
        EXPECT_GE(param(c, "mass_kg"), 0.0) << where;
        EXPECT_LE(param(c, "mass_kg"), 9.0) << where;
        EXPECT_LE(std::hypot(param(c, "cx_m"), param(c, "cy_m"), param(c, "cz_m")), 0.5) << where;
      }
      if (c.effect == "inertia") {
        EXPECT_GT(mjj_min[static_cast<std::size_t>(j)] + param(c, "j_kg_m2"), 0.0) << where;
      }
      if (c.effect == "load_friction") {
        EXPECT_GE(param(c, "mu"), 0.0) << where;
        EXPECT_LE(param(c, "mu"), 0.5) << where;
      }
      if (c.effect == "stribeck" && fc > 0) {
        EXPECT_LE(param(c, "delta_fs_Nm"), 3.0 * fc) << where;
      }
      if (c.effect == "torque_constant") {
        EXPECT_GE(param(c, "kt_ratio"), 0.5) << where;
        EXPECT_LE(param(c, "kt_ratio"), 2.0) << where;
      }
      for (const auto& [k, v] : c.params) EXPECT_TRUE(std::isfinite(v)) << where << " " << k;
    }
    std::printf("joint %d: claimed%s\n", j + 1, line.empty() ? " nothing" : line.c_str());
  }
  std::printf("claimed %d, rejected by a bound %d; payload: %s\n", claimed, rejected, d.payload.reason.c_str());
}

}  // namespace
