// ffmodel identify --rigid-body and ffmodel fit on the Franka Panda log (label realdata;
// shared/data/real/panda_gaz2019, path $FF_SHARED_DIR else the build's FF_SHARED_DIR; skipped,
// saying so, when absent). Fit on the first 70 % of the rows, scored on the last 30 %
// (compare's rmse, rest excluded). Targets of issue 9 items 3 and 4: every link physically
// consistent, no joint's validation rmse above the published model's on that segment, the sum
// over the joints <= 0.85 x the published model's, and fit lowers the validation error on every
// joint each kept change touches (raising it on none). The published model's figures on that
// segment are the commands' "before" (0.545/1.195/0.603/0.664/0.155/0.155/0.069 Nm, checked).
// Reached (measured at commit time): identify --rigid-body with the defaults (scale form)
// 0.879 x; with --friction-form coulomb-viscous --inertia (a signed inertia term per joint
// fitted with the links, inside the bounds table) 0.849 x; fit with the defaults 0.863 x; fit
// --rigid-first (the rigid body tried before the vocabulary effects) 0.846 x. The 0.85 x tests
// use those options; the default-option tests assert the figures the defaults reach, so that a
// regression shows.
#include "run_process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <utility>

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

Json run_identify(const fs::path& tmp, const std::string& options = "") {
  fs::create_directories(tmp);
  const auto r = run_process(kExe + " identify --rigid-body --config " + kPanda + " --log " + csv_path() + " --holdout 0.3 --out " +
                             (tmp / "panda-rb.yaml").string() + " --history " + (tmp / "hist").string() + " --json " + options);
  EXPECT_EQ(r.rc, 0) << r.err;
  return r.rc == 0 ? Json::parse(r.out) : Json();
}

// Per joint: the published model's figure before (the split is the one the issue measured),
// no joint worse after; returns the sums before and after.
std::pair<double, double> score_against_published(const Json& j, const char* before_key, const char* after_key) {
  double sum_before = 0.0, sum_after = 0.0;
  for (int i = 0; i < 7; ++i) {
    const Json& jt = j["joints"][i];
    const double before = jt[before_key].get<double>(), after = jt[after_key].get<double>();
    std::printf("joint %d: validation rmse %.4f -> %.4f Nm (published %.3f)\n", i + 1, before, after, kPublished[i]);
    EXPECT_NEAR(before, kPublished[i], 0.0006) << "the published model's figure on the last 30 %, joint " << i + 1;
    EXPECT_LE(after, before) << "joint " << i + 1;
    sum_before += before;
    sum_after += after;
  }
  std::printf("sum %.4f -> %.4f (%.3f x)\n", sum_before, sum_after, sum_after / sum_before);
  return {sum_before, sum_after};
}

// The joint inertia terms with the links: every link consistent, every joint's effective inertia
// (the fitted links' smallest M_jj over the log + j) positive, as the bounds table requires.
TEST(RigidBodyRealData, panda_sum_within_0_85_of_the_published_model) {
  if (!fs::exists(csv_path())) GTEST_SKIP() << "real data absent: " << csv_path();
  const fs::path tmp = fs::temp_directory_path() / ("ff_rigidbody85_" + std::to_string(::getpid()));
  const Json j = run_identify(tmp, "--friction-form coulomb-viscous --inertia");
  ASSERT_FALSE(j.is_null());
  const auto [sum_before, sum_after] = score_against_published(j, "rmse_before", "rmse_after");
  EXPECT_LE(sum_after, 0.85 * sum_before);
  EXPECT_NEAR(j["rmse_sum_ratio"].get<double>(), sum_after / sum_before, 1e-9);
  EXPECT_TRUE(j["physically_consistent"].get<bool>());
  for (const auto& l : j["links"]) EXPECT_TRUE(l["check"]["ok"].get<bool>()) << "link " << l["link"] << ": " << l["check"]["why"];
  for (const auto& jt : j["joints"]) {
    EXPECT_GT(jt["friction"]["effective_inertia_min_kg_m2"].get<double>(), 0.0) << "joint " << jt["joint"];
    EXPECT_TRUE(jt["friction"].contains("inertia_j_kg_m2"));
  }
  // The written file scores what was printed (identify scores the re-loaded C2) and loads.
  const auto m = run_process(kExe + " model --config " + (tmp / "panda-rb.yaml").string() + " --json");
  EXPECT_EQ(m.rc, 0) << m.err;
  fs::remove_all(tmp);
}

