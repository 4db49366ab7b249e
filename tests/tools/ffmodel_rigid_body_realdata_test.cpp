// ffmodel identify --rigid-body and ffmodel fit on the Franka Panda log (label realdata;
// shared/data/real/panda_gaz2019, path $FF_SHARED_DIR else the build's FF_SHARED_DIR; skipped,
// saying so, when absent). Fit on the first 70 % of the rows, scored on the last 30 %
// (compare's rmse, rest excluded). Targets of issue 9 items 3 and 4: every link physically
// consistent, no joint's validation rmse above the published model's on that segment, the sum
// over the joints <= 0.85 x the published model's, and fit lowers the validation error on every
// joint each kept change touches (raising it on none), with the options a user gets by default.
// ddq is derived from the logged dq as every command derives it (docs/lab-effects.md
// "Acceleration from a log": zero-phase low-pass at 5 x the motion's bandwidth, then the
// +-15-sample difference); the published model's figures on that segment are the commands'
// "before": 0.378/0.771/0.333/0.493/0.153/0.144/0.069 Nm (0.545/1.195/0.603/0.664/0.155/0.155/
// 0.069 with the raw difference, --ddq-filter off, the figures issue 9 quoted).
// Reached (measured at commit time; since the convex physical fit, lab/convex_fit.hpp):
// identify --rigid-body defaults 0.759 x, --friction-form coulomb-viscous 0.745 x; fit defaults
// 0.842 x; fit --rigid-first 0.709 x. Each test asserts
// the 0.85 x target and a margin above the figure reached, so that a regression shows.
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
const double kPublished[7] = {0.3783, 0.7712, 0.3330, 0.4934, 0.1527, 0.1439, 0.0692};
// The same model on the same rows with ddq from the raw dq (--ddq-filter off).
const double kPublishedRawDdq[7] = {0.5452, 1.1947, 0.6031, 0.6641, 0.1552, 0.1546, 0.0693};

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
std::pair<double, double> score_against_published(const Json& j, const char* before_key, const char* after_key,
                                                  const double* published = kPublished) {
  double sum_before = 0.0, sum_after = 0.0;
  for (int i = 0; i < 7; ++i) {
    const Json& jt = j["joints"][i];
    const double before = jt[before_key].get<double>(), after = jt[after_key].get<double>();
    std::printf("joint %d: validation rmse %.4f -> %.4f Nm (published %.4f)\n", i + 1, before, after, published[i]);
    EXPECT_NEAR(before, published[i], 0.0006) << "the published model's figure on the last 30 %, joint " << i + 1;
    EXPECT_LE(after, before) << "joint " << i + 1;
    sum_before += before;
    sum_after += after;
  }
  std::printf("sum %.4f -> %.4f (%.3f x)\n", sum_before, sum_after, sum_after / sum_before);
  return {sum_before, sum_after};
}

