// ffmodel identify --rigid-body on the Franka Panda log (label realdata; shared/data/real/
// panda_gaz2019, path $FF_SHARED_DIR else the build's FF_SHARED_DIR; skipped, saying so, when
// absent). Fit on the first 70 % of the rows, scored on the last 30 % (compare's rmse, rest
// excluded). Targets of issue 9 item 3: every link physically consistent, no joint's
// validation rmse above the published model's on that segment, and the sum over the joints
// <= 0.85 x the published model's. The published model's figures on that segment are the
// command's rmse_before (0.545/1.195/0.603/0.664/0.155/0.155/0.069 Nm, checked here too).
#include "run_process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>

namespace {

using ff::testing::run_process;
using Json = nlohmann::json;
namespace fs = std::filesystem;

const std::string kExe = FFMODEL_EXE;
const std::string kPanda = std::string(FF_SOURCE_DIR) + "/config/robots/franka-panda.yaml";
const double kPublished[7] = {0.545, 1.195, 0.603, 0.664, 0.155, 0.155, 0.069};

std::string csv_path() {
  const char* env = std::getenv("FF_SHARED_DIR");
  const fs::path dir = env ? fs::path(env) : fs::path(FF_SHARED_DIR);
  return (dir / "data/real/panda_gaz2019/panda_exciting_traj_1.csv").string();
}

TEST(RigidBodyRealData, panda_time_split_meets_the_targets_and_is_consistent) {
  if (!fs::exists(csv_path())) GTEST_SKIP() << "real data absent: " << csv_path() << " (set FF_SHARED_DIR to the shared folder)";
  const fs::path tmp = fs::temp_directory_path() / ("ff_rigidbody_" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  const std::string out = (tmp / "panda-rb.yaml").string();
  const auto r = run_process(kExe + " identify --rigid-body --config " + kPanda + " --log " + csv_path() + " --holdout 0.3 --out " +
                             out + " --history " + (tmp / "hist").string() + " --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  ASSERT_EQ(j["joints"].size(), 7u);
  double sum_before = 0.0, sum_after = 0.0;
  for (int i = 0; i < 7; ++i) {
    const Json& jt = j["joints"][i];
    const double before = jt["rmse_before"].get<double>(), after = jt["rmse_after"].get<double>();
    std::printf("joint %d: validation rmse %.4f -> %.4f Nm (published %.3f)\n", i + 1, before, after, kPublished[i]);
    EXPECT_NEAR(before, kPublished[i], 0.0006) << "the published model's figure on the last 30 %, joint " << i + 1;
    EXPECT_LE(after, before) << "joint " << i + 1;
    sum_before += before;
    sum_after += after;
  }
  std::printf("sum %.4f -> %.4f (%.3f x)\n", sum_before, sum_after, sum_after / sum_before);
  EXPECT_LE(sum_after, 0.85 * sum_before);
  EXPECT_TRUE(j["physically_consistent"].get<bool>());
  for (const auto& l : j["links"]) {
    EXPECT_TRUE(l["check"]["ok"].get<bool>()) << "link " << l["link"] << ": " << l["check"]["why"];
    EXPECT_GT(l["fitted"]["mass_kg"].get<double>(), 0.0);
  }
  EXPECT_GT(j["rank"].get<int>(), 0);
  EXPECT_LT(j["rank"].get<int>(), j["parameters"].get<int>());
  EXPECT_FALSE(j["not_identifiable"].empty());
  // The written config keeps the comments and loads.
  const auto m = run_process(kExe + " model --config " + out + " --json");
  EXPECT_EQ(m.rc, 0) << m.err;
  std::ifstream in(out);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("# Franka Emika Panda (7 joints)"), std::string::npos);
  EXPECT_NE(text.find("c_z not identifiable"), std::string::npos);
  fs::remove_all(tmp);
}

}  // namespace
