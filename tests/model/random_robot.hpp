// Random but physically valid robots for oracle tests: random modified-DH rows, offsets,
// directions and link inertias (principal moments obeying the triangle inequality, rotated).
#pragma once

#include "model/robot_description.hpp"
#include "model/robot_model.hpp"

#include <random>

namespace ff::model::testing {

inline RobotDescription random_robot(unsigned seed, int n) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  RobotDescription d;
  d.name = "random";
  const double alphas[] = {0.0, 1.5707963267948966, -1.5707963267948966};
  for (int i = 0; i < n; ++i) {
    JointDescription j;
    j.name = "J" + std::to_string(i + 1);
    j.alpha_rad = alphas[rng() % 3] + 0.3 * u(rng);
    j.a_m = 0.4 * u(rng);
    j.d_m = 0.4 * u(rng);
    j.theta_offset_rad = 3.0 * u(rng);
    j.direction = (rng() % 2) ? 1.0 : -1.0;
    j.pos_min_rad = -3.0;
    j.pos_max_rad = 3.0;
    j.speed_max_rad_s = 3.0;
    j.kt_joint_Nm_per_A = 10.0;
    j.rated_current_A = 5.0;
    j.peak_current_A = 15.0;
    j.node_id = i + 1;
    j.mass_kg = 1.0 + 9.0 * (u(rng) + 1.0);
    j.com_m = Eigen::Vector3d(0.2 * u(rng), 0.2 * u(rng), 0.2 * u(rng));
    const double a = 0.05 + 0.2 * (u(rng) + 1.0), b = 0.05 + 0.2 * (u(rng) + 1.0),
                 c = 0.05 + 0.2 * (u(rng) + 1.0);  // box half-sizes
    const Eigen::Vector3d principal =
        j.mass_kg / 3.0 * Eigen::Vector3d(b * b + c * c, a * a + c * c, a * a + b * b);
    const Eigen::Matrix3d R =
        Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
    j.inertia_com_kg_m2 = R * principal.asDiagonal() * R.transpose();
    d.joints.push_back(j);
  }
  d.last_T_flange.translation() = Eigen::Vector3d(0.0, 0.0, 0.1);
  d.flange_T_tcp.translation() = Eigen::Vector3d(0.02, 0.0, 0.15);
  return d;
}

inline Model build_or_die(const RobotDescription& d) {
  std::string err;
  auto m = Model::build(d, &err);
  if (!m) throw std::runtime_error("Model::build: " + err);
  return *m;
}

inline VecJ random_vec(std::mt19937& rng, int n, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  VecJ v(n);
  for (int i = 0; i < n; ++i) v[i] = u(rng);
  return v;
}

}  // namespace ff::model::testing
