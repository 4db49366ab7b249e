// The model lab on real data (label realdata): the Franka Panda identification trajectory of
// shared/data/real/panda_gaz2019 (path: $FF_SHARED_DIR, else the build's FF_SHARED_DIR).
//  - compare --diff-window 15 --ddq-filter off (ddq the raw difference, as the README's) with
//    the full published model reproduces the README's "tau - RNEA - tau_f" RMSE row within
//    10 % per joint. The README used every 10th sample of the whole log; we use every sample
//    (rmse_all: the same population, 10x the samples).
//  - with the friction removed from the config, diagnose points at friction on joints 4-7,
//    and after `add` of Coulomb friction the rmse on joints 4-7 is <= 1.1 x the README row.
#include "run_process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>

namespace {

using ff::testing::run_process;
using Json = nlohmann::json;
namespace fs = std::filesystem;

const std::string kExe = FFMODEL_EXE;
const std::string kPanda = std::string(FF_SOURCE_DIR) + "/config/robots/franka-panda.yaml";
const double kReadme[7] = {0.60, 1.06, 0.60, 0.63, 0.18, 0.16, 0.08};  // tau - RNEA - tau_f

std::string csv_path() {
  const char* env = std::getenv("FF_SHARED_DIR");
  const fs::path dir = env ? fs::path(env) : fs::path(FF_SHARED_DIR);
  return (dir / "data/real/panda_gaz2019/panda_exciting_traj_1.csv").string();
}

#define SKIP_WITHOUT_DATA()                                                                     \
  if (!fs::exists(csv_path()))                                                                   \
  GTEST_SKIP() << "real data absent: " << csv_path() << " (set FF_SHARED_DIR to the shared folder)"

// The shipped Panda file with every friction effect removed (a temp copy).
std::string panda_without_friction() {
  std::ifstream in(kPanda);
  std::string line, out;
  const std::regex effects_key(R"(^\s+effects:)"), coulomb_item(R"(^\s+- \{effect: coulomb)");
  while (std::getline(in, line))
    if (!std::regex_search(line, effects_key) && !std::regex_search(line, coulomb_item)) out += line + "\n";
  const fs::path p = fs::temp_directory_path() / ("ff_panda_nofriction_" + std::to_string(::getpid()) + ".yaml");
  std::ofstream(p) << out;
  return p.string();
}

TEST(PandaRealData, compare_reproduces_readme_rmse_row) {
  SKIP_WITHOUT_DATA();
  const auto r = run_process(kExe + " compare --config " + kPanda + " --log " + csv_path() + " --diff-window 15 --ddq-filter off --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  EXPECT_EQ(j["effort_unit"], "Nm");
  ASSERT_EQ(j["joints"].size(), 7u);
  for (int i = 0; i < 7; ++i) {
    const double rmse = j["joints"][i]["rmse_all"].get<double>();
    std::printf("joint %d: rmse_all %.4f Nm (rest-excluded rmse %.4f), README %.2f\n", i + 1, rmse,
                j["joints"][i]["rmse"].get<double>(), kReadme[i]);
    EXPECT_NEAR(rmse, kReadme[i], 0.10 * kReadme[i]) << "joint " << i + 1;
    for (const char* key : {"rmse", "nrmse", "r2", "max_abs", "noise", "whiteness", "bins", "worst"})
      EXPECT_TRUE(j["joints"][i].contains(key)) << key;
  }
}

TEST(PandaRealData, friction_removed_diagnose_points_at_friction_and_add_recovers_it) {
  SKIP_WITHOUT_DATA();
  const std::string cfg = panda_without_friction();
  const auto d = run_process(kExe + " diagnose --config " + cfg + " --log " + csv_path() + " --joints 4,5,6,7 --json");
  ASSERT_EQ(d.rc, 0) << d.err;
  const Json dj = Json::parse(d.out);
  const std::set<std::string> friction_like = {"coulomb", "viscous", "velocity_poly", "stribeck", "hysteresis"};
  for (const auto& jt : dj["joints"]) {
    const int joint = jt["joint"].get<int>();
    EXPECT_EQ(jt["status"], "model_incomplete") << joint;
    ASSERT_FALSE(jt["candidates"].empty());
    const std::string top = jt["candidates"][0]["effect"];
    std::printf("joint %d: top %s (explained %.3f)\n", joint, top.c_str(), jt["candidates"][0]["explained"].get<double>());
    EXPECT_TRUE(friction_like.count(top)) << "joint " << joint << " top " << top;
    EXPECT_TRUE(jt["candidates"][0]["claimed"].get<bool>());
    // Coulomb friction is claimed; when Dahl hysteresis (whose steady state is Coulomb) ranks
    // above it, the pair is reported as ambiguous.
    bool coulomb_claimed = false;
    for (const auto& c : jt["candidates"])
      if (c["effect"] == "coulomb") coulomb_claimed = c["claimed"].get<bool>();
    EXPECT_TRUE(coulomb_claimed) << joint;
    if (top == "hysteresis") {
      bool flagged = false;
      for (const auto& a : jt["ambiguous"]) {
        const auto& e = a["effects"];
        flagged |= std::find(e.begin(), e.end(), "hysteresis") != e.end() && std::find(e.begin(), e.end(), "coulomb") != e.end();
      }
      EXPECT_TRUE(flagged) << "joint " << joint << ": hysteresis above coulomb without an ambiguity";
    }
  }
  const fs::path out = fs::temp_directory_path() / ("ff_panda_coulomb_" + std::to_string(::getpid()) + ".yaml");
  const auto a = run_process(kExe + " add --config " + cfg + " --log " + csv_path() + " --effect coulomb --joints 4,5,6,7 --out " +
                             out.string() + " --history " + (fs::temp_directory_path() / "ff_panda_hist").string() + " --json");
  ASSERT_EQ(a.rc, 0) << a.err;
  const Json aj = Json::parse(a.out);
  ASSERT_EQ(aj["per_joint"].size(), 4u);
  for (const auto& pj : aj["per_joint"]) {
    const int joint = pj["joint"].get<int>();
    const double after = pj["rmse_after"].get<double>();
    std::printf("joint %d: rmse %.4f -> %.4f Nm (1.1 x README %.3f)\n", joint, pj["rmse_before"].get<double>(), after,
                1.1 * kReadme[joint - 1]);
    EXPECT_LE(after, 1.1 * kReadme[joint - 1]) << joint;
  }
  // The written config loads and compare agrees with add's figure.
  const auto c = run_process(kExe + " compare --config " + out.string() + " --log " + csv_path() + " --joints 4,5,6,7 --json");
  ASSERT_EQ(c.rc, 0) << c.err;
  const Json cj = Json::parse(c.out);
  for (std::size_t k = 0; k < 4; ++k)
    EXPECT_NEAR(cj["joints"][k]["rmse"].get<double>(), aj["per_joint"][k]["rmse_after"].get<double>(), 1e-6);
  fs::remove(cfg);
  fs::remove(out);
}

}  // namespace
