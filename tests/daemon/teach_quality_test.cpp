// Teaching quality of model/compensation.hpp measured in-process (issue 10 items 1, 2, 4, 7):
// the demo plant (config/plants/demo.yaml) with the true friction scaled per case
// (friction_scale 0.85, 0.9, 1.0, 1.1, 1.15: fc, fv, fb, ft of the truth's eq. 9 table) ->
// model::PlantSim -> a lockstep DriveIo -> daemon::ControlCycle in teach mode, simulated
// time only (1 ms per cycle). The method is written out in docs/teaching.md section 4:
//   drag ratio   other joints braked; an external torque on joint j ramped at 1 % of its
//                true Coulomb torque per second until it has moved 0.5 deg; the torque
//                at its breakaway (the last cycle it was within 0.01 deg of its start),
//                over the true Coulomb torque (paper 000 Table V's measure);
//   lurch peak   the peak speed from the start of that ramp to 1 s after it moved (the
//                torque held), deg/s;
//   stop time    a speed-regulating hand brings joint j to 30 deg/s and lets go; the time
//                until it is at rest for good (true speed < 0.06 deg/s to the end of 1.5 s)
//                with no motion back past 0.05 deg (no flapping); velocity reversals
//                faster than 0.1 rad/s are counted and printed;
//   drift        every joint free, no hand, 10 s at five poses: the largest |q - q0|, deg;
//   limit        joint j from 20 deg before its upper soft limit, pushed with 2 x its true
//                Coulomb torque: the largest excursion past the soft limit (deg, negative:
//                stopped before it), the peak speed, and whether the cycle faulted.
// The robust law as shipped is asserted against the targets; k = 1.0, the paper's law
// (delta = eps = 0, sigmoid on J2, J3, J5, no release damping, no wall) with k = 0.9 and
// 1.0, and friction compensation off are measured and printed for comparison.
#include "cycle_rig.hpp"
#include "model/rnea.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

namespace ff::daemon {
namespace {

using namespace std::chrono_literals;
constexpr double kDt = 1e-3;
constexpr double kDeg = 3.14159265358979323846 / 180.0;

// Lockstep drives on the plant (as tests/daemon/plant_drive_io.hpp) plus a brake that stays
// engaged on chosen joints while the drives are enabled ("other joints braked").
class BrakedDriveIo : public DriveIo {
 public:
  BrakedDriveIo(model::PlantSim& plant) : plant_(plant) {
    for (int j = 0; j < plant_.truth().joints(); ++j) plant_.set_brake(j, true);
  }
  int joints() const noexcept override { return plant_.truth().joints(); }
  DriveIoStatus read(std::array<JointActual, kJ>& out, std::int64_t) noexcept override {
    const model::PlantMeasurement m = plant_.measure();
    for (int j = 0; j < joints(); ++j) {
      JointActual& a = out[j];
      a.fresh = true;
      a.missed = 0;
      a.q_rad = m.q_rad[j];
      a.dq_rad_s = m.dq_rad_s[j];
      a.current_A = m.current_A[j];
      a.temp_C = m.temperature_C[j];
      a.temp_valid = true;
      a.enabled = enabled_cycles_[j] >= 3;
      a.state = a.enabled ? 5 : 1;
    }
    return {};
  }
  DriveIoStatus write(const std::array<double, kJ>& tau_Nm, PowerRequest power) noexcept override {
    for (int j = 0; j < joints(); ++j) {
      enabled_cycles_[j] = power == PowerRequest::enable ? enabled_cycles_[j] + 1 : 0;
      const bool on = enabled_cycles_[j] >= 3;
      plant_.set_brake(j, !on || braked_[j]);
      plant_.set_torque_command(j, on ? tau_Nm[j] : 0.0);
    }
    plant_.step(1ms);
    return {};
  }
  bool pop_event(DriveEvent&) noexcept override { return false; }
  void brake_all_but(int free_joint) {
    for (int j = 0; j < joints(); ++j) braked_[j] = free_joint >= 0 && j != free_joint;
  }

 private:
  model::PlantSim& plant_;
  std::array<int, kJ> enabled_cycles_{};
  std::array<bool, kJ> braked_{};
};

enum class Law { robust, paper, off, no_table };  // no_table: the robot file without friction table (fc = 0)
struct Variant {
  const char* name;
  Law law;
  double k;
};
constexpr Variant kShipped{"robust k=0.9", Law::robust, 0.9};

struct TeachRig : testing::BasicCycleRig<BrakedDriveIo> {
  int tick = 0;
  int n = 0;

