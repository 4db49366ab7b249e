// ffmodel compare's score of an external-torque estimate (tools/ffmodel/lab/external_score.hpp;
// issue 11): tau_ext_est{j}_Nm against tau_ext{j}_Nm of the same log or of a truth log on another
// clock (the offset found from the positions), band coverage from tau_ext_band{j}_Nm, and the
// errors. The logs are generated here with known errors: per joint the estimate is the truth plus
// +-a_j, every fourth row +-3 a_j, so rmse = a_j sqrt(3) exactly, and a band of 2 a_j holds 75 %.
#include "run_process.hpp"
#include "tools/ffmodel/lab/external_score.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include <unistd.h>

namespace {

using ff::ffmodel::lablib::score_external_torque;
using ff::testing::run_process;
using Json = nlohmann::json;
namespace fs = std::filesystem;

const std::string kExe = FFMODEL_EXE;
const std::string kIndustrial = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";
constexpr int kJ = 6;
constexpr double kPi = 3.14159265358979323846;

fs::path tmp(const std::string& name) {
  return fs::temp_directory_path() / ("ff_extscore_" + std::to_string(::getpid()) + "_" + name);
}

// A chirp (not periodic: one offset matches), and for the ambiguity case a periodic motion.
bool g_periodic = false;
double phase(double t) { return g_periodic ? 2 * kPi * 0.5 * t : 2 * kPi * (0.2 * t + 0.03 * t * t); }
double dphase(double t) { return g_periodic ? 2 * kPi * 0.5 : 2 * kPi * (0.2 + 0.06 * t); }
double Q(int j, double t) { return 0.3 * std::sin(phase(t) + j); }
double dQ(int j, double t) { return 0.3 * dphase(t) * std::cos(phase(t) + j); }
double T(int j, double t) { return 5.0 * std::sin(2 * kPi * 0.3 * t + 0.5 * j); }
double a(int j) { return 0.2 + 0.1 * j; }
double err(int j, long k) { return a(j) * (k % 4 == 0 ? 3.0 : 1.0) * (k % 2 ? -1.0 : 1.0); }

struct LogSpec {
  bool est = true, band = true, truth = false;
  int est_joints = kJ;  // fewer: a broken log
  bool still = false;   // q constant (nothing to align by)
};

// The estimate log: 4 s at 1 kHz, q/dq/i (a current log compare can read) + the estimate columns.
std::string write_log(const std::string& name, const LogSpec& s) {
  const std::string p = tmp(name).string();
  std::ofstream f(p);
  f << "# forcefree log v1\n# rate_hz: 1000\nt_s";
  for (int j = 1; j <= kJ; ++j) f << ",q" << j << "_rad";
  for (int j = 1; j <= kJ; ++j) f << ",dq" << j << "_rad_s";
  for (int j = 1; j <= kJ; ++j) f << ",i" << j << "_A";
  if (s.truth)
    for (int j = 1; j <= kJ; ++j) f << ",tau_ext" << j << "_Nm";
  if (s.est)
    for (int j = 1; j <= s.est_joints; ++j) f << ",tau_ext_est" << j << "_Nm";
  if (s.band)
    for (int j = 1; j <= kJ; ++j) f << ",tau_ext_band" << j << "_Nm";
  f << "\n";
  f.precision(12);
  for (long k = 0; k < 4000; ++k) {
    const double t = 1e-3 * static_cast<double>(k);
    f << t;
    for (int j = 0; j < kJ; ++j) f << "," << (s.still ? 0.1 : Q(j, t));
    for (int j = 0; j < kJ; ++j) f << "," << (s.still ? 0.0 : dQ(j, t));
    for (int j = 0; j < kJ; ++j) f << "," << 0.5 * std::sin(t + j);
    if (s.truth)
      for (int j = 0; j < kJ; ++j) f << "," << T(j, t);
    if (s.est)
      for (int j = 0; j < s.est_joints; ++j) f << "," << T(j, t) + err(j, k);
    if (s.band)
      for (int j = 0; j < kJ; ++j) f << "," << 2.0 * a(j);
    f << "\n";
  }
  return p;
}

// ffsim's truth log on its own clock: truth time = log time + offset_s, 10 s at 1 kHz.
std::string write_truth(const std::string& name, double offset_s) {
  const std::string p = tmp(name).string();
  std::ofstream f(p);
  f << "# forcefree log v1\nt_s";
  for (int j = 1; j <= kJ; ++j) f << ",q" << j << "_rad";
  for (int j = 1; j <= kJ; ++j) f << ",tau_ext" << j << "_Nm";
  f << ",seq\n";
  f.precision(12);
  for (long k = 0; k < 10000; ++k) {
    const double t = 1e-3 * static_cast<double>(k), te = t - offset_s;
    f << t;
    for (int j = 0; j < kJ; ++j) f << "," << Q(j, te);
    for (int j = 0; j < kJ; ++j) f << "," << T(j, te);
    f << "," << k << "\n";
  }
  return p;
}

TEST(ExternalScore, same_log_gives_the_known_rmse_and_band_coverage) {
  LogSpec s;
  s.truth = true;
  const auto sc = score_external_torque(write_log("same.csv", s), kJ, "", std::nullopt);
  ASSERT_TRUE(sc);
  EXPECT_EQ(sc->truth_source, "same log");
  EXPECT_EQ(sc->rows, 4000u);
  ASSERT_TRUE(sc->has_band);
  for (int j = 0; j < kJ; ++j) {
    EXPECT_NEAR(sc->rmse_Nm[j], a(j) * std::sqrt(3.0), 1e-9) << j;
    EXPECT_NEAR(sc->max_abs_Nm[j], 3.0 * a(j), 1e-9) << j;
    EXPECT_NEAR(sc->within_band[j], 0.75, 1e-12) << j;
  }
}

TEST(ExternalScore, truth_log_on_another_clock_is_aligned_by_positions) {
  const double D = 3.2173;
  const auto sc = score_external_torque(write_log("est.csv", {}), kJ, write_truth("truth.csv", D), std::nullopt);
  ASSERT_TRUE(sc);
  EXPECT_TRUE(sc->offset_found);
  EXPECT_NEAR(sc->offset_s, D, 1e-4);
  EXPECT_LT(sc->q_rms_rad, 1e-4);
  EXPECT_EQ(sc->rows, 4000u);
  for (int j = 0; j < kJ; ++j) {
    EXPECT_NEAR(sc->rmse_Nm[j], a(j) * std::sqrt(3.0), 0.01 * a(j)) << j;
    EXPECT_NEAR(sc->within_band[j], 0.75, 1e-12) << j;
  }
  // A given offset is used as given: a wrong one shows in the q residual and the rmse.
  const auto wrong = score_external_torque(tmp("est.csv").string(), kJ, tmp("truth.csv").string(), D + 0.2);
  ASSERT_TRUE(wrong);
  EXPECT_FALSE(wrong->offset_found);
  EXPECT_GT(wrong->q_rms_rad, 0.05);
  EXPECT_GT(wrong->rmse_Nm[0], 2.0 * a(0) * std::sqrt(3.0));
}

TEST(ExternalScore, no_estimate_columns_is_nothing_to_score_and_bad_input_is_an_error) {
  LogSpec none;
  none.est = none.band = false;
  EXPECT_FALSE(score_external_torque(write_log("none.csv", none), kJ, "", std::nullopt));
  LogSpec partial;
  partial.est_joints = 4;
  EXPECT_THROW(score_external_torque(write_log("partial.csv", partial), kJ, "", std::nullopt), std::runtime_error);
  // A bad row: an error, or skipped and counted with skip_bad_rows (compare --skip-bad-rows).
  LogSpec with_truth;
  with_truth.truth = true;
  const std::string bad = write_log("badrow.csv", with_truth);
  std::ofstream(bad, std::ios::app) << "4.0,1,2\n";
  EXPECT_THROW(score_external_torque(bad, kJ, "", std::nullopt), std::runtime_error);
  const auto skipped = score_external_torque(bad, kJ, "", std::nullopt, true);
  ASSERT_TRUE(skipped);
  EXPECT_EQ(skipped->rows, 4000u);
  // An estimate but no truth anywhere.
  EXPECT_THROW(score_external_torque(write_log("notruth.csv", {}), kJ, "", std::nullopt), std::runtime_error);
  // An arm at rest cannot be aligned by position; with the offset it can be scored.
  LogSpec still;
  still.still = true;
  const std::string st = write_log("still.csv", still), tr = write_truth("truth2.csv", 1.0);
  EXPECT_THROW(score_external_torque(st, kJ, tr, std::nullopt), std::runtime_error);
  EXPECT_TRUE(score_external_torque(st, kJ, tr, 1.0));
  // A repeated motion (period 2 s) matches at several offsets: ambiguous, the offset is needed.
  g_periodic = true;
  const std::string pe = write_log("periodic.csv", {}), pt = write_truth("periodic_truth.csv", 3.0);
  g_periodic = false;
  try {
    score_external_torque(pe, kJ, pt, std::nullopt);
    ADD_FAILURE() << "a periodic motion was aligned";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("--truth-offset-s"), std::string::npos) << e.what();
  }
  const auto given = score_external_torque(pe, kJ, pt, 3.0);
  ASSERT_TRUE(given);
  EXPECT_NEAR(given->rmse_Nm[0], a(0) * std::sqrt(3.0), 0.01 * a(0));
}

