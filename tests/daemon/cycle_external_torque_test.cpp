// The cycle publishes the momentum observer's external-torque estimate (model/
// external_torque.hpp) in telemetry and status: in hold on the demo plant it stays within its
// band with no push, and reads a push on the wrist joint within its band.
#include "config/plant_loader.hpp"
#include "daemon/cycle.hpp"
#include "plant_drive_io.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace ff::daemon {
namespace {

using namespace std::chrono_literals;
constexpr std::int64_t kPeriodNs = 1'000'000;

struct Rig {
  std::optional<model::Model> model, truth;
  std::unique_ptr<model::PlantSim> plant;
  std::unique_ptr<testing::PlantDriveIo> io;
  std::unique_ptr<ControlCycle> cycle;
  std::int64_t now = 1'000'000'000;
  std::uint32_t seq = 0;

  Rig() {
    const auto r = config::load_plant_file(std::string(FF_SOURCE_DIR) + "/config/plants/demo.yaml");
    if (!r.plant) throw std::runtime_error(config::format_errors(r.errors));
    std::string err;
    if (!config::build_plant(*r.plant, model, truth, &err)) throw std::runtime_error(err);
    plant = std::make_unique<model::PlantSim>(*truth, r.plant->options);
    model::VecJ q = model::VecJ::Zero(model->joints());
    q[1] = 0.3;
    q[4] = 0.5;
    plant->reset(q);
    io = std::make_unique<testing::PlantDriveIo>(*plant, 1ms);
    cycle = std::make_unique<ControlCycle>(*model, *io, CycleConfig{}, true);
  }
  void run(int cycles) {
    for (int i = 0; i < cycles; ++i) {
      cycle->step(now, now + kPeriodNs / 2, 0);
      now += kPeriodNs;
      TelemetrySample s;
      while (cycle->telemetry().pop(s)) last = s;
    }
  }
  bool mode(Mode m) {
    Command c;
    c.kind = CommandKind::set_mode;
    c.mode = m;
    c.seq = ++seq;
    EXPECT_TRUE(cycle->commands().push(c));
    run(1);
    CommandReply r;
    while (cycle->replies().pop(r))
      if (r.seq == c.seq) return r.ok;
    return false;
  }
  Status status() const {
    Status st;
    EXPECT_TRUE(cycle->status().load(st));
    return st;
  }
  TelemetrySample last{};
  double q(int j) const { return plant->state().q_rad[j]; }
};

TEST(CycleExternalTorque, hold_reads_no_push_within_the_band_and_a_wrist_push_within_it) {
  Rig rig;
  rig.run(5);
  ASSERT_TRUE(rig.mode(Mode::hold));
  rig.run(1500);
  const int n = rig.model->joints();
  // Noise allowance: the drives' current noise through the observer's 20 ms lag.
  constexpr double kNoise_Nm = 0.5;
  Status st = rig.status();
  for (int j = 0; j < n; ++j) {
    EXPECT_LE(std::abs(st.last.tau_ext_est_Nm[j]), st.last.tau_ext_band_Nm[j] + kNoise_Nm) << "joint " << j;
    EXPECT_EQ(rig.last.tau_ext_est_Nm[j], st.last.tau_ext_est_Nm[j]);  // telemetry carries it too
  }
  // A hand pressing on J6, ramped over 1 s (a step would throw the light wrist past its
  // speed limit against the hold's inertia-scaled stiffness), then held for 0.5 s.
  model::VecJ push = model::VecJ::Zero(n);
  for (int k = 1; k <= 1500; ++k) {
    push[5] = 3.0 * std::min(k / 1000.0, 1.0);  // 2x its Coulomb torque
    rig.plant->set_external_torque(push);
    rig.run(1);
  }
  st = rig.status();
  EXPECT_EQ(st.last.mode, Mode::hold);
  EXPECT_NEAR(st.last.tau_ext_est_Nm[5], 3.0, st.last.tau_ext_band_Nm[5] + kNoise_Nm);
  EXPECT_GT(st.last.tau_ext_est_Nm[5], 1.5);
}

}  // namespace
}  // namespace ff::daemon
