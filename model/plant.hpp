// The plant simulation: the "true" arm behind the drives, stepped by a fixed period.
// ffsim wraps it with CiA 402 drives; the model lab's tests run it in-process. Written once.
//
//  - rigid-body forward dynamics of the truth model (model/rnea.hpp), semi-implicit Euler
//    over `substeps` per period, and never a substep longer than kMaxSubstep (the explicit
//    friction and coupling terms diverge at a few ms: a 20 ms period once gave NaN);
//  - true friction from the effects library (the truth may hold effects the controller's
//    model lacks), stateful effects (Dahl, LuGre) advanced every substep;
//  - stiction (Karnopp): a joint at rest stays stuck while the torque needed to hold it is
//    below its breakaway torque (the friction at creeping speed, Stribeck included, or a
//    configured value); a moving joint whose velocity would reverse within a substep
//    sticks; stuck joints are held by solving the dynamics with them constrained;
//  - brakes: a braked joint is stuck with unlimited breakaway;
//  - a current loop of finite bandwidth (first order), saturation at the peak current;
//  - motor torque tau_m = Kt_true I (the truth's torque_constant effect), measured current
//    I + i0 + noise, quantised (current_offset effect, sensor noise);
//  - encoder quantisation of the position, noise on the velocity;
//  - joint temperature: C dT/dt = R I^2 + |tau_f v| - (T - T_ambient) / R_th;
//  - external torques: joint torques, a wrench at the flange, or a spring pulling the
//    TCP towards a target point (a hand).
// Sign conventions: q coordinates everywhere; the external torque tau_e is applied by the
// environment, so M ddq + C dq + G = tau_m + tau_e - tau_f (paper 000 eq. 1 with the
// external torque on the load side; thesis 001 eq. 3.1 convention).
#pragma once

#include "model/robot_model.hpp"

#include <chrono>
#include <random>

namespace ff::model {

struct PlantJointOptions {
  double breakaway_Nm = -1.0;            // < 0: from the friction model at creeping speed
  double encoder_quantum_rad = 0.0;      // 0: no quantisation
  double current_noise_A = 0.0;          // standard deviation
  double current_quantum_A = 0.0;
  double velocity_noise_rad_s = 0.0;
  double current_bandwidth_Hz = 1000.0;  // current loop, first order
  double winding_resistance_ohm = 1.0;
  double thermal_capacity_J_per_K = 3000.0;
  double thermal_resistance_K_per_W = 0.4;
};

// Longest integration substep: longer periods are split further (stable, and a 20 ms step
// then moves the arm as twenty 1 ms steps do).
inline constexpr std::chrono::nanoseconds kMaxSubstep{250'000};

struct PlantOptions {
  int substeps = 4;
  double ambient_C = 25.0;
  double initial_temperature_C = 25.0;
  std::uint64_t seed = 1;
  double stick_velocity_rad_s = 1e-4;  // below this a reversing joint sticks
  std::array<PlantJointOptions, kMaxJoints> joint{};
};

struct HandSpring {
  bool active = false;
  Eigen::Vector3d target_m = Eigen::Vector3d::Zero();  // TCP target in the base frame
  double stiffness_N_per_m = 0.0;
  double damping_N_s_per_m = 0.0;
  double max_force_N = 200.0;
};

struct PlantState {
  VecJ q_rad, dq_rad_s, ddq_rad_s2;
  VecJ current_A;       // true motor current (after the current loop)
  VecJ tau_motor_Nm, tau_friction_Nm, tau_ext_Nm;
  VecJ temperature_C;
  std::array<bool, kMaxJoints> stuck{};
  double t_s = 0.0;
};

struct PlantMeasurement {
  VecJ q_rad, dq_rad_s, current_A, temperature_C;
};

class PlantSim {
 public:
  // Not RT. `truth` is the real arm (its friction includes every true effect).
  PlantSim(const Model& truth, const PlantOptions& options);

  // Inputs (held until changed).
  void set_current_command(int joint, double current_A) noexcept;
  // Torque command converted with the nominal (configured) Kt, as a drive would.
  void set_torque_command(int joint, double tau_Nm) noexcept;
  void set_brake(int joint, bool engaged) noexcept;
  void set_external_torque(const VecJ& tau_Nm) noexcept;
  void set_external_wrench(const Eigen::Matrix<double, 6, 1>& force_torque_base) noexcept;
  void set_hand(const HandSpring& hand) noexcept { hand_ = hand; }
  void set_ambient(double temp_C) noexcept { options_.ambient_C = temp_C; }
  void reset(const VecJ& q_rad) noexcept;

  void step(std::chrono::nanoseconds period) noexcept;

  const PlantState& state() const noexcept { return s_; }
  // Sensor readings of the current state (noise drawn at each call).
  PlantMeasurement measure() noexcept;
  const Model& truth() const noexcept { return truth_; }
  double breakaway_Nm(int joint) const noexcept { return breakaway_[joint]; }

 private:
  void substep(double h) noexcept;

  Model truth_;
  PlantOptions options_;
  Workspace ws_;
  PlantState s_;
  VecJ current_cmd_A_;
  VecJ tau_ext_joint_;
  Eigen::Matrix<double, 6, 1> wrench_ = Eigen::Matrix<double, 6, 1>::Zero();
  HandSpring hand_;
  std::array<bool, kMaxJoints> brake_{};
  std::array<double, kMaxJoints> breakaway_{};
  std::array<std::array<double, kMaxEffectsPerJoint>, kMaxJoints> effect_state_{};
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
};

}  // namespace ff::model
