// Process tests of ffmodel fit (tools/ffmodel/lab/fit.hpp): it finds a hidden effect and writes
// a spliced config that scores what it printed, adds nothing to a log at its noise floor, shows
// its revision table in report, and maps bad arguments to exit 2 (3: --out = --config) with a
// one-line error.
#include "lab_sim.hpp"
#include "run_process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>

namespace {

using ff::testing::run_process;
using Json = nlohmann::json;
namespace fs = std::filesystem;

const std::string kExe = FFMODEL_EXE;
const std::string kIndustrial = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";

fs::path tmp(const std::string& name) { return fs::temp_directory_path() / ("fflabfit_" + std::to_string(::getpid()) + "_" + name); }

// A log of the shipped robot (J1 and J4 move at constant-velocity steps), with a hidden Stribeck
// effect on J1 or none.
std::string sim_log(bool hidden, const std::string& name, double duration_s) {
  auto truth = ff::testing::build(ff::testing::industrial_description());
  const auto config = truth;
  if (hidden) {
    ff::model::EffectSpec spec{"stribeck", {{"delta_fs_Nm", 15.0}, {"vs_rad_s", 0.15}, {"exponent", 1.3}}};
    truth = ff::testing::with_effect(truth, 0, spec);
  }
  ff::testing::SimOptions o;
  o.duration_s = duration_s;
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
  const std::string p = tmp(name).string();
  ff::testing::write_log(lg, p);
  return p;
}

const std::string& hidden_log() {
  static const std::string p = sim_log(true, "hidden.csv", 16.0);
  return p;
}

std::size_t lines(const std::string& s) { return static_cast<std::size_t>(std::count(s.begin(), s.end(), '\n')); }

TEST(FfmodelFit, finds_the_hidden_effect_writes_and_reports_it) {
  const fs::path out = tmp("fitted.yaml"), hist = tmp("hist");
  const auto r = run_process(kExe + " fit --config " + kIndustrial + " --log " + hidden_log() + " --holdout 0.3 --out " +
                             out.string() + " --history " + hist.string() + " --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  for (const char* key : {"split", "rounds", "stop_reason", "kept", "revisions", "joints", "out", "revision_file"})
    EXPECT_TRUE(j.contains(key)) << key;
  // The Stribeck on J1 is kept; nothing is kept on J4 (at its noise floor).
  bool stribeck_j1 = false;
  for (const auto& rv : j["revisions"]) {
    for (const char* key : {"round", "effect", "joints", "params", "accepted", "reason", "per_joint"})
      EXPECT_TRUE(rv.contains(key)) << key;
    if (!rv["accepted"].get<bool>()) continue;
    if (rv["effect"] == "stribeck" && rv["joints"] == Json::array({1})) stribeck_j1 = true;
    for (const auto& jn : rv["changed_joints"]) EXPECT_NE(jn.get<int>(), 4) << rv.dump();
    // A kept change never raises the validation rmse of a joint it changes.
    for (const auto& pj : rv["per_joint"])
      EXPECT_LE(pj["val_after"].get<double>(), pj["val_before"].get<double>()) << rv.dump();
  }
  EXPECT_TRUE(stribeck_j1) << r.out;
  const auto& j1 = j["joints"][0];
  EXPECT_LT(j1["val_after"].get<double>(), 0.5 * j1["val_before"].get<double>());
  // The written file carries the effect, and compare on the whole log agrees it is better.
  const std::string text = ff::testing::read_text_file(out);
  EXPECT_NE(text.find("stribeck"), std::string::npos);
  const auto c0 = run_process(kExe + " compare --config " + kIndustrial + " --log " + hidden_log() + " --json");
  const auto c1 = run_process(kExe + " compare --config " + out.string() + " --log " + hidden_log() + " --json");
  ASSERT_EQ(c1.rc, 0) << c1.err;
  EXPECT_LT(Json::parse(c1.out)["joints"][0]["rmse"].get<double>(), 0.5 * Json::parse(c0.out)["joints"][0]["rmse"].get<double>());
  // The text form prints the revision table.
  const auto t = run_process(kExe + " fit --config " + kIndustrial + " --log " + hidden_log() + " --out " +
                             tmp("fitted2.yaml").string() + " --history " + hist.string());
  ASSERT_EQ(t.rc, 0) << t.err;
  EXPECT_NE(t.out.find("round  effect"), std::string::npos) << t.out;
  EXPECT_NE(t.out.find("stribeck"), std::string::npos) << t.out;
  // report shows the table from the history.
  const fs::path html = tmp("report.html");
  const auto rep = run_process(kExe + " report --config " + out.string() + " --log " + hidden_log() + " --out " + html.string() +
                               " --history " + hist.string());
  ASSERT_EQ(rep.rc, 0) << rep.err;
  const std::string h = ff::testing::read_text_file(html);
  EXPECT_NE(h.find("id=\"fit-revisions-1\""), std::string::npos);
  EXPECT_NE(h.find("stribeck"), std::string::npos);
  fs::remove_all(hist);
}

TEST(FfmodelFit, adds_nothing_at_the_noise_floor) {
  const std::string noise = sim_log(false, "noise.csv", 10.0);
  const fs::path out = tmp("noise.yaml");
  const auto r = run_process(kExe + " fit --config " + kIndustrial + " --log " + noise + " --out " + out.string() +
                             " --history " + tmp("hist_noise").string() + " --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  EXPECT_EQ(j["kept"], 0) << r.out;
  EXPECT_EQ(j["stop_reason"], "every moving joint is at its noise floor") << r.out;
  EXPECT_EQ(ff::testing::read_text_file(out), ff::testing::read_text_file(kIndustrial));
  fs::remove_all(tmp("hist_noise"));
}

TEST(FfmodelFit, bad_arguments_give_a_one_line_error) {
  const std::string base = kExe + " fit --config " + kIndustrial;
  const std::string out = " --out " + tmp("bad.yaml").string();
  struct Bad {
    std::string args;
    int rc;
    const char* says;
  } bad[] = {
      {out, 2, "--log"},                                                                  // missing option
      {" --log " + hidden_log(), 2, "--out"},
      {" --log " + hidden_log() + out + " --holdout 1.5", 2, "--holdout"},
      {" --log " + hidden_log() + out + " --holdout 0.3 --validate " + hidden_log(), 2, "--validate"},
      {" --log " + hidden_log() + out + " --max-rounds 0", 2, "max-rounds"},
      {" --log " + hidden_log() + out + " --rated-payload-kg -1", 2, "rated-payload-kg"},
      {" --log " + hidden_log() + out + " --frobnicate", 2, "frobnicate"},
      {" --log /nonexistent/x.csv" + out, 2, "x.csv"},
      {" --log " + hidden_log() + " --out " + kIndustrial, 3, "refusing"},
  };
  for (const auto& b : bad) {
    const auto r = run_process(base + b.args);
    EXPECT_EQ(r.rc, b.rc) << b.args << "\n" << r.err;
    EXPECT_EQ(lines(r.err), 1u) << b.args << "\n" << r.err;
    EXPECT_NE(r.err.find(b.says), std::string::npos) << b.args << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << b.args;
  }
  const auto h = run_process(kExe + " fit --help");
  EXPECT_EQ(h.rc, 0);
  EXPECT_NE(h.out.find("usage: ffmodel fit"), std::string::npos);
}

}  // namespace
