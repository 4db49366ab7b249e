#include "model/plant.hpp"

#include "model/kinematics.hpp"
#include "model/rnea.hpp"

#include <algorithm>
#include <cmath>

namespace ff::model {
namespace {
constexpr double kTwoPi = 6.28318530717958647692;
double quantise(double x, double quantum) noexcept {
  return quantum > 0.0 ? quantum * std::round(x / quantum) : x;
}
}  // namespace

PlantSim::PlantSim(const Model& truth, const PlantOptions& options)
    : truth_(truth), options_(options), ws_(truth), rng_(options.seed) {
  const int n = truth_.joints();
  s_.q_rad = VecJ::Zero(n);
  s_.dq_rad_s = VecJ::Zero(n);
  s_.ddq_rad_s2 = VecJ::Zero(n);
  s_.current_A = VecJ::Zero(n);
  s_.tau_motor_Nm = VecJ::Zero(n);
  s_.tau_friction_Nm = VecJ::Zero(n);
  s_.tau_ext_Nm = VecJ::Zero(n);
  s_.temperature_C = VecJ::Constant(n, options_.initial_temperature_C);
  current_cmd_A_ = VecJ::Zero(n);
  tau_ext_joint_ = VecJ::Zero(n);
  for (int j = 0; j < n; ++j) {
    s_.stuck[j] = true;
    if (options_.joint[j].breakaway_Nm >= 0.0) {
      breakaway_[j] = options_.joint[j].breakaway_Nm;
    } else {
      EffectInput in;
      in.dq_rad_s = 1e-6;
      in.temp_C = options_.initial_temperature_C;
      breakaway_[j] = std::abs(truth_.friction(j).torque_Nm(in, {}));
    }
  }
}

void PlantSim::set_current_command(int joint, double current_A) noexcept {
  const double peak = truth_.joint(joint).peak_current_A;
  current_cmd_A_[joint] = std::clamp(current_A, -peak, peak);
}

void PlantSim::set_torque_command(int joint, double tau_Nm) noexcept {
  set_current_command(joint, tau_Nm / truth_.joint(joint).kt_joint_Nm_per_A);
}

void PlantSim::set_brake(int joint, bool engaged) noexcept { brake_[joint] = engaged; }
void PlantSim::set_external_torque(const VecJ& tau_Nm) noexcept { tau_ext_joint_ = tau_Nm; }
void PlantSim::set_external_wrench(const Eigen::Matrix<double, 6, 1>& w) noexcept { wrench_ = w; }

void PlantSim::reset(const VecJ& q_rad) noexcept {
  s_.q_rad = q_rad;
  s_.dq_rad_s.setZero();
  s_.ddq_rad_s2.setZero();
  for (int j = 0; j < truth_.joints(); ++j) {
    s_.stuck[j] = true;
    effect_state_[j].fill(0.0);
  }
}

void PlantSim::step(std::chrono::nanoseconds period) noexcept {
  const auto needed = static_cast<int>((period + kMaxSubstep - std::chrono::nanoseconds(1)) / kMaxSubstep);
  const int k = std::max({options_.substeps, needed, 1});
  const double h = std::chrono::duration<double>(period).count() / k;
  for (int i = 0; i < k; ++i) substep(h);
}

void PlantSim::substep(double h) noexcept {
  const int n = truth_.joints();
  // Current loop and motor torque.
  for (int j = 0; j < n; ++j) {
    const double a = 1.0 - std::exp(-kTwoPi * options_.joint[j].current_bandwidth_Hz * h);
    s_.current_A[j] += a * (current_cmd_A_[j] - s_.current_A[j]);
    s_.tau_motor_Nm[j] = truth_.friction(j).kt_effective_Nm_per_A() * s_.current_A[j];
  }
  // External torque: joint torques + flange wrench + hand spring at the TCP.
  forward_kinematics(truth_, ws_, s_.q_rad);
  s_.tau_ext_Nm = tau_ext_joint_;
  if (wrench_.squaredNorm() > 0.0) {
    Mat6J J;
    jacobian_at(truth_, ws_, ws_.base_T_flange.translation(), n - 1, J);
    s_.tau_ext_Nm += J.transpose() * wrench_;
  }
  if (hand_.active) {
    jacobian_tcp(truth_, ws_);
    const Eigen::Vector3d v = ws_.J.topRows<3>() * s_.dq_rad_s;
    Eigen::Vector3d F = hand_.stiffness_N_per_m * (hand_.target_m - ws_.base_T_tcp.translation()) -
                        hand_.damping_N_s_per_m * v;
    if (F.norm() > hand_.max_force_N) F *= hand_.max_force_N / F.norm();
    s_.tau_ext_Nm += ws_.J.topRows<3>().transpose() * F;
  }
  // Rigid-body terms h = C dq + G and the friction of moving joints.
  coriolis_torque(truth_, ws_, s_.q_rad, s_.dq_rad_s);
  VecJ bias = ws_.tau;
  gravity_torque(truth_, ws_, s_.q_rad);
  bias += ws_.tau;
  VecJ b(n);  // M ddq = b for free joints
  for (int j = 0; j < n; ++j) {
    EffectInput in;
    in.q_rad = s_.q_rad[j];
    in.dq_rad_s = s_.dq_rad_s[j];
    in.ddq_rad_s2 = s_.ddq_rad_s2[j];
    in.temp_C = s_.temperature_C[j];
    in.load_Nm = bias[j];
    const std::span<const double> st(effect_state_[j].data(), truth_.friction(j).effect_count());
    s_.tau_friction_Nm[j] = s_.stuck[j] ? 0.0 : truth_.friction(j).torque_Nm(in, st);
    b[j] = s_.tau_motor_Nm[j] + s_.tau_ext_Nm[j] - bias[j] - s_.tau_friction_Nm[j];
  }
  mass_matrix(truth_, ws_, s_.q_rad);
  const MatJ M = ws_.M;

  // Karnopp: solve with the stuck joints held; release those whose holding torque exceeds
  // breakaway (two passes settle the usual case of one joint breaking free).
  VecJ ddq = VecJ::Zero(n);
  for (int pass = 0; pass < 3; ++pass) {
    std::array<int, kMaxJoints> free_idx{};
    int nf = 0;
    for (int j = 0; j < n; ++j)
      if (!s_.stuck[j]) free_idx[nf++] = j;
    ddq.setZero();
    if (nf > 0) {
      MatJ Mff(nf, nf);
      VecJ bf(nf);
      for (int a = 0; a < nf; ++a) {
        bf[a] = b[free_idx[a]];
        for (int c = 0; c < nf; ++c) Mff(a, c) = M(free_idx[a], free_idx[c]);
      }
      ws_.llt.compute(Mff);
      ws_.llt.solveInPlace(bf);
      for (int a = 0; a < nf; ++a) ddq[free_idx[a]] = bf[a];
    }
    bool released = false;
    for (int j = 0; j < n; ++j) {
      if (!s_.stuck[j] || brake_[j]) continue;
      // Torque the static friction must supply to keep joint j at rest.
      const double hold = b[j] - M.row(j).dot(ddq);
      if (std::abs(hold) > breakaway_[j]) {
        s_.stuck[j] = false;
        released = true;
        // Breaking free: kinetic friction acts against the pending motion.
        EffectInput in;
        in.q_rad = s_.q_rad[j];
        in.dq_rad_s = 1e-6 * sign_of(hold);
        in.temp_C = s_.temperature_C[j];
        s_.tau_friction_Nm[j] = truth_.friction(j).torque_Nm(in, {});
        b[j] -= s_.tau_friction_Nm[j];
      }
    }
    if (!released) break;
  }
  for (int j = 0; j < n; ++j)
    if (brake_[j]) s_.stuck[j] = true;

  // Semi-implicit Euler; a velocity reversal within the step ends in sticking.
  for (int j = 0; j < n; ++j) {
    const double v_old = s_.dq_rad_s[j];
    double v_new = s_.stuck[j] ? 0.0 : v_old + h * ddq[j];
    if (!s_.stuck[j] && v_old != 0.0 && v_new * v_old <= 0.0 && std::abs(v_new) < 1e3 * options_.stick_velocity_rad_s) {
      v_new = 0.0;
      s_.stuck[j] = true;
    }
    s_.ddq_rad_s2[j] = s_.stuck[j] ? 0.0 : ddq[j];
    s_.dq_rad_s[j] = v_new;
    s_.q_rad[j] += h * v_new;
    EffectInput in;
    in.q_rad = s_.q_rad[j];
    in.dq_rad_s = v_new;
    in.temp_C = s_.temperature_C[j];
    truth_.friction(j).advance_states(in, std::span<double>(effect_state_[j].data(), truth_.friction(j).effect_count()), h);
    // Temperature: copper loss + friction loss, cooling to ambient.
    const PlantJointOptions& jo = options_.joint[j];
    const double I = s_.current_A[j];
    const double P = jo.winding_resistance_ohm * I * I + std::abs(s_.tau_friction_Nm[j] * v_new);
    s_.temperature_C[j] += h * (P - (s_.temperature_C[j] - options_.ambient_C) / jo.thermal_resistance_K_per_W) /
                           jo.thermal_capacity_J_per_K;
  }
  s_.t_s += h;
}

PlantMeasurement PlantSim::measure() noexcept {
  const int n = truth_.joints();
  PlantMeasurement m;
  m.q_rad.resize(n);
  m.dq_rad_s.resize(n);
  m.current_A.resize(n);
  m.temperature_C = s_.temperature_C;
  for (int j = 0; j < n; ++j) {
    const PlantJointOptions& jo = options_.joint[j];
    m.q_rad[j] = quantise(s_.q_rad[j], jo.encoder_quantum_rad);
    m.dq_rad_s[j] = s_.dq_rad_s[j] + jo.velocity_noise_rad_s * normal_(rng_);
    const double i = s_.current_A[j] + truth_.friction(j).current_offset_A() + jo.current_noise_A * normal_(rng_);
    m.current_A[j] = quantise(i, jo.current_quantum_A);
  }
  return m;
}

}  // namespace ff::model