  TeachRig(double friction_scale, const Variant& v, const model::VecJ& q0) {
    config::PlantDescription p = testing::load_plant("demo.yaml");
    for (auto& j : p.truth.joints)  // what the plant file's friction_scale does
      for (auto& s : j.friction.sets) {
        s.fc *= friction_scale;
        s.fv *= friction_scale;
        s.fb *= friction_scale;
        s.ft *= friction_scale;
      }
    if (v.law == Law::paper) {  // paper 000 III as it was: the robust law with delta = eps = 0
      const model::StaticFrictionMethod paper[] = {model::StaticFrictionMethod::dither, model::StaticFrictionMethod::sigmoid,
                                                   model::StaticFrictionMethod::sigmoid, model::StaticFrictionMethod::dither,
                                                   model::StaticFrictionMethod::sigmoid, model::StaticFrictionMethod::dither};
      for (std::size_t j = 0; j < p.model.joints.size(); ++j) {
        auto& c = p.model.joints[j].compensation;
        c.friction_uncertainty = 0.0;
        c.wall_zone_rad = 0.0;
        c.static_friction = paper[j];
      }
      p.model.compensation.passivity_margin = 0.0;
      p.model.compensation.release_stop_time_s = 0.0;
      p.model.compensation.overspeed_time_constant_s = 1e9;  // the configured damping alone
    }
    if (v.law == Law::no_table)  // as bench_teach's "compensation off": every friction set zero
      for (auto& j : p.model.joints)
        for (auto& s : j.friction.sets) s.fc = s.fv = s.fb = s.ft = 0.0;
    start(p, q0);
    n = model->joints();
    run(5);
    EXPECT_TRUE(mode(Mode::hold).ok);
    run(300);
    Command c;
    c.kind = CommandKind::set_k;
    c.value = v.law == Law::off ? 1e-9 : v.k;
    EXPECT_TRUE(send(c).ok);
    if (v.law == Law::off) {
      c.kind = CommandKind::set_static_friction;
      c.joint = -1;
      c.ivalue = static_cast<int>(model::StaticFrictionMethod::sign);
      EXPECT_TRUE(send(c).ok);
    }
    keepalive();
    const CommandReply teach = teach_as_ffctl([this] { run(50); });
    EXPECT_TRUE(teach.ok) << teach.reason;
  }
  void before_cycle() override {
    if (tick++ % 20 == 0) keepalive();
  }
  void after_cycle() override { drain(); }
  void run(int cycles) {
    for (int i = 0; i < cycles; ++i) step();
  }
  CommandReply mode(Mode m) { return set_mode(m); }
  void push(int j, double tau_Nm) {
    model::VecJ t = model::VecJ::Zero(n);
    t[j] = tau_Nm;
    plant->set_external_torque(t);
  }
  // The true Coulomb torque (the plant's breakaway torque: no Stribeck in the demo truth).
  double fc_true(int j) const { return plant->breakaway_Nm(j); }
  double inertia(int j) const {
    model::Workspace ws(*truth);
    model::mass_matrix(*truth, ws, plant->state().q_rad);
    return ws.M(j, j);
  }
};

model::VecJ base_pose() {
  model::VecJ q = model::VecJ::Zero(6);
  q[1] = 0.3;  // as tests/daemon/cycle_test.cpp: J2 forward, gravity on J2 and J3
  return q;
}

struct DragResult {
  double ratio = -1, lurch_deg_s = 0;
};
constexpr double kBreakaway_deg = 0.01;
DragResult measure_drag(double fs, const Variant& v, int j, double ramp_per_s = 0.01) {
  TeachRig rig(fs, v, base_pose());
  rig.io->brake_all_but(j);
  rig.run(300);
  const double q0 = rig.q(j), fc = rig.fc_true(j), rate = ramp_per_s * fc;  // Nm/s
  DragResult r;
  double tau = 0.0, tau_at_rest = 0.0;
  int after = -1;
  for (int c = 0; c < 200'000 && after < 1000; ++c) {
    if (after < 0) tau = rate * c * kDt;
    rig.push(j, tau);
    rig.step();
    r.lurch_deg_s = std::max(r.lurch_deg_s, std::abs(rig.dq(j)) / kDeg);
    if (after >= 0) ++after;
    // Breakaway: the push of the last cycle the joint was still at its start (kBreakaway_deg)
    // on its way to moving 0.5 deg; the inertia's delay between the two is not drag.
    if (after < 0 && std::abs(rig.q(j) - q0) <= kBreakaway_deg * kDeg) tau_at_rest = tau;
    if (after < 0 && std::abs(rig.q(j) - q0) > 0.5 * kDeg) {
      r.ratio = tau_at_rest / fc;
      after = 0;
    }
    if (tau > 1.5 * fc) break;
  }
  return r;
}

struct StopResult {
  double stop_s = -1, reversals = 0, coast_deg = 0, released_deg_s = 0;
};
StopResult measure_stop(double fs, const Variant& v, int j) {
  TeachRig rig(fs, v, base_pose());
  rig.io->brake_all_but(j);
  rig.run(200);
  const double v_t = 30 * kDeg, fc = rig.fc_true(j), M = rig.inertia(j);
  // A hand that regulates the speed (PI, its own bandwidth well below the cycle's).
  const double Kp = M / 0.02, Ki = Kp / 0.05;
  double integ = 0.0;
  int settled = 0;
  for (int c = 0; c < 4000 && settled < 100; ++c) {
    const double e = v_t - rig.dq(j);
    integ = std::clamp(integ + Ki * e * kDt, 0.0, 6.0 * fc);  // past the TCP limit's damping too
    rig.push(j, std::clamp(Kp * e + integ, 0.0, 6.0 * fc));
    rig.step();
    settled = std::abs(rig.dq(j) - v_t) < 1.0 * kDeg ? settled + 1 : 0;
  }
  StopResult r;
  r.released_deg_s = rig.dq(j) / kDeg;
  rig.push(j, 0.0);
  const double q_rel = rig.q(j);
  int last_moving = -1;
  double prev_v = rig.dq(j);
  for (int c = 0; c < 1500; ++c) {
    rig.step();
    const double vj = rig.dq(j);
    if (std::abs(vj) >= 1e-3) last_moving = c;
    // A reversal faster than the plant's stick window (1e3 x stick_velocity = 0.1 rad/s):
    // slower ones are PlantSim's Karnopp integration on a joint that decelerates by more
    // than 0.1 rad/s per substep (J6 at +15 %: 2700 rad/s^2), not the law.
    if (vj * prev_v < 0.0 && std::abs(vj) > 0.1) ++r.reversals;
    if (vj != 0.0) prev_v = vj;
  }
  r.coast_deg = (rig.q(j) - q_rel) / kDeg;
  r.stop_s = last_moving < 1499 ? (last_moving + 1) * kDt : -1.0;  // -1: still moving at 1.5 s
  return r;
}

std::array<model::VecJ, 5> five_poses() {
  std::array<model::VecJ, 5> p;
  const double v[5][6] = {{0, 0.3, 0, 0, 0, 0},
                          {0.5, -0.3, -0.8, 0.5, 0.6, 0},
                          {-1.0, 0.8, 0.3, -1.0, -0.8, 1.0},
                          {1.5, 1.2, -1.5, 1.5, 1.2, -2.0},
                          {0, -0.6, 0.6, 0, -1.5, 3.0}};
  for (int i = 0; i < 5; ++i) p[i] = Eigen::Map<const Eigen::Matrix<double, 6, 1>>(v[i]);
  return p;
}

double measure_drift_deg(double fs, const Variant& v, const model::VecJ& q0, double seconds) {
  TeachRig rig(fs, v, q0);
  const model::VecJ start = rig.plant->state().q_rad;
  double worst = 0.0;
  for (int c = 0; c < static_cast<int>(seconds / kDt); ++c) {
    rig.step();
    worst = std::max(worst, (rig.plant->state().q_rad - start).cwiseAbs().maxCoeff());
  }
  EXPECT_EQ(rig.cycle->mode(), Mode::teach);
  return worst / kDeg;
}

struct LimitResult {
  double overshoot_deg = -99, peak_deg_s = 0;
  bool faulted = false;
};
LimitResult measure_limit(double fs, const Variant& v, int j) {
  model::VecJ q0 = base_pose();
  // Models are the same for every case: read the limit from a throw-away load.
  const double q_max = [&] {
    TeachRig probe(fs, v, base_pose());
    return probe.model->joint(j).pos_max_rad;
  }();
  q0[j] = q_max - 20 * kDeg;
  TeachRig rig(fs, v, q0);
  rig.io->brake_all_but(j);
  rig.run(100);
  const double fc = rig.fc_true(j);
  LimitResult r;
  for (int c = 0; c < 4000; ++c) {
    rig.push(j, 2.0 * fc);
    rig.step();
    r.overshoot_deg = std::max(r.overshoot_deg, (rig.q(j) - q_max) / kDeg);
    r.peak_deg_s = std::max(r.peak_deg_s, std::abs(rig.dq(j)) / kDeg);
    if (rig.cycle->mode() == Mode::fault) {
      r.faulted = true;
      break;
    }
  }
  return r;
}

// A firm push ramped in over 1 s (a hand does not step) to 1 x the true Coulomb torque,
// held 1 s: the peak speed, deg/s.
double measure_speed_limit(double fs, const Variant& v, int j) {
  TeachRig rig(fs, v, base_pose());
  rig.io->brake_all_but(j);
  rig.run(100);
  const double fc = rig.fc_true(j);
  double peak = 0.0;
  for (int c = 0; c < 2000; ++c) {
    rig.push(j, fc * std::min(c * kDt, 1.0));
    rig.step();
    peak = std::max(peak, std::abs(rig.dq(j)) / kDeg);
  }
  return peak;
}

constexpr double kScales[] = {0.85, 0.9, 1.0, 1.1, 1.15};

TEST(TeachQuality, shipped_law_meets_the_targets_at_every_friction_scale) {
  std::printf("law: %s (demo plant, in-process; docs/teaching.md section 4)\n", kShipped.name);
  for (double fs : kScales) {
    for (int j = 0; j < 6; ++j) {
      const DragResult d = measure_drag(fs, kShipped, j);
      const StopResult s = measure_stop(fs, kShipped, j);
      const LimitResult l = measure_limit(fs, kShipped, j);
      const double speed = measure_speed_limit(fs, kShipped, j);
      std::printf("scale %.2f j%d: drag_ratio %.3f lurch_peak_deg_s %.1f | released at %.1f deg/s: stop_s %.3f "
                  "reversals %.0f coast_deg %.2f | limit_overshoot_deg %.2f (2 fc push, peak %.1f deg/s)%s | "
                  "1 fc push peak_deg_s %.1f\n",
                  fs, j + 1, d.ratio, d.lurch_deg_s, s.released_deg_s, s.stop_s, s.reversals, s.coast_deg,
                  l.overshoot_deg, l.peak_deg_s, l.faulted ? " FAULT" : "", speed);
      EXPECT_GT(d.ratio, 0.0) << "j" << j + 1 << " never moved";
      EXPECT_LE(d.ratio, fs > 1.0 ? 0.30 : 0.20) << "scale " << fs << " j" << j + 1;
      EXPECT_LE(d.lurch_deg_s, 1.1 * 30.0) << "scale " << fs << " j" << j + 1;
      // J1, J2: the TCP limit (250 mm/s) and the over-speed damping from 0.8 v_lim hold
      // them below 30 deg/s even against the hand's 6 fc; released from what it reached.
      EXPECT_GT(s.released_deg_s, 25.0) << "the hand did not reach teach speed";
      EXPECT_GE(s.stop_s, 0.0) << "still moving: scale " << fs << " j" << j + 1;
      EXPECT_LE(s.stop_s, 0.5) << "scale " << fs << " j" << j + 1;
      // Flapping (paper III.B: the joint keeps moving after the drag) is excluded by the stop
      // time (at rest to the end of the window) and no motion back; reversals are printed:
      // J6 at +15 % bounces for a few ms (0.01 deg) in PlantSim's Karnopp step, whose stick
      // window (0.1 rad/s) is below J6's 0.7 rad/s of deceleration per substep.
      EXPECT_GT(s.coast_deg, -0.05) << "moved back after the release: scale " << fs << " j" << j + 1;
      EXPECT_LE(l.overshoot_deg, 0.5) << "scale " << fs << " j" << j + 1;
      EXPECT_FALSE(l.faulted) << "scale " << fs << " j" << j + 1;
      // The speed limit on every joint (the armature gives the wrist joints the inertia the
      // capped damping needs, docs/teaching.md section 3).
      EXPECT_LE(speed, 1.1 * 30.0) << "scale " << fs << " j" << j + 1;
    }
  }
}

TEST(TeachQuality, shipped_law_never_moves_a_joint_without_a_hand) {
  const auto poses = five_poses();
  for (double fs : {0.85, 1.0, 1.15}) {
    for (int p = 0; p < 5; ++p) {
      const double drift = measure_drift_deg(fs, kShipped, poses[p], 10.0);
      std::printf("scale %.2f pose%d: fall_drift_deg %.4f (10 s, no hand)\n", fs, p + 1, drift);
      EXPECT_LT(drift, 0.2) << "scale " << fs << " pose " << p + 1;
    }
  }
}

// What each choice buys: the same figures for k = 1.0 (capped by the guarantee), the
// paper's law with k = 0.9 and 1.0, and friction compensation off, at every friction
// scales -15 %, nominal, +15 % (drag ramp 5 %/s: these laws need up to 1 x fc). Printed for
// the record; asserted only where the comparison is the point.
constexpr double kComparisonScales[] = {0.85, 1.0, 1.15};
void print_variant(const Variant& v, double fs) {
  for (int j = 0; j < 6; ++j) {
    const DragResult d = measure_drag(fs, v, j, 0.05);  // 5 %/s: these laws need up to 1 fc
    const StopResult s = measure_stop(fs, v, j);
    const LimitResult l = measure_limit(fs, v, j);
    std::printf("%s scale %.2f j%d: drag_ratio %.3f lurch_peak_deg_s %.1f | released at %.1f deg/s: stop_s %.3f "
                "reversals %.0f coast_deg %.2f | limit_overshoot_deg %.2f%s\n",
                v.name, fs, j + 1, d.ratio, d.lurch_deg_s, s.released_deg_s, s.stop_s, s.reversals, s.coast_deg,
                l.overshoot_deg, l.faulted ? " FAULT" : "");
  }
  const auto poses = five_poses();
  for (int p = 0; p < 5; ++p)
    std::printf("%s scale %.2f pose%d: fall_drift_deg %.3f\n", v.name, fs, p + 1, measure_drift_deg(fs, v, poses[p], 10.0));
}

TEST(TeachQuality, comparison_k_1) {
  for (double fs : kComparisonScales) print_variant({"robust k=1.0", Law::robust, 1.0}, fs);
}
TEST(TeachQuality, comparison_paper_law_k_09) {
  for (double fs : kComparisonScales) print_variant({"paper k=0.9", Law::paper, 0.9}, fs);
}
TEST(TeachQuality, comparison_paper_law_k_1) {
  for (double fs : kComparisonScales) print_variant({"paper k=1.0", Law::paper, 1.0}, fs);
}
TEST(TeachQuality, comparison_friction_compensation_off) {
  for (double fs : kComparisonScales) print_variant({"comp off", Law::off, 0.0}, fs);
}

// A robot file without a friction table: no friction compensation, and before the wall's
// floor (kWallPeakFraction of the peak torque, docs/teaching.md section 3) no wall either;
// the 2 x Coulomb push must still stop within 0.5 deg of the soft limit, without a fault.
TEST(TeachQuality, without_a_friction_table_the_wall_still_stops_a_push_at_the_soft_limit) {
  const Variant v{"no friction table", Law::no_table, 0.9};
  for (int j = 0; j < 6; ++j) {
    const LimitResult l = measure_limit(1.0, v, j);
    std::printf("no friction table j%d: limit_overshoot_deg %.2f (2 fc push, peak %.1f deg/s)%s\n", j + 1, l.overshoot_deg,
                l.peak_deg_s, l.faulted ? " FAULT" : "");
    EXPECT_LE(l.overshoot_deg, 0.5) << "j" << j + 1;
    EXPECT_FALSE(l.faulted) << "j" << j + 1;
  }
}

// The failure case, asserted: at -10 % friction the paper's k = 0.9 compensates all
// of it and a released J3 does not stop within 0.5 s, the robust law's does.
TEST(TeachQuality, paper_law_coasts_at_minus_10_percent_and_the_robust_law_stops) {
  const StopResult paper = measure_stop(0.9, {"paper k=0.9", Law::paper, 0.9}, 2);
  const StopResult robust = measure_stop(0.9, kShipped, 2);
  std::printf("J3 at -10 %%: paper k=0.9 stop_s %.3f coast %.1f deg; robust stop_s %.3f coast %.2f deg\n", paper.stop_s,
              paper.coast_deg, robust.stop_s, robust.coast_deg);
  EXPECT_TRUE(paper.stop_s < 0.0 || paper.stop_s > 0.5);
  EXPECT_GT(robust.stop_s, 0.0);
  EXPECT_LE(robust.stop_s, 0.5);
}

}  // namespace
}  // namespace ff::daemon
