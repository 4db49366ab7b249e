// Process tests of ffmodel compare / diagnose / add: the JSON contract of docs/design.md, exit codes
// (2 invalid input with FILE:LINE:COL, 3 refused), splicing keeps the input's comments, and
// bad logs (missing columns, malformed rows, non-finite, time backwards, joint count).
#include "lab_sim.hpp"
#include "run_process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <regex>

namespace {

using ff::testing::run_process;
using Json = nlohmann::json;
namespace fs = std::filesystem;

const std::string kExe = FFMODEL_EXE;
const std::string kIndustrial = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";

fs::path tmp(const std::string& name) { return fs::temp_directory_path() / ("fflab_" + std::to_string(::getpid()) + "_" + name); }

// A 6 s log of the shipped robot with a hidden Stribeck effect on J1 (J1 and J4 move).
const std::string& sim_log() {
  static const std::string path = [] {
    auto truth = ff::testing::build(ff::testing::industrial_description());
    const auto config = truth;
    ff::model::EffectSpec spec{"stribeck", {{"delta_fs_Nm", 15.0}, {"vs_rad_s", 0.15}, {"exponent", 1.3}}};
    ff::model::Effect e;
    std::string err;
    ff::model::Effect::from_spec(spec, &e, &err);
    auto f = truth.friction(0);
    f.add_effect(e, &err);
    truth.set_friction(0, f);
    ff::testing::SimOptions o;
    o.duration_s = 8.0;
    o.current_noise_A = {0.03, 0.04, 0.03, 0.015, 0.015, 0.01};
    ff::model::ConstantVelocitySteps cv(-0.15, 0.15, {0.6, 0.3, 0.15, 0.08}, 4.0);
    const auto ref = [cv](double t, ff::model::VecJ& q, ff::model::VecJ& dq, ff::model::VecJ& ddq) {
      q = ff::model::VecJ::Zero(6);
      q << 0.0, 0.4, -0.5, 0.0, 0.6, 0.0;
      dq = ff::model::VecJ::Zero(6);
      ddq = ff::model::VecJ::Zero(6);
      for (int j : {0, 3}) {
        const auto s = cv.sample(std::fmod(t + j * 0.7, cv.duration_s()));
        q[j] += s.q;
        dq[j] = s.dq;
        ddq[j] = s.ddq;
      }
    };
    const auto lg = ff::testing::simulate(truth, config, ref, o);
    const std::string p = tmp("sim.csv").string();
    ff::testing::write_log(lg, p);
    return p;
  }();
  return path;
}

TEST(FfmodelCompare, json_contract_and_text) {
  const auto r = run_process(kExe + " compare --config " + kIndustrial + " --log " + sim_log() + " --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  EXPECT_EQ(j["effort_unit"], "A");
  ASSERT_EQ(j["joints"].size(), 6u);
  for (const auto& jt : j["joints"]) {
    for (const char* key : {"joint", "rmse", "nrmse", "r2", "max_abs", "noise", "whiteness", "bins", "worst",
                            "excluded_at_rest", "rmse_all"})
      EXPECT_TRUE(jt.contains(key)) << key;
    EXPECT_TRUE(jt["whiteness"].contains("white"));
    for (const char* b : {"velocity_rad_s", "position_rad", "acceleration_rad_s2", "time_s"}) EXPECT_TRUE(jt["bins"].contains(b)) << b;
  }
  // J1 has the hidden effect: well above its noise; J4 at its noise.
  EXPECT_GT(j["joints"][0]["rmse"].get<double>(), 2.0 * j["joints"][0]["noise"].get<double>());
  EXPECT_LT(j["joints"][3]["rmse"].get<double>(), 1.3 * j["joints"][3]["noise"].get<double>());
  // Joints that never moved have no scores (null), not a perfect 0.
  for (int k : {1, 2, 4, 5}) {
    EXPECT_EQ(j["joints"][k]["n"], 0) << k;
    EXPECT_TRUE(j["joints"][k]["rmse"].is_null()) << k;
    EXPECT_TRUE(j["joints"][k]["r2"].is_null()) << k;
  }
  const auto v = run_process(kExe + " compare --config " + kIndustrial + " --log " + sim_log() + " --validate " + sim_log() + " --json");
  ASSERT_EQ(v.rc, 0) << v.err;
  EXPECT_TRUE(Json::parse(v.out)["joints"][0].contains("validation"));
  const auto t = run_process(kExe + " compare --config " + kIndustrial + " --log " + sim_log());
  EXPECT_EQ(t.rc, 0);
  EXPECT_NE(t.out.find("rmse"), std::string::npos);
  EXPECT_NE(t.out.find("J2     -           (never moved"), std::string::npos) << t.out;
}

TEST(FfmodelDiagnose, finds_the_hidden_stribeck_and_says_why) {
  const auto r = run_process(kExe + " diagnose --config " + kIndustrial + " --log " + sim_log() + " --joints 1,4 --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  EXPECT_EQ(j["effort_unit"], "A");
  ASSERT_EQ(j["joints"].size(), 2u);
  const auto& j1 = j["joints"][0];
  EXPECT_EQ(j1["status"], "model_incomplete");
  EXPECT_EQ(j1["candidates"][0]["effect"], "stribeck");
  for (const char* key : {"effect", "explained", "rmse_after", "params", "why"}) EXPECT_TRUE(j1["candidates"][0].contains(key)) << key;
  EXPECT_NE(j1["candidates"][0]["why"].get<std::string>().find("Stribeck"), std::string::npos);
  EXPECT_TRUE(j1.contains("ambiguous"));
  EXPECT_EQ(j["joints"][1]["status"], "at_noise_floor");
}

TEST(FfmodelAdd, writes_a_spliced_config_and_refuses_to_overwrite) {
  const fs::path out = tmp("added.yaml");
  const auto r = run_process(kExe + " add --config " + kIndustrial + " --log " + sim_log() +
                             " --effect stribeck --joint 1 --out " + out.string() + " --history " + tmp("hist").string() + " --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  for (const char* key : {"joints", "effect", "params", "per_joint", "joint", "rmse_before", "rmse_after"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_EQ(j["effect"], "stribeck");
  EXPECT_LT(j["rmse_after"].get<double>(), 0.5 * j["rmse_before"].get<double>());
  const std::string in_text = ff::testing::read_text_file(kIndustrial);
  const std::string out_text = ff::testing::read_text_file(out);
  // Comments and layout kept: every comment line of the input is still there.
  std::istringstream lines(in_text);
  std::string line;
  int comments = 0;
  while (std::getline(lines, line))
    if (line.find('#') != std::string::npos && line.find_first_not_of(' ') == line.find('#')) {
      ++comments;
      EXPECT_NE(out_text.find(line), std::string::npos) << line;
    }
  EXPECT_GT(comments, 10);
  EXPECT_NE(out_text.find("effect: stribeck"), std::string::npos);
  // The written file loads and its model explains the log.
  const auto c = run_process(kExe + " compare --config " + out.string() + " --log " + sim_log() + " --joints 1 --json");
  ASSERT_EQ(c.rc, 0) << c.err;
  // Refusals: --out equal to --config (exit 3), unknown effect (2), arm effect on one joint (2).
  const fs::path copy = tmp("copy.yaml");
  fs::copy_file(kIndustrial, copy, fs::copy_options::overwrite_existing);
  auto x = run_process(kExe + " add --config " + copy.string() + " --log " + sim_log() + " --effect stribeck --joint 1 --out " + copy.string());
  EXPECT_EQ(x.rc, 3) << x.err;
  EXPECT_NE(x.err.find("--in-place"), std::string::npos);
  EXPECT_EQ(ff::testing::read_text_file(copy), in_text);
  x = run_process(kExe + " add --config " + copy.string() + " --log " + sim_log() + " --effect stribeck --joint 1 --out " +
                  copy.string() + " --in-place --history " + tmp("hist").string());
  EXPECT_EQ(x.rc, 0) << x.err;
  EXPECT_NE(ff::testing::read_text_file(copy), in_text);
  x = run_process(kExe + " add --config " + kIndustrial + " --log " + sim_log() + " --effect stribek --joint 1 --out " + out.string());
  EXPECT_EQ(x.rc, 2);
  EXPECT_NE(x.err.find("unknown effect 'stribek'"), std::string::npos) << x.err;
  x = run_process(kExe + " add --config " + kIndustrial + " --log " + sim_log() + " --effect payload --joint 1 --out " + out.string());
  EXPECT_EQ(x.rc, 2);
  fs::remove(out);
  fs::remove(copy);
}

// Bad logs: exit 2, FILE:LINE:COL.
struct BadLog {
  const char* name;
  std::string text;
  std::string expect;  // substring of stderr
};

std::string header6() {
  std::string h = "t_s";
  for (const auto& [pre, post] : {std::pair{"q", "_rad"}, std::pair{"dq", "_rad_s"}, std::pair{"i", "_A"}})
    for (int j = 1; j <= 6; ++j) h += std::string(",") + pre + std::to_string(j) + post;
  return h + "\n";
}
std::string row6(double t, const char* bad = nullptr, int bad_field = -1) {
  std::string r = std::to_string(t);
  for (int k = 0; k < 18; ++k) r += "," + (k == bad_field && bad ? std::string(bad) : std::string("0.1"));
  return r + "\n";
}

TEST(FfmodelBadLog, every_kind_of_bad_input_exits_2_with_a_position) {
  const std::vector<BadLog> cases = {
      {"missing_column", "t_s,q1_rad,dq1_rad_s\n0,0,0\n", ":1:1:"},
      {"malformed", header6() + row6(0.0) + row6(0.001, "abc", 4), ":3:"},
      {"non_finite", header6() + row6(0.0) + row6(0.001, "nan", 2), ":3:"},
      {"time_backwards", header6() + row6(0.002) + row6(0.001), ":3:1:"},
      {"joint_count", "t_s,q1_rad,dq1_rad_s,i1_A\n0,0,0,0\n0.001,0,0.1,0\n", "joint"},
      // Physical ranges (docs/lab-effects.md, "Bad numbers"): the row's line and the column.
      {"huge_q", header6() + row6(0.0) + row6(0.001, "1e300", 2), ":3: column q3_rad"},
      {"huge_dq", header6() + row6(0.0) + row6(0.001, "1e9", 7), ":3: column dq2_rad_s"},
      {"huge_current", header6() + row6(0.0) + row6(0.001, "-1e200", 12), ":3: column i1_A"},
  };
  for (const auto& c : cases) {
    const fs::path p = tmp(std::string(c.name) + ".csv");
    std::ofstream(p) << c.text;
    const auto r = run_process(kExe + " compare --config " + kIndustrial + " --log " + p.string());
    EXPECT_EQ(r.rc, 2) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(p.string()), std::string::npos) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.name << ": " << r.err;
    fs::remove(p);
  }
  // A temperature of 1e305 (one sample): exit 2 naming the line and column, for diagnose too.
  {
    std::string t = "t_s";
    for (const auto& [pre, post] : {std::pair{"q", "_rad"}, std::pair{"dq", "_rad_s"}, std::pair{"i", "_A"}, std::pair{"temp", "_C"}})
      for (int j = 1; j <= 6; ++j) t += std::string(",") + pre + std::to_string(j) + post;
    t += "\n";
    for (int k = 0; k < 5; ++k) {
      t += std::to_string(0.001 * k);
      for (int c = 0; c < 24; ++c) t += c == 20 && k == 3 ? ",1e305" : (c >= 18 ? ",40" : ",0.1");
      t += "\n";
    }
    const fs::path p = tmp("hot.csv");
    std::ofstream(p) << t;
    const auto r = run_process(kExe + " diagnose --config " + kIndustrial + " --log " + p.string());
    EXPECT_EQ(r.rc, 2) << r.err;
    EXPECT_NE(r.err.find(p.string() + ":5: column temp3_C = 1e+305"), std::string::npos) << r.err;
    fs::remove(p);
  }
  // Too few moving rows per held-out block: diagnose refuses to score (no "explained 1.000").
  {
    std::string t = header6();
    for (int k = 0; k < 400; ++k) {
      t += std::to_string(0.001 * k);
      for (int c = 0; c < 18; ++c) t += c == 6 ? ",0.5" : (c == 0 ? "," + std::to_string(0.0005 * k) : ",0.1");
      t += "\n";
    }
    const fs::path p = tmp("short.csv");
    std::ofstream(p) << t;
    const auto r = run_process(kExe + " diagnose --config " + kIndustrial + " --log " + p.string() + " --joints 1 --json");
    ASSERT_EQ(r.rc, 0) << r.err;
    const Json j = Json::parse(r.out);
    EXPECT_EQ(j["joints"][0]["status"], "not_scored") << r.out.substr(0, 400);
    for (const auto& c : j["joints"][0]["candidates"]) EXPECT_FALSE(c["claimed"].get<bool>());
    fs::remove(p);
  }
  // --skip-bad-rows: the malformed row is skipped and counted.
  std::string text = header6();
  for (int k = 0; k < 300; ++k) text += row6(0.001 * k, k == 100 ? "abc" : nullptr, 4);
  const fs::path p = tmp("skip.csv");
  std::ofstream(p) << text;
  const auto r = run_process(kExe + " compare --config " + kIndustrial + " --log " + p.string() + " --skip-bad-rows --json");
  EXPECT_EQ(r.rc, 0) << r.err;
  if (r.rc == 0) {
    EXPECT_EQ(Json::parse(r.out)["skipped_rows"].get<int>(), 1);
  }
  fs::remove(p);
}

}  // namespace