// The negative joint inertia is the noisy acceleration (errors in variables,
// docs/lab-effects.md "Acceleration from a log"): with the inertia terms fitted beside the links,
// ddq from the raw dq gives a negative j on every joint (measured: J1-J4 -0.08/-0.27/-0.19/-0.12
// kg m^2); from the low-passed dq J1-J4 are 2-6x smaller (-0.05/-0.05/-0.06/-0.07) and the terms
// no longer pay: the sum is within 0.01 x of the fit without them. Every effective inertia
// (the fitted links' smallest M_jj + j) stays positive, as the bounds table requires.
TEST(RigidBodyRealData, panda_negative_inertia_comes_from_the_noisy_acceleration) {
  if (!fs::exists(csv_path())) GTEST_SKIP() << "real data absent: " << csv_path();
  const fs::path tmp = fs::temp_directory_path() / ("ff_rigidbody_eiv_" + std::to_string(::getpid()));
  const Json raw = run_identify(tmp, "--friction-form coulomb-viscous --inertia --ddq-filter off");
  const Json lp = run_identify(tmp / "lp", "--friction-form coulomb-viscous --inertia");
  const Json plain = run_identify(tmp / "plain", "--friction-form coulomb-viscous");
  ASSERT_FALSE(raw.is_null() || lp.is_null() || plain.is_null());
  score_against_published(raw, "rmse_before", "rmse_after", kPublishedRawDdq);
  score_against_published(lp, "rmse_before", "rmse_after");
  EXPECT_NE(raw["ddq_fit"].get<std::string>().find("central difference"), std::string::npos);
  EXPECT_EQ(raw["ddq_fit"].get<std::string>().find("low-passed"), std::string::npos);
  EXPECT_NE(lp["ddq_fit"].get<std::string>().find("low-passed zero-phase"), std::string::npos);
  double raw_j = 0.0, lp_j = 0.0;
  for (int i = 0; i < 7; ++i) {
    const double jr = raw["joints"][i]["friction"]["inertia_j_kg_m2"].get<double>();
    const double jl = lp["joints"][i]["friction"]["inertia_j_kg_m2"].get<double>();
    std::printf("joint %d: j %+.4f (raw difference) %+.4f (low-passed) kg m^2\n", i + 1, jr, jl);
    EXPECT_LT(jr, 0.0) << "joint " << i + 1;
    if (i < 4) {
      raw_j += jr;
      lp_j += jl;
    }
    for (const Json* j : {&raw, &lp})
      EXPECT_GT((*j)["joints"][i]["friction"]["effective_inertia_min_kg_m2"].get<double>(), 0.0) << "joint " << i + 1;
  }
  EXPECT_GT(std::abs(raw_j), 2.0 * std::abs(lp_j)) << "J1-J4: the low-passed acceleration removes most of it";
  // identify warns of each negative j of the raw difference with the bounds table's reason (the
  // noise's bias), and of none with the low-passed ddq (whose j are not judged by that row).
  ASSERT_TRUE(raw["warnings"].is_array());
  EXPECT_EQ(raw["warnings"].size(), 7u) << raw["warnings"].dump();
  for (const auto& w : raw["warnings"]) EXPECT_NE(w.get<std::string>().find("the noise's bias"), std::string::npos) << w;
  EXPECT_TRUE(lp["warnings"].empty()) << lp["warnings"].dump();
  EXPECT_LT(plain["rmse_sum_ratio"].get<double>() - lp["rmse_sum_ratio"].get<double>(), 0.01)
      << "with the low-passed ddq the inertia terms explain little";
  EXPECT_TRUE(lp["physically_consistent"].get<bool>());
  // diagnose with the raw difference claims no lower inertia: the bounds table rejects it as
  // the noise's bias (lab/plausibility.cpp), on every joint (J5/J6 break M_jj + j > 0 first).
  const auto d = run_process(kExe + " diagnose --config " + kPanda + " --log " + csv_path() + " --ddq-filter off --json");
  ASSERT_EQ(d.rc, 0) << d.err;
  int rejected_as_bias = 0;
  const Json dj = Json::parse(d.out);
  for (const auto& jt : dj["joints"])
    for (const auto& c : jt["candidates"]) {
      if (c["effect"] != "inertia") continue;
      EXPECT_FALSE(c["claimed"].get<bool>() && c["params"]["j_kg_m2"].get<double>() < 0.0) << "joint " << jt["joint"];
      rejected_as_bias += c["bound"].is_string() && c["bound"].get<std::string>().find("raw difference") != std::string::npos;
    }
  EXPECT_GE(rejected_as_bias, 4);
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
  EXPECT_LE(sum_after, 0.85 * sum_before) << "issue 9's target, with the defaults";
  EXPECT_LE(sum_after, 0.78 * sum_before) << "reached 0.759 x at commit time";
  EXPECT_EQ(j["joints"][0]["friction"].count("inertia_j_kg_m2"), 0u) << "the default fits no inertia term";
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
  EXPECT_LE(sum_after, 0.75 * sum_before) << "reached 0.709 x at commit time";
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
  EXPECT_LE(sum_after, 0.85 * sum_before) << "issue 9's target, with the defaults (reached 0.842 x at commit time)";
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
