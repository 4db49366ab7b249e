// ffmodel compare / diagnose / add do not score rows where a hand acts: the log's mode column
// says teach (tools/ffmodel/engine.hpp ModeExclusion). A simulated log of the shipped robot
// (model = truth) whose first 3 s are "teach" with a hand's torque on J1 and J4 and whose last
// 5 s are "identify": by default the teach rows are dropped and counted (text and JSON) and the
// scores are those of the same log without the hand; --include-teach scores them and the hand
// shows up as error; a log
// of teach rows only is refused (exit 2); a log without a mode column says so.
#include "lab_sim.hpp"
#include "run_process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>

namespace {

using ff::testing::run_process;
using Json = nlohmann::json;
namespace fs = std::filesystem;

const std::string kExe = FFMODEL_EXE;
const std::string kIndustrial = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";

fs::path tmp(const std::string& name) { return fs::temp_directory_path() / ("ffmode_" + std::to_string(::getpid()) + "_" + name); }

constexpr double kTeachUntil_s = 3.0;
constexpr double kHand_A = 0.5;  // the hand's torque as motor current on J1 and J4 while teaching

// Writes lg with a mode column: "teach" (plus the hand) before teach_until_s, else `after`.
void write_with_modes(const ff::log::Log& lg, const std::string& path, double teach_until_s, const char* after,
                      double hand_A = kHand_A) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_NE(f, nullptr);
  ff::log::LogColumns cols;
  cols.joints = lg.joints;
  cols.effort_kind = lg.effort_kind;
  cols.mode = true;
  ff::log::LogWriter w(f, cols, {{"rate_hz", "1000"}});
  std::vector<double> q(static_cast<std::size_t>(lg.joints)), dq(q), e(q);
  for (std::size_t r = 0; r < lg.rows; ++r) {
    const bool teach = lg.t_s[r] < teach_until_s;
    for (std::size_t j = 0; j < q.size(); ++j) {
      q[j] = lg.q_rad[j][r];
      dq[j] = lg.dq_rad_s[j][r];
      e[j] = lg.effort[j][r] + (teach && (j == 0 || j == 3) ? hand_A : 0.0);
    }
    ff::log::LogRow row;
    row.t_s = lg.t_s[r];
    row.q_rad = q;
    row.dq_rad_s = dq;
    row.effort = e;
    row.mode = teach ? "teach" : after;
    w.write(row);
  }
  std::fclose(f);
}

const ff::log::Log& sim() {
  static const ff::log::Log lg = [] {
    const auto truth = ff::testing::build(ff::testing::industrial_description());
    ff::model::ConstantVelocitySteps cv(-0.15, 0.15, {0.6, 0.3, 0.15}, 4.0);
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
    ff::testing::SimOptions o;
    o.duration_s = 8.0;
    o.current_noise_A = {0.03, 0.04, 0.03, 0.015, 0.015, 0.01};
    return ff::testing::simulate(truth, truth, ref, o);
  }();
  return lg;
}

TEST(FfmodelModeExclusion, teach_rows_are_not_scored_and_the_output_says_how_many) {
  const std::string log = tmp("modes.csv").string();
  write_with_modes(sim(), log, kTeachUntil_s, "identify");
  std::size_t teach_rows = 0;
  for (double t : sim().t_s) teach_rows += t < kTeachUntil_s ? 1 : 0;

  const auto r = run_process(kExe + " compare --config " + kIndustrial + " --log " + log + " --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const Json j = Json::parse(r.out);
  const Json& ex = j["mode_exclusion"];
  EXPECT_TRUE(ex["mode_column"].get<bool>());
  EXPECT_EQ(ex["rows_read"].get<std::size_t>(), sim().rows);
  EXPECT_EQ(ex["excluded"]["teach"].get<std::size_t>(), teach_rows);
  EXPECT_EQ(ex["rows_scored"].get<std::size_t>(), sim().rows - teach_rows);
  // The hand's rows are not scored at all: the same log without the hand scores the same.
  const Json& j1 = j["joints"][0];
  const std::string no_hand = tmp("modes-no-hand.csv").string();
  write_with_modes(sim(), no_hand, kTeachUntil_s, "identify", 0.0);
  const auto n = run_process(kExe + " compare --config " + kIndustrial + " --log " + no_hand + " --json");
  ASSERT_EQ(n.rc, 0) << n.err;
  EXPECT_DOUBLE_EQ(Json::parse(n.out)["joints"][0]["rmse"].get<double>(), j1["rmse"].get<double>());
  fs::remove(no_hand);

  const auto with = run_process(kExe + " compare --config " + kIndustrial + " --log " + log + " --include-teach --json");
  ASSERT_EQ(with.rc, 0) << with.err;
  const Json jw = Json::parse(with.out);
  EXPECT_TRUE(jw["mode_exclusion"]["excluded"].empty());
  EXPECT_GT(jw["joints"][0]["rmse"].get<double>(), 3.0 * j1["rmse"].get<double>()) << "the hand is the residual";

  const auto text = run_process(kExe + " compare --config " + kIndustrial + " --log " + log);
  ASSERT_EQ(text.rc, 0) << text.err;
  EXPECT_NE(text.out.find("mode: " + std::to_string(teach_rows) + " of " + std::to_string(sim().rows) +
                          " rows excluded (teach " + std::to_string(teach_rows) + ": a hand acts"),
            std::string::npos)
      << text.out;

  const auto d = run_process(kExe + " diagnose --config " + kIndustrial + " --log " + log + " --joints 1 --json");
  ASSERT_EQ(d.rc, 0) << d.err;
  EXPECT_EQ(Json::parse(d.out)["mode_exclusion"]["excluded"]["teach"].get<std::size_t>(), teach_rows);
  fs::remove(log);
}

TEST(FfmodelModeExclusion, a_log_of_teach_rows_only_is_refused_and_one_without_modes_says_so) {
  const std::string log = tmp("teach-only.csv").string();
  write_with_modes(sim(), log, 1e9, "identify");
  const auto r = run_process(kExe + " compare --config " + kIndustrial + " --log " + log);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("every row is in mode teach"), std::string::npos) << r.err;
  EXPECT_EQ(run_process(kExe + " compare --config " + kIndustrial + " --log " + log + " --include-teach").rc, 0);
  fs::remove(log);

  const std::string plain = tmp("plain.csv").string();
  ff::testing::write_log(sim(), plain);
  const auto p = run_process(kExe + " compare --config " + kIndustrial + " --log " + plain);
  ASSERT_EQ(p.rc, 0) << p.err;
  EXPECT_NE(p.out.find("the log has no mode column"), std::string::npos) << p.out;
  fs::remove(plain);
}

}  // namespace