TEST(RigidBodyRealData, panda_time_split_meets_the_targets_and_is_consistent) {
  if (!fs::exists(csv_path())) GTEST_SKIP() << "real data absent: " << csv_path() << " (set FF_SHARED_DIR to the shared folder)";
  const fs::path tmp = fs::temp_directory_path() / ("ff_rigidbody_" + std::to_string(::getpid()));
  const std::string out = (tmp / "panda-rb.yaml").string();
  const Json j = run_identify(tmp);
  ASSERT_FALSE(j.is_null());
  ASSERT_EQ(j["joints"].size(), 7u);
  const auto [sum_before, sum_after] = score_against_published(j, "rmse_before", "rmse_after");
  EXPECT_LE(sum_after, 0.885 * sum_before) << "reached 0.879 x at commit time with the defaults (0.85 x: the test above, with its options)";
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
  // A torque log's offsets are written as the torque sensor's bias.
  EXPECT_NE(text.find("effect: torque_offset"), std::string::npos);
  for (const auto& jt : j["joints"]) EXPECT_TRUE(jt["friction"].contains("offset_Nm"));
  fs::remove_all(tmp);
}

// ffmodel fit: the loop on the same split.
Json run_fit(const fs::path& tmp, const std::string& out, const std::string& options = "") {
  fs::create_directories(tmp);
  const auto r = run_process(kExe + " fit --config " + kPanda + " --log " + csv_path() + " --holdout 0.3 --out " + out +
                             " --history " + (tmp / "hist").string() + " --json " + options);
  EXPECT_EQ(r.rc, 0) << r.err;
  return r.rc == 0 ? Json::parse(r.out) : Json();
}

// Every kept change lowers the validation rmse of a joint it changes and raises none; a kept
// rigid body has every link consistent.
void expect_every_kept_change_lowers(const Json& j) {
  int kept = 0;
  for (const auto& r : j["revisions"]) {
    if (!r["accepted"].get<bool>()) continue;
    ++kept;
    bool falls = false;
    for (const auto& pj : r["per_joint"]) {
      if (!pj["val_before"].is_number()) continue;
      const double b = pj["val_before"].get<double>(), a = pj["val_after"].get<double>();
      EXPECT_LE(a, b * (1.0 + 1e-9)) << r["effect"] << " round " << r["round"] << " joint " << pj["joint"];
      falls |= a < b;
    }
    EXPECT_TRUE(falls) << r["effect"] << " round " << r["round"];
    if (r["effect"] == "rigid_body") {
      EXPECT_EQ(r["params"]["links_consistent"].get<double>(), 7.0);
    }
  }
  EXPECT_GT(kept, 0);
}

TEST(FitRealData, panda_fit_rigid_first_sum_within_0_85_of_the_published_model) {
  if (!fs::exists(csv_path())) GTEST_SKIP() << "real data absent: " << csv_path();
  const fs::path tmp = fs::temp_directory_path() / ("ff_fit85_" + std::to_string(::getpid()));
  const std::string out = (tmp / "panda-fit.yaml").string();
  const Json j = run_fit(tmp, out, "--rigid-first");
  ASSERT_FALSE(j.is_null());
  const auto [sum_before, sum_after] = score_against_published(j, "val_before", "val_after");
  EXPECT_LE(sum_after, 0.85 * sum_before);
  ASSERT_FALSE(j["revisions"].empty());
  EXPECT_EQ(j["revisions"][0]["effect"], "rigid_body") << "--rigid-first: the rigid body is tried first";
  expect_every_kept_change_lowers(j);
  const auto m = run_process(kExe + " model --config " + out + " --json");
  EXPECT_EQ(m.rc, 0) << m.err;
  fs::remove_all(tmp);
}

TEST(FitRealData, panda_time_split_lowers_every_changed_joint_and_stays_consistent) {
  if (!fs::exists(csv_path())) GTEST_SKIP() << "real data absent: " << csv_path() << " (set FF_SHARED_DIR to the shared folder)";
  const fs::path tmp = fs::temp_directory_path() / ("ff_fit_" + std::to_string(::getpid()));
  const std::string out = (tmp / "panda-fit.yaml").string();
  const Json j = run_fit(tmp, out);
  ASSERT_FALSE(j.is_null());
  ASSERT_EQ(j["joints"].size(), 7u);
  const auto [sum_before, sum_after] = score_against_published(j, "val_before", "val_after");
  EXPECT_LE(sum_after, 0.87 * sum_before) << "reached 0.863 x at commit time with the defaults (0.85 x: --rigid-first, the test above)";
  // No kept change breaks a bound (fit proposes only claimed, plausible candidates; add refuses
  // a fit outside the bounds: nothing to re-check beyond the written config loading).
  expect_every_kept_change_lowers(j);
  // The written config loads (the loader checks mass, inertia and the triangle inequalities;
  // fit itself re-scores it and exits 1 when it does not give what was printed).
  const auto m = run_process(kExe + " model --config " + out + " --json");
  EXPECT_EQ(m.rc, 0) << m.err;
  fs::remove_all(tmp);
}

}  // namespace
