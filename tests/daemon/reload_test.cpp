// daemon/reload.hpp against the in-process plant with a hidden 4 kg payload
// (config/plants/demo-payload.yaml): the robot file with the fitted payload is swapped in
// between two cycles in hold (the law then commands the tool's weight), the swap allocates nothing on the cycle's
// side, and every refusal keeps the running model: a bad file (FILE:LINE:COL), a change that
// needs a restart (the drive block), the wrong mode (teach), a cycle that never answers.
// Simulated time: the cycle is stepped by the test (Reloader's wait_step), never by a clock.
#include "daemon/reload.hpp"

#include "alloc_counter.hpp"
#include "config/plant_loader.hpp"
#include "daemon/cycle.hpp"
#include "model/rnea.hpp"
#include "cycle_rig.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <unistd.h>

namespace ff::daemon {
namespace {

using namespace std::chrono_literals;
constexpr std::int64_t kPeriodNs = testing::kCyclePeriodNs;
const std::string kRobot = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";
const std::string kPayloadLine = "payload: {mass_kg: 0, com_m: [0, 0, 0]}";

std::string read_file(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

struct Rig : testing::CycleRig {
  std::optional<model::RobotDescription> description;
  bool keepalive_each_cycle = false;
  std::filesystem::path dir;

  explicit Rig(CycleConfig config = {}) {
    const config::PlantDescription p = testing::load_plant("demo-payload.yaml");
    description = p.model;
    start(p, model::VecJ::Zero(static_cast<int>(p.model.joints.size())), config);  // as ffsim starts: the tool's weight loads J3
    dir = std::filesystem::temp_directory_path() / ("ff-reload-test-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
  }
  ~Rig() override {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
  void before_cycle() override {
    if (keepalive_each_cycle) keepalive();
  }
  void after_cycle() override { drain(); }
  void run(int cycles) {
    for (int i = 0; i < cycles; ++i) step();
  }
  bool mode(Mode m) { return set_mode(m).ok; }
  // A robot file: the shipped one with `from` replaced by `to`.
  std::string write_robot(const std::string& name, const std::string& from, const std::string& to) const {
    std::string text = read_file(kRobot);
    const auto at = text.find(from);
    if (at == std::string::npos) throw std::runtime_error("no '" + from + "' in " + kRobot);
    text.replace(at, from.size(), to);
    const std::string path = (dir / name).string();
    std::ofstream(path) << text;
    return path;
  }
  Reloader reloader(const std::string& path, std::function<void()> wait = nullptr) {
    if (!wait) wait = [this] { step(); };
    return Reloader(*cycle, path, *description, 1000ms, wait);
  }
};

const std::string kFittedPayload = "payload: {mass_kg: 4.0, com_m: [0, 0, 0.05]}";

// After the swap the cycle's law runs on the new model: in hold the gravity feed-forward
// G(q) grows by the tool's weight at once, so the commanded torque steps by the gravity the
// fitted payload adds, plus the tool's inertia times the hold law's acceleration (computed
// here from both models at the held pose).
TEST(Reload, a_fitted_payload_is_swapped_in_hold_and_the_law_commands_its_weight) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(500);
  const Status before = rig.status();

  const model::Model* old = &rig.cycle->model();
  Reloader re = rig.reloader(rig.write_robot("fitted.yaml", kPayloadLine, kFittedPayload));
  std::string msg;
  ASSERT_TRUE(re.reload(&msg)) << msg;
  EXPECT_NE(msg.find("payload 4 kg"), std::string::npos) << msg;
  EXPECT_NE(&rig.cycle->model(), old);
  EXPECT_DOUBLE_EQ(rig.cycle->model().payload().mass_kg, 4.0);
  EXPECT_EQ(rig.cycle->mode(), Mode::hold);  // the swap does not leave hold
  rig.run(5);
  const Status after = rig.status();

  const int n = old->joints();
  model::VecJ q(n);
  for (int j = 0; j < n; ++j) q[j] = after.last.q[j];
  model::Workspace ws_old(*old), ws_new(rig.cycle->model());
  model::gravity_torque(*old, ws_old, q);
  model::gravity_torque(rig.cycle->model(), ws_new, q);
  const model::VecJ dG = ws_new.tau - ws_old.tau;
  // The hold law is tau = M(q) a + G(q) (cycle.cpp): the arm sags under the tool the old
  // model lacks, so a != 0, and the tool's inertia scales it too. a from the old command.
  model::VecJ tau_before(n);
  for (int j = 0; j < n; ++j) tau_before[j] = before.last.tau_cmd_Nm[j];
  model::mass_matrix(*old, ws_old, q);
  model::mass_matrix(rig.cycle->model(), ws_new, q);
  model::gravity_torque(*old, ws_old, q);
  const model::VecJ a = ws_old.M.ldlt().solve(tau_before - ws_old.tau);
  const model::VecJ expected = dG + (ws_new.M - ws_old.M) * a;
  for (int j : {1, 2, 4}) {  // J2, J3, J5 carry the tool's weight
    const double dtau = after.last.tau_cmd_Nm[j] - before.last.tau_cmd_Nm[j];
    EXPECT_GT(std::abs(dG[j]), 1.0) << "joint " << j + 1;
    // Within 10 %: in the 5 cycles since the swap the arm has begun to rise back.
    EXPECT_NEAR(dtau, expected[j], 0.1 * std::abs(expected[j]) + 0.2) << "joint " << j + 1 << ", dG " << dG[j];
  }

  // A second reload of the same file replaces the reloaded model (freed off the cycle's thread).
  ASSERT_TRUE(re.reload(&msg)) << msg;
  EXPECT_DOUBLE_EQ(rig.cycle->model().payload().mass_kg, 4.0);
}

TEST(Reload, the_cycle_side_of_a_swap_allocates_nothing) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(50);
  std::string err;
  std::unique_ptr<LoadedModel> next =
      Reloader::prepare(rig.write_robot("fitted.yaml", kPayloadLine, kFittedPayload), *rig.description, &err);
  ASSERT_TRUE(next) << err;
  LoadedModel* offered = next.release();
  ASSERT_TRUE(rig.cycle->model_exchange().offer(offered));
  std::size_t allocations = 0;
  {
    ff::testing::AllocationScope scope;
    for (int i = 0; i < 20; ++i) rig.cycle->step(rig.now + i * kPeriodNs, rig.now + i * kPeriodNs + kPeriodNs / 2, 0);
    allocations = scope.count();
  }
  rig.now += 20 * kPeriodNs;
  ModelExchange::Outcome o{};
  LoadedModel* back = nullptr;
  ASSERT_TRUE(rig.cycle->model_exchange().answered(o, back));
  EXPECT_EQ(o, ModelExchange::Outcome::accepted);
  EXPECT_EQ(back, nullptr);  // the start-up model is the caller's, not handed back
  EXPECT_EQ(&rig.cycle->model(), &offered->model);
  EXPECT_EQ(allocations, 0u);
}

TEST(Reload, a_bad_file_is_refused_with_file_line_col_and_the_running_model_kept) {
  Rig rig;
  rig.run(5);
  const model::Model* before = &rig.cycle->model();
  const std::string path = rig.write_robot("bad.yaml", kPayloadLine, "payload: {mass_kg: -4, com_m: [0, 0, 0]}");
  Reloader re = rig.reloader(path);
  std::string msg;
  EXPECT_FALSE(re.reload(&msg));
  EXPECT_EQ(msg.rfind(path + ":", 0), 0u) << msg;
  // The line of the bad payload in the written file.
  std::ifstream in(path);
  std::string text;
  int line = 0, bad_line = 0;
  while (std::getline(in, text) && bad_line == 0) {
    ++line;
    if (text.find("mass_kg: -4") != std::string::npos) bad_line = line;
  }
  ASSERT_GT(bad_line, 0);
  EXPECT_NE(msg.find(path + ":" + std::to_string(bad_line) + ":"), std::string::npos) << "FILE:LINE:COL expected: " << msg;
  EXPECT_EQ(&rig.cycle->model(), before);
}

TEST(Reload, a_drive_change_needs_a_restart_and_is_refused) {
  Rig rig;
  rig.run(5);
  const model::Model* before = &rig.cycle->model();
  Reloader re = rig.reloader(rig.write_robot("kt.yaml", "drive: {node_id: 2, kt_joint_Nm_per_A: 76",
                                             "drive: {node_id: 2, kt_joint_Nm_per_A: 80"));
  std::string msg;
  EXPECT_FALSE(re.reload(&msg));
  EXPECT_NE(msg.find("kt_joint_Nm_per_A changed (76 -> 80)"), std::string::npos) << msg;
  EXPECT_NE(msg.find("restart forcefreed"), std::string::npos) << msg;
  EXPECT_EQ(&rig.cycle->model(), before);
}

TEST(Reload, is_refused_in_teach_with_the_mode_named_and_the_model_kept) {
  // The rig's file lacks the plant's 4 kg tool on purpose (the lab's case), which the gravity
  // probe refuses to teach with (daemon/gravity_check.hpp, GC2; tested there and in the demo):
  // this test is about a reload in teach, so it teaches without the probe.
  CycleConfig no_probe;
  no_probe.gravity_check.probe_amplitude_rad = 0.0;
  Rig rig(no_probe);
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(1000);  // the gravity check's verdict (daemon/gravity_check.hpp) first: the wrist settles
  rig.keepalive_each_cycle = true;
  rig.run(2);
  ASSERT_TRUE(rig.mode(Mode::teach));
  const model::Model* before = &rig.cycle->model();
  Reloader re = rig.reloader(rig.write_robot("fitted.yaml", kPayloadLine, kFittedPayload));
  std::string msg;
  EXPECT_FALSE(re.reload(&msg));
  EXPECT_NE(msg.find("disabled or hold only (mode teach)"), std::string::npos) << msg;
  EXPECT_EQ(&rig.cycle->model(), before);
  EXPECT_EQ(rig.cycle->mode(), Mode::teach);
}

TEST(Reload, a_cycle_that_never_steps_gets_nothing_and_the_offer_is_withdrawn) {
  Rig rig;
  rig.run(5);
  const model::Model* before = &rig.cycle->model();
  Reloader re(*rig.cycle, rig.write_robot("fitted.yaml", kPayloadLine, kFittedPayload), *rig.description, 5ms,
              [] { std::this_thread::sleep_for(1ms); });
  std::string msg;
  EXPECT_FALSE(re.reload(&msg));
  EXPECT_NE(msg.find("did not take the new model"), std::string::npos) << msg;
  rig.run(5);  // nothing left offered: the cycle keeps its model
  EXPECT_EQ(&rig.cycle->model(), before);
}

}  // namespace
}  // namespace ff::daemon
