// The immutable robot model the cycle uses, built once from a validated RobotDescription,
// and the per-thread Workspace every hot function writes into (Pinocchio's model/data
// split, STYLE.md). Fixed-maximum-size Eigen types: nothing here allocates after build().
//
// Coordinates. Joint positions `q` are what the drives and logs report (paper 000 calls
// them pos). The modified-DH angle is theta = theta_offset + direction * q (Table III:
// theta_i = offset - pos_i, direction = -1), so dtheta = direction * dq and a torque about
// q is direction times the torque about theta. Every public function takes and returns
// q-coordinates; theta exists only inside kinematics and RNEA.
//
// Frames (defined once): base_T_i is link frame i (Craig's frame i, attached after joint
// i) in the base frame; base_T_flange = base_T_n * last_T_flange; base_T_tcp = base_T_flange
// * flange_T_tcp. Link COMs and inertias are in link frame i; the payload's in the flange.
#pragma once

#include "model/effects.hpp"
#include "model/robot_description.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <optional>
#include <string>

namespace ff::model {

using VecJ = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxJoints, 1>;
using MatJ = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxJoints, kMaxJoints>;
using Mat6J = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, kMaxJoints>;
using Mat3J = Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxJoints>;

struct JointModel {
  // {i-1}_T_{i}(theta) = [parent_R_fixed * RotZ(theta), parent_p]  (eq. 4-6; RotZ and
  // TransZ(d) commute, so the fixed part is RotX(alpha) TransX(a) TransZ(d)).
  Eigen::Matrix3d parent_R_fixed = Eigen::Matrix3d::Identity();
  Eigen::Vector3d parent_p = Eigen::Vector3d::Zero();
  double theta_offset_rad = 0.0;
  double direction = 1.0;
  double pos_min_rad = 0.0, pos_max_rad = 0.0, speed_max_rad_s = 0.0;
  double kt_joint_Nm_per_A = 1.0, rated_current_A = 1.0, peak_current_A = 1.0;
  // Reflected rotor inertia (armature) I_a = J_rotor N^2 (docs/physics.md, "Armature"): it
  // adds I_a ddq to the joint's torque and I_a to M_jj, and nothing to gravity or C dq.
  double armature_kg_m2 = 0.0;
  TemperatureSource temperature_source = TemperatureSource::none;
  double fixed_temperature_C = 25.0;
};

struct LinkInertia {
  double mass_kg = 0.0;
  Eigen::Vector3d com_m = Eigen::Vector3d::Zero();            // in link frame
  Eigen::Matrix3d inertia_com_kg_m2 = Eigen::Matrix3d::Zero();  // about the COM
  Eigen::Vector3d first_moment = Eigen::Vector3d::Zero();       // mass_kg * com_m (derived)
};

class Model {
 public:
  // Validates what the config loader cannot (e.g. joint count) and resolves everything.
  // Not RT. Returns nullopt and sets *error on failure.
  static std::optional<Model> build(const RobotDescription& d, std::string* error);

  int joints() const noexcept { return n_; }
  const std::string& name() const noexcept { return name_; }
  const JointModel& joint(int i) const noexcept { return joints_[static_cast<size_t>(i)]; }
  // Link inertia as used by the dynamics: the last link includes the payload.
  const LinkInertia& link(int i) const noexcept { return links_[static_cast<size_t>(i)]; }
  const LinkInertia& link_without_payload(int i) const noexcept {
    return bare_links_[static_cast<size_t>(i)];
  }
  const JointFriction& friction(int i) const noexcept { return friction_[static_cast<size_t>(i)]; }
  const JointCompensation& compensation(int i) const noexcept {
    return joint_comp_[static_cast<size_t>(i)];
  }
  const CompensationSettings& compensation() const noexcept { return comp_; }
  const ContactSettings& contact() const noexcept { return contact_; }
  const Eigen::Vector3d& gravity() const noexcept { return gravity_; }
  const Eigen::Isometry3d& last_T_flange() const noexcept { return last_T_flange_; }
  const Eigen::Isometry3d& flange_T_tcp() const noexcept { return flange_T_tcp_; }
  const PayloadDescription& payload() const noexcept { return payload_; }
  double total_mass_kg() const noexcept;

  // Not RT: replaces the flange payload (merged into the last link by parallel axes).
  void set_payload(const PayloadDescription& p);
  void set_gravity(const Eigen::Vector3d& g_m_s2) { gravity_ = g_m_s2; }
  // Not RT: replaces one joint's friction model (model lab, plant truth).
  void set_friction(int i, const JointFriction& f) { friction_[static_cast<size_t>(i)] = f; }
  // Not RT: overrides one link's inertial parameters (plant truth with mass errors).
  void set_link(int i, const LinkInertia& l);

 private:
  void merge_payload();

  std::string name_;
  int n_ = 0;
  std::array<JointModel, kMaxJoints> joints_{};
  std::array<LinkInertia, kMaxJoints> bare_links_{};
  std::array<LinkInertia, kMaxJoints> links_{};
  std::array<JointFriction, kMaxJoints> friction_{};
  std::array<JointCompensation, kMaxJoints> joint_comp_{};
  CompensationSettings comp_{};
  ContactSettings contact_{};
  Eigen::Vector3d gravity_{0.0, 0.0, -9.81};
  Eigen::Isometry3d last_T_flange_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d flange_T_tcp_ = Eigen::Isometry3d::Identity();
  PayloadDescription payload_{};
};

// Scratch space of one thread: preallocated (fixed-size), reused every call.
struct Workspace {
  explicit Workspace(const Model& m);

  int n = 0;
  // Kinematics (filled by forward_kinematics()).
  std::array<Eigen::Matrix3d, kMaxJoints> parent_R{};  // {i-1}_R_{i}
  std::array<Eigen::Isometry3d, kMaxJoints> base_T{};  // base_T_i
  Eigen::Isometry3d base_T_flange = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d base_T_tcp = Eigen::Isometry3d::Identity();
  // RNEA recursion (Craig 3rd ed. eq. 6.45-6.53).
  std::array<Eigen::Vector3d, kMaxJoints> w{}, dw{}, dv{}, f{}, n_moment{};
  // Results.
  VecJ tau;
  MatJ M;
  Mat6J J;
  Eigen::LLT<MatJ> llt;
};

}  // namespace ff::model
