#include "model/robot_model.hpp"

#include <cmath>

namespace ff::model {
namespace {

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

// Two rigid bodies in one frame -> one (parallel-axis theorem).
LinkInertia combine(const LinkInertia& a, const LinkInertia& b) {
  LinkInertia c;
  c.mass_kg = a.mass_kg + b.mass_kg;
  if (c.mass_kg <= 0.0) return c;
  c.com_m = (a.mass_kg * a.com_m + b.mass_kg * b.com_m) / c.mass_kg;
  auto shifted = [&c](const LinkInertia& x) {
    const Eigen::Vector3d d = x.com_m - c.com_m;
    return Eigen::Matrix3d(x.inertia_com_kg_m2 - x.mass_kg * skew(d) * skew(d));
  };
  c.inertia_com_kg_m2 = shifted(a) + shifted(b);
  return c;
}

}  // namespace

std::optional<Model> Model::build(const RobotDescription& d, std::string* error) {
  auto fail = [error](std::string msg) -> std::optional<Model> {
    if (error) *error = std::move(msg);
    return std::nullopt;
  };
  const int n = static_cast<int>(d.joints.size());
  if (n < 1 || n > kMaxJoints) return fail("a robot has 1 to 8 joints");
  Model m;
  m.name_ = d.name;
  m.n_ = n;
  m.gravity_ = d.gravity_m_s2;
  m.last_T_flange_ = d.last_T_flange;
  m.flange_T_tcp_ = d.flange_T_tcp;
  m.comp_ = d.compensation;
  m.contact_ = d.contact;
  for (int i = 0; i < n; ++i) {
    const JointDescription& jd = d.joints[i];
    if (jd.direction != 1.0 && jd.direction != -1.0) return fail(jd.name + ": direction must be +1 or -1");
    if (!(jd.kt_joint_Nm_per_A > 0.0)) return fail(jd.name + ": Kt must be positive");
    JointModel& j = m.joints_[i];
    // eq. (5)-(6): RotX(alpha) and P = (a, -d sin(alpha), d cos(alpha)).
    j.parent_R_fixed = Eigen::AngleAxisd(jd.alpha_rad, Eigen::Vector3d::UnitX()).toRotationMatrix();
    j.parent_p = Eigen::Vector3d(jd.a_m, -jd.d_m * std::sin(jd.alpha_rad), jd.d_m * std::cos(jd.alpha_rad));
    j.theta_offset_rad = jd.theta_offset_rad;
    j.direction = jd.direction;
    j.pos_min_rad = jd.pos_min_rad;
    j.pos_max_rad = jd.pos_max_rad;
    j.speed_max_rad_s = jd.speed_max_rad_s;
    j.kt_joint_Nm_per_A = jd.kt_joint_Nm_per_A;
    j.rated_current_A = jd.rated_current_A;
    j.peak_current_A = jd.peak_current_A;
    j.armature_kg_m2 = jd.rotor_inertia_kg_m2 * jd.gear_ratio * jd.gear_ratio;
    j.temperature_source = jd.temperature_source;
    j.fixed_temperature_C = jd.fixed_temperature_C;
    m.bare_links_[i] = LinkInertia{jd.mass_kg, jd.com_m, jd.inertia_com_kg_m2};
    std::string err;
    if (!JointFriction::build(jd.friction, jd.effects, jd.kt_joint_Nm_per_A, &m.friction_[i], &err))
      return fail(jd.name + ": " + err);
    m.joint_comp_[i] = jd.compensation;
  }
  m.payload_ = d.payload;
  m.merge_payload();
  return m;
}

void Model::merge_payload() {
  links_ = bare_links_;
  if (payload_.mass_kg > 0.0) {
  // Payload given in the flange frame -> last link frame.
    LinkInertia p;
  p.mass_kg = payload_.mass_kg;
  p.com_m = last_T_flange_ * payload_.com_m;
  const Eigen::Matrix3d R = last_T_flange_.linear();
  p.inertia_com_kg_m2 = R * payload_.inertia_com_kg_m2 * R.transpose();
  links_[n_ - 1] = combine(bare_links_[n_ - 1], p);
  }
  for (int i = 0; i < n_; ++i) links_[i].first_moment = links_[i].mass_kg * links_[i].com_m;
}

void Model::set_payload(const PayloadDescription& p) {
  payload_ = p;
  merge_payload();
}

void Model::set_link(int i, const LinkInertia& l) {
  bare_links_[i] = l;
  merge_payload();
}

double Model::total_mass_kg() const noexcept {
  double s = 0.0;
  for (int i = 0; i < n_; ++i) s += links_[i].mass_kg;
  return s;
}

Workspace::Workspace(const Model& m) : n(m.joints()), tau(VecJ::Zero(m.joints())),
      M(MatJ::Zero(m.joints(), m.joints())), J(Mat6J::Zero(6, m.joints())), llt(m.joints()) {
  for (auto& T : base_T) T.setIdentity();
  for (auto& R : parent_R) R.setIdentity();
}

}  // namespace ff::model
