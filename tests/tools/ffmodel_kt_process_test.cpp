// Process tests of ffmodel identify's Kt calibration (--payload-log ...): the JSON and text
// report, the written config (only the calibrated drive.kt_joint_Nm_per_A values change, every
// comment is kept), listed hold windows, and invalid input (exit 2 with the reason). The logs are
// PlantSim hold programs (kt_holds_sim.hpp) with the truth's Kt off by -15 %..+15 %.
#include "kt_holds_sim.hpp"
#include "run_process.hpp"
#include "tools/ffmodel/lab/student_t.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>

namespace {

using ff::testing::read_text_file;
using ff::testing::run_process;
using Json = nlohmann::json;
namespace fs = std::filesystem;

const std::string kExe = FFMODEL_EXE;
const std::string kIndustrial = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";
const std::vector<double> kRatio = {1.15, 1.15, 0.85, 1.0, 1.12, 0.88};

fs::path tmp(const std::string& name) { return fs::temp_directory_path() / ("ffkt_" + std::to_string(::getpid()) + "_" + name); }

struct Logs {
  std::string without, with;
  std::vector<double> kt_true;
};

// 5 poses, 6 kg with its COM 0.15 m out on the J6 axis.
const Logs& logs() {
  static const Logs l = [] {
    ff::testing::HoldProgram prog;
    prog.poses = ff::testing::industrial_hold_poses();
    prog.poses.resize(5);
    ff::model::PayloadDescription p;
    p.mass_kg = 6.0;
    p.com_m = Eigen::Vector3d(0.0, 0.0, 0.15);
    const auto d = ff::testing::simulate_kt_holds(kRatio, p, prog, 7);
    Logs r;
    r.without = tmp("without.csv").string();
    r.with = tmp("with.csv").string();
    ff::testing::write_log(d.without, r.without);
    ff::testing::write_log(d.with, r.with);
    for (int j = 0; j < 6; ++j) r.kt_true.push_back(d.config.joint(j).kt_joint_Nm_per_A * kRatio[static_cast<std::size_t>(j)]);
    return r;
  }();
  return l;
}

// The simulated position control deflects up to 1.4 deg (no integral action; see lab_kt_calibration_test).
std::string kt_args() {
  return " --log " + logs().without + " --payload-log " + logs().with + " --payload-mass 6 --payload-com 0,0,0.15 --pose-tol-deg 2";
}

std::string identify(const std::string& extra, const fs::path& out) {
  return kExe + " identify --config " + kIndustrial + kt_args() + " --out " + out.string() + " --history " +
         tmp("hist").string() + extra;
}

TEST(FfmodelKt, json_report_and_spliced_config) {
  const fs::path out = tmp("kt.yaml");
  const auto r = run_process(identify(" --json", out));
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  EXPECT_EQ(j["friction"], "not identified (--payload-log without --friction)");
  EXPECT_TRUE(j["joints"].empty());
  const Json& k = j["kt_calibration"];
  for (const char* key : {"method", "payload", "holds_without", "holds_with", "poses", "unpaired", "joints"})
    EXPECT_TRUE(k.contains(key)) << key;
  EXPECT_EQ(k["poses"].size(), 5u);
  EXPECT_EQ(k["holds_without"].size(), 10u);
  ASSERT_EQ(k["joints"].size(), 6u);
  std::vector<double> written(6, 0.0);
  for (const auto& jt : k["joints"]) {
    const int jn = jt["joint"].get<int>();
    const double kt_true = logs().kt_true[static_cast<std::size_t>(jn - 1)];
    if (jn == 1 || jn == 6) {
      EXPECT_FALSE(jt["observable"].get<bool>()) << jn;
      EXPECT_FALSE(jt["written"].get<bool>()) << jn;
      EXPECT_NE(jt["reason"].get<std::string>().find("no moment"), std::string::npos) << jt["reason"];
      continue;
    }
    ASSERT_TRUE(jt["observable"].get<bool>()) << jn << ": " << jt.value("reason", "");
    for (const char* key : {"kt_Nm_per_A", "std_error_Nm_per_A", "ci95_Nm_per_A", "dof", "change", "poses", "residual_A"})
      EXPECT_TRUE(jt.contains(key)) << key;
    const double kt = jt["kt_Nm_per_A"].get<double>();
    std::printf("J%d: Kt config %.3f, true %.3f, identified %.3f +- %.3f (95 %% +- %.3f)\n", jn,
                jt["kt_config_Nm_per_A"].get<double>(), kt_true, kt, jt["std_error_Nm_per_A"].get<double>(),
                jt["ci95_Nm_per_A"].get<double>());
    // Accuracy is lab_kt_calibration_test's subject; here: consistent with the reported error at 99.9 %.
    EXPECT_LE(std::abs(kt - kt_true), ff::lab::student_t_quantile(0.9995, jt["dof"].get<int>()) *
                                          jt["std_error_Nm_per_A"].get<double>()) << jn;
    if (jn == 4) {  // true Kt = config: kept
      EXPECT_FALSE(jt["written"].get<bool>());
      EXPECT_NE(jt["reason"].get<std::string>().find("inside the 95 % interval"), std::string::npos) << jt["reason"];
      continue;
    }
    ASSERT_TRUE(jt["written"].get<bool>()) << jt.value("reason", "");
    written[static_cast<std::size_t>(jn - 1)] = jt["kt_drive_Nm_per_A"].get<double>();
  }
  // The written file: same lines except the calibrated drives' Kt; every comment kept.
  const std::string in_text = read_text_file(kIndustrial), out_text = read_text_file(out);
  std::istringstream a(in_text), b(out_text);
  std::string la, lb;
  int changed = 0;
  while (std::getline(a, la)) {
    ASSERT_TRUE(std::getline(b, lb)) << "output shorter";
    if (la == lb) continue;
    ++changed;
    EXPECT_NE(la.find("kt_joint_Nm_per_A"), std::string::npos) << la << "\n" << lb;
    const std::size_t c = la.find('#');
    if (c != std::string::npos) {
      EXPECT_NE(lb.find(la.substr(c)), std::string::npos) << "comment lost: " << la;
    }
  }
  EXPECT_FALSE(std::getline(b, lb)) << "output longer";
  EXPECT_EQ(changed, 3);  // J2, J3, J5
  // The written model carries the identified values; J1 and J6 keep the config's.
  const auto m = run_process(kExe + " model --config " + out.string() + " --json");
  ASSERT_EQ(m.rc, 0) << m.err;
  const Json mj = Json::parse(m.out);
  EXPECT_DOUBLE_EQ(mj["joints"][0]["kt_joint_Nm_per_A"].get<double>(), 76.0);
  EXPECT_DOUBLE_EQ(mj["joints"][3]["kt_joint_Nm_per_A"].get<double>(), 20.0);
  EXPECT_DOUBLE_EQ(mj["joints"][5]["kt_joint_Nm_per_A"].get<double>(), 15.0);
  for (int jn : {2, 3, 5})
    EXPECT_NEAR(mj["joints"][jn - 1]["kt_joint_Nm_per_A"].get<double>(), written[static_cast<std::size_t>(jn - 1)],
                1e-6 * written[static_cast<std::size_t>(jn - 1)]);

  // Listed windows (the detected ones) give the same result.
  std::string w0, w1;
  for (const auto& h : k["holds_without"]) w0 += (w0.empty() ? "" : ",") + std::to_string(h["t_begin_s"].get<double>()) + ":" + std::to_string(h["t_end_s"].get<double>());
  for (const auto& h : k["holds_with"]) w1 += (w1.empty() ? "" : ",") + std::to_string(h["t_begin_s"].get<double>()) + ":" + std::to_string(h["t_end_s"].get<double>());
  const auto l = run_process(identify(" --json --holds " + w0 + " --payload-holds " + w1, tmp("kt2.yaml")));
  ASSERT_EQ(l.rc, 0) << l.err;
  const Json lj = Json::parse(l.out)["kt_calibration"];
  EXPECT_EQ(lj["holds_without"][0]["source"], "listed");
  for (std::size_t i = 1; i <= 4; ++i)
    EXPECT_NEAR(lj["joints"][i]["kt_Nm_per_A"].get<double>(), k["joints"][i]["kt_Nm_per_A"].get<double>(),
                1e-3 * k["joints"][i]["kt_Nm_per_A"].get<double>());
  fs::remove(out);
  fs::remove(tmp("kt2.yaml"));
}

TEST(FfmodelKt, text_report_and_friction_after_kt) {
  const fs::path out = tmp("kt_text.yaml");
  const auto r = run_process(identify(" --friction", out));
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("Kt calibration from static holds"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("not observable"), std::string::npos);
  EXPECT_NE(r.out.find("written: kt_joint_Nm_per_A"), std::string::npos);
  EXPECT_NE(r.out.find("Friction identification"), std::string::npos);  // then the friction of --log
  std::printf("%s", r.out.c_str());
  const auto k = run_process(identify("", out));
  ASSERT_EQ(k.rc, 0) << k.err;
  EXPECT_EQ(k.out.find("Friction identification"), std::string::npos);
  EXPECT_NE(k.out.find("friction: not identified"), std::string::npos);
  fs::remove(out);
}

TEST(FfmodelKt, invalid_input_exits_2_with_the_reason) {
  const std::string base = kExe + " identify --config " + kIndustrial + " --out " + tmp("bad.yaml").string() + " --history " +
                           tmp("hist").string();
  const std::string both = " --log " + logs().without + " --payload-log " + logs().with;
  // A log whose effort is torque, not current.
  const fs::path tau = tmp("tau.csv");
  {
    std::string text = read_text_file(logs().with);
    for (int j = 1; j <= 6; ++j) {
      const std::string from = "i" + std::to_string(j) + "_A", to = "tau" + std::to_string(j) + "_Nm";
      text.replace(text.find(from), from.size(), to);
    }
    std::ofstream(tau) << text;
  }
  struct Case {
    std::string args, expect;
  };
  const std::vector<Case> cases = {
      {" --log " + logs().without + " --payload-mass 6", "needs --payload-log"},
      {" --log " + logs().without + " --holds 1:2", "needs --payload-log"},
      {both + " --payload-com 0,0,0.15", "--payload-mass"},
      {" --log " + logs().without + " --payload-log " + logs().without + " --payload-mass 6 --payload-com 0,0,0.15",
       "same file as --log"},
      {both + " --payload-mass -6 --payload-com 0,0,0.15", "--payload-mass expects one number > 0"},
      {both + " --payload-mass 6 --payload-com 0,0.15", "--payload-com expects 3 numbers"},
      {both + " --payload-mass 6 --payload-com 0,0,x", "not a finite number"},
      {both + " --payload-mass 6 --payload-com 0,0,0.15 --holds 5:4", "ends before it starts"},
      {both + " --payload-mass 6 --payload-com 0,0,0.15 --holds 5", "is not T_BEGIN:T_END"},
      {both + " --payload-mass 6 --payload-com 0,0,0.15 --holds 1:60", "moves at t"},
      {both + " --payload-mass 6 --payload-com 0,0,0.15 --hold-speed 0.1,0.1", "--hold-speed expects 1 or 6 numbers"},
      {both + " --payload-mass 6 --payload-com 0,0,0.15 --pose-tol-deg 0", "--pose-tol-deg expects one number > 0"},
      {" --log " + logs().without + " --payload-log " + tau.string() + " --payload-mass 6 --payload-com 0,0,0.15",
       "needs motor-current logs"},
      // Fewer than 3 poses: every hold of the payload log taken as one pose only.
      {both + " --payload-mass 6 --payload-com 0,0,0.15 --pose-tol-deg 2 --payload-holds 4:5,9:10", ">= 3 poses"},
  };
  for (const auto& c : cases) {
    const auto r = run_process(base + c.args);
    EXPECT_EQ(r.rc, 2) << c.args << "\n" << r.err;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.args << "\n" << r.err;
  }
  EXPECT_FALSE(fs::exists(tmp("bad.yaml")));
  fs::remove(tau);
}

}  // namespace