TEST(ExternalScore, compare_prints_and_reports_the_score) {
  const std::string lg = write_log("cmp.csv", {}), tr = write_truth("cmp_truth.csv", 2.5);
  const auto r = run_process(kExe + " compare --config " + kIndustrial + " --log " + lg + " --truth " + tr + " --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  ASSERT_TRUE(j.contains("external_torque"));
  const Json& x = j["external_torque"];
  EXPECT_TRUE(x["scored"].get<bool>());
  EXPECT_NEAR(x["offset_s"].get<double>(), 2.5, 1e-4);
  EXPECT_TRUE(x["offset_found"].get<bool>());
  ASSERT_EQ(x["joints"].size(), static_cast<size_t>(kJ));
  for (int k = 0; k < kJ; ++k) {
    EXPECT_EQ(x["joints"][k]["joint"].get<int>(), k + 1);
    EXPECT_NEAR(x["joints"][k]["rmse_Nm"].get<double>(), a(k) * std::sqrt(3.0), 0.01 * a(k));
    EXPECT_NEAR(x["joints"][k]["within_band"].get<double>(), 0.75, 1e-12);
  }
  const auto t = run_process(kExe + " compare --config " + kIndustrial + " --log " + lg + " --truth " + tr);
  ASSERT_EQ(t.rc, 0) << t.err;
  EXPECT_NE(t.out.find("external torque estimate (tau_ext_est) vs truth"), std::string::npos) << t.out;
  EXPECT_NE(t.out.find("75.00 %"), std::string::npos) << t.out;
  // --truth for a log without an estimate: invalid input (2).
  LogSpec none;
  none.est = none.band = false;
  const auto e1 = run_process(kExe + " compare --config " + kIndustrial + " --log " + write_log("cmp_none.csv", none) +
                              " --truth " + tr);
  EXPECT_EQ(e1.rc, 2) << e1.out;
  // A recorder log (an estimate, no truth, no --truth) is compared as before and says why the
  // estimate is not scored.
  const auto e2 = run_process(kExe + " compare --config " + kIndustrial + " --log " + lg + " --json");
  ASSERT_EQ(e2.rc, 0) << e2.err;
  const Json j2 = Json::parse(e2.out);
  EXPECT_FALSE(j2["external_torque"]["scored"].get<bool>());
  EXPECT_NE(j2["external_torque"]["reason"].get<std::string>().find("--truth"), std::string::npos);
  EXPECT_EQ(j2["joints"].size(), static_cast<size_t>(kJ));
  for (const char* n : {"cmp.csv", "cmp_truth.csv", "cmp_none.csv"}) fs::remove(tmp(n));
}

// The generated logs go when the tests end.
class RemoveLogs : public ::testing::Environment {
 public:
  void TearDown() override {
    const std::string prefix = "ff_extscore_" + std::to_string(::getpid()) + "_";
    for (const auto& e : fs::directory_iterator(fs::temp_directory_path()))
      if (e.path().filename().string().rfind(prefix, 0) == 0) fs::remove(e.path());
  }
};
const auto* const kRemoveLogs = ::testing::AddGlobalTestEnvironment(new RemoveLogs);

}  // namespace
