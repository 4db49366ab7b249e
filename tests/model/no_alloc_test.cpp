// Everything the 1 kHz cycle calls from model/ allocates nothing: counted with replaced
// malloc/operator new (tests/support/alloc_counter) around many calls. A sanity test shows
// the counter does see an allocation.
#include "alloc_counter.hpp"
#include "model/compensation.hpp"
#include "model/kinematics.hpp"
#include "model/plant.hpp"
#include "model/rnea.hpp"
#include "random_robot.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace ff::model {
namespace {

using ff::testing::AllocationScope;
using namespace std::chrono_literals;

TEST(NoAlloc, the_counter_sees_an_allocation) {
  AllocationScope scope;
  std::vector<int>* v = new std::vector<int>(100);
  Eigen::MatrixXd* big = new Eigen::MatrixXd(50, 50);
  EXPECT_GE(scope.count(), 3u);
  delete big;
  delete v;
}

TEST(NoAlloc, dynamics_and_teaching_law_allocate_nothing) {
  RobotDescription d = testing::random_robot(4, 6);
  for (auto& j : d.joints) {
    j.friction.sets = {{20.0, 0.5, 1e-3, 1e-6, 0}, {40.0, 0.5, 8e-4, 1e-6, 0}};
    j.effects = {{"stribeck", {{"delta_fs_Nm", 2.0}, {"vs_rad_s", 0.05}}}};
  }
  d.joints[0].compensation.static_friction = StaticFrictionMethod::dither;
  d.payload.mass_kg = 3.0;
  const Model m = testing::build_or_die(d);
  Workspace ws(m);
  std::mt19937 rng(1);
  std::vector<VecJ> qs;
  for (int k = 0; k < 64; ++k) qs.push_back(testing::random_vec(rng, 6, 2.0));
  const TeachSettings s = TeachSettings::from_model(m);
  ShaperState shaper;
  TeachOutput out;
  TeachInput in;
  in.temp_C = VecJ::Constant(6, 30.0);
  PayloadRegressor Y;
  VecJ ddq(6);

  AllocationScope scope;
  for (int k = 0; k < 2000; ++k) {
    const VecJ& q = qs[k % 64];
    const VecJ& dq = qs[(k + 7) % 64];
    in.q_rad = q;
    in.dq_rad_s = dq;
    in.t += 1ms;
    teach_torque(m, ws, s, in, 1ms, shaper, out);
    inverse_dynamics(m, ws, q, dq, q);
    gravity_torque(m, ws, q);
    forward_dynamics(m, ws, q, dq, out.tau_Nm, ddq);
    payload_regressor(m, ws, q, dq, q, Y);
    forward_kinematics(m, ws, q);
    jacobian_tcp(m, ws);
  }
  EXPECT_EQ(scope.count(), 0u);
}

TEST(NoAlloc, plant_step_allocates_nothing) {
  RobotDescription d = testing::random_robot(6, 6);
  for (auto& j : d.joints) {
    j.friction.sets = {{25.0, 0.5, 1e-3, 0, 0}};
    j.effects = {{"hysteresis", {{"sigma_Nm_per_rad", 300.0}, {"fc_Nm", 1.0}}}};
  }
  PlantOptions o;
  o.joint[0].current_noise_A = 0.01;
  PlantSim p(testing::build_or_die(d), o);
  for (int j = 0; j < 6; ++j) p.set_torque_command(j, 3.0);
  AllocationScope scope;
  for (int k = 0; k < 2000; ++k) {
    p.step(1ms);
    const PlantMeasurement meas = p.measure();
    (void)meas;
  }
  EXPECT_EQ(scope.count(), 0u);
}

}  // namespace
}  // namespace ff::model
