// ffmodel model --config FILE [--json]: the loaded model in canonical SI form.
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"
#include "tools/ffmodel/model_json.hpp"

#include <cmath>
#include <iostream>

namespace ff::ffmodel {

namespace {
constexpr const char* kHelp =
    "usage: ffmodel model --config FILE [--json]\n"
    "Prints the model as built from FILE, in SI units (rad, m, kg, Nm, A, s):\n"
    "  per joint: parent-to-joint transform (fixed part RotX(alpha) TransX(a) TransZ(d) as a rotation\n"
    "  matrix and translation; theta = theta_offset + direction * q), axis (z of the joint frame),\n"
    "  limits, Kt, rated/peak current, inertial parameters (as used: the last link with the payload\n"
    "  merged; and the bare link), friction (table sets with their units, effects with parameters),\n"
    "  compensation settings.\n"
    "  --json   JSON instead of the text table\n";

const char* method_name(model::StaticFrictionMethod m) {
  switch (m) {
    case model::StaticFrictionMethod::sign: return "sign";
    case model::StaticFrictionMethod::sigmoid: return "sigmoid";
    case model::StaticFrictionMethod::dither: return "dither";
  }
  return "?";
}
}  // namespace

Json model_json(const model::Model& m) {
  Json j;
  j["robot"] = m.name();
  j["joints_count"] = m.joints();
  j["units"] = "SI: rad, rad/s, m, kg, kg m^2, Nm, A, s, degC";
  j["gravity_m_s2"] = vector3_json(m.gravity());
  j["total_mass_kg"] = num(m.total_mass_kg());
  Json joints = Json::array();
  for (int i = 0; i < m.joints(); ++i) {
    const auto& jm = m.joint(i);
    Json o;
    o["joint"] = i + 1;
    o["parent_R_fixed"] = matrix_json(jm.parent_R_fixed);
    o["parent_p_m"] = vector3_json(jm.parent_p);
    o["theta_offset_rad"] = num(jm.theta_offset_rad);
    o["direction"] = num(jm.direction);
    o["axis"] = "z of joint frame " + std::to_string(i + 1);
    o["axis_in_parent"] = vector3_json(jm.parent_R_fixed.col(2));
    o["limits"] = {{"pos_min_rad", num(jm.pos_min_rad)}, {"pos_max_rad", num(jm.pos_max_rad)},
                   {"speed_max_rad_s", num(jm.speed_max_rad_s)}};
    o["kt_joint_Nm_per_A"] = num(jm.kt_joint_Nm_per_A);
    o["rated_current_A"] = num(jm.rated_current_A);
    o["peak_current_A"] = num(jm.peak_current_A);
    o["fixed_temperature_C"] = num(jm.fixed_temperature_C);
    auto link = [](const model::LinkInertia& l) {
      Json x;
      x["mass_kg"] = num(l.mass_kg);
      x["com_m"] = vector3_json(l.com_m);
      x["inertia_com_kg_m2"] = matrix_json(l.inertia_com_kg_m2);
      return x;
    };
    o["inertia"] = link(m.link(i));
    o["inertia_bare"] = link(m.link_without_payload(i));
    const auto& f = m.friction(i);
    Json fr;
    fr["effort_unit"] = f.table().effort_unit == model::EffortUnit::current_A ? "A" : "Nm";
    fr["velocity_unit"] = f.table().velocity_unit == model::VelocityUnit::deg_s ? "deg_s" : "rad_s";
    fr["interpolation"] = f.table().interpolation == model::TableInterpolation::linear ? "linear" : "nearest";
    Json sets = Json::array();
    for (const auto& s : f.table().sets)
      sets.push_back({{"temperature_C", num(s.temperature_C)}, {"fc", num(s.fc)}, {"fv", num(s.fv)},
                      {"fb", num(s.fb)}, {"ft", num(s.ft)}});
    fr["sets"] = sets;
    Json effects = Json::array();
    for (int e = 0; e < f.effect_count(); ++e) {
      const auto spec = f.effect(e).to_spec();
      Json params;
      for (const auto& [k, v] : spec.params) params[k] = num(v);
      effects.push_back({{"effect", spec.effect}, {"params", params}});
    }
    fr["effects"] = effects;
    fr["kt_effective_Nm_per_A"] = num(f.kt_effective_Nm_per_A());
    fr["current_offset_A"] = num(f.current_offset_A());
    o["friction"] = fr;
    const auto& c = m.compensation(i);
    o["compensation"] = {{"static_friction", method_name(c.static_friction)},
                         {"sigmoid_b_s_per_rad", num(c.sigmoid_b_s_per_rad)},
                         {"dither_amplitude_ratio", num(c.dither_amplitude_ratio)},
                         {"dither_period_s", num(c.dither_period_s)},
                         {"dither_speed_threshold_rad_s", num(c.dither_speed_threshold_rad_s)},
                         {"limit_zone_rad", num(c.limit_zone_rad)},
                         {"teach_speed_limit_rad_s", num(c.teach_speed_limit_rad_s)},
                         {"damping_Nm_s_per_rad", num(c.damping_Nm_s_per_rad)}};
    joints.push_back(o);
  }
  j["joints"] = joints;
  const auto& p = m.payload();
  j["payload"] = {{"mass_kg", num(p.mass_kg)}, {"com_m", vector3_json(p.com_m)},
                  {"inertia_com_kg_m2", matrix_json(p.inertia_com_kg_m2)}};
  j["last_T_flange"] = {{"R", matrix_json(m.last_T_flange().linear())},
                        {"p_m", vector3_json(m.last_T_flange().translation())}};
  j["flange_T_tcp"] = {{"R", matrix_json(m.flange_T_tcp().linear())},
                       {"p_m", vector3_json(m.flange_T_tcp().translation())}};
  const auto& c = m.compensation();
  j["compensation"] = {{"k", num(c.k)},
                       {"velocity_fade_start_ratio", num(c.velocity_fade_start_ratio)},
                       {"tcp_speed_limit_m_s", num(c.tcp_speed_limit_m_s)},
                       {"tcp_damping_N_s_per_m", num(c.tcp_damping_N_s_per_m)},
                       {"torque_rate_limit_Nm_s", num(c.torque_rate_limit_Nm_s)},
                       {"lowpass_cutoff_Hz", num(c.lowpass_cutoff_Hz)}};
  return j;
}

int cmd_model(int argc, char** argv, int first) {
  const Args a = parse_args(argc, argv, first, {"config"}, {"json"});
  if (a.help) {
    std::cout << kHelp;
    return kExitOk;
  }
  const LoadedRobot r = load_robot(a.get("config"));
  const model::Model& m = r.model;
  if (a.flag("json")) {
    print_json(model_json(m));
    return kExitOk;
  }
  std::cout << m.name() << ": " << m.joints() << " joints, total mass " << fmt("%.2f", m.total_mass_kg())
            << " kg, gravity " << fmt("[%g, %g, %g]", m.gravity()[0], m.gravity()[1], m.gravity()[2])
            << " m/s^2 (SI units throughout)\n\n";
  std::cout << "joint  alpha_rad   a_m      d_m      offset_rad  dir  pos_min..max_rad     speed_rad_s  Kt_Nm/A  rated/peak_A\n";
  for (int i = 0; i < m.joints(); ++i) {
    const auto& jm = m.joint(i);
    const double alpha = std::atan2(jm.parent_R_fixed(2, 1), jm.parent_R_fixed(1, 1));
    const double a_m = jm.parent_p[0];
    const double d_m = std::cos(alpha) * jm.parent_p[2] - std::sin(alpha) * jm.parent_p[1];
    std::cout << fmt("J%-4d  %+8.4f  %+7.4f  %+7.4f  %+9.4f  %+2.0f   %+8.4f..%+8.4f  %8.4f    %7.2f  %5.2f/%5.2f\n",
                     i + 1, alpha, a_m, d_m, jm.theta_offset_rad, jm.direction, jm.pos_min_rad, jm.pos_max_rad,
                     jm.speed_max_rad_s, jm.kt_joint_Nm_per_A, jm.rated_current_A, jm.peak_current_A);
  }
  std::cout << "\nparent-to-joint fixed part (R rows | p_m), axis = z of the joint frame:\n";
  for (int i = 0; i < m.joints(); ++i) {
    const auto& jm = m.joint(i);
    const auto& R = jm.parent_R_fixed;
    std::cout << fmt("J%d  R = [%+.4f %+.4f %+.4f; %+.4f %+.4f %+.4f; %+.4f %+.4f %+.4f]  p = [%+.4f %+.4f %+.4f]\n",
                     i + 1, R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2),
                     jm.parent_p[0], jm.parent_p[1], jm.parent_p[2]);
  }
  std::cout << "\ninertia (as used; bare link mass in brackets): mass_kg  com_m  Ixx Iyy Izz Ixy Ixz Iyz about COM\n";
  for (int i = 0; i < m.joints(); ++i) {
    const auto& l = m.link(i);
    const auto& I = l.inertia_com_kg_m2;
    std::cout << fmt("J%d  %8.4f (%8.4f)  [%+.4f %+.4f %+.4f]  %.5g %.5g %.5g %.5g %.5g %.5g\n", i + 1, l.mass_kg,
                     m.link_without_payload(i).mass_kg, l.com_m[0], l.com_m[1], l.com_m[2], I(0, 0), I(1, 1),
                     I(2, 2), I(0, 1), I(0, 2), I(1, 2));
  }
  std::cout << "\nfriction (table: sign(v)(fc + fv|v| + fb v^2 + ft|v|^3) in its own units):\n";
  for (int i = 0; i < m.joints(); ++i) {
    const auto& f = m.friction(i);
    const bool amps = f.table().effort_unit == model::EffortUnit::current_A;
    const bool deg = f.table().velocity_unit == model::VelocityUnit::deg_s;
    std::cout << fmt("J%d  table in %s over %s", i + 1, amps ? "A" : "Nm", deg ? "deg/s" : "rad/s");
    if (f.table().sets.empty()) std::cout << ": no sets";
    for (const auto& s : f.table().sets)
      std::cout << fmt("; T %.1f C: fc %.5g fv %.5g fb %.5g ft %.5g", s.temperature_C, s.fc, s.fv, s.fb, s.ft);
    std::cout << "\n";
    for (int e = 0; e < f.effect_count(); ++e) {
      const auto spec = f.effect(e).to_spec();
      std::cout << "    effect " << spec.effect << ":";
      for (const auto& [k, v] : spec.params) std::cout << " " << k << "=" << fmt("%.6g", v);
      std::cout << "\n";
    }
  }
  std::cout << "\ncompensation: k " << m.compensation().k << ", per joint:\n";
  for (int i = 0; i < m.joints(); ++i) {
    const auto& c = m.compensation(i);
    std::cout << fmt("J%d  %-7s b %.3g s/rad, dither %.2g x fc / %.3g s below %.3g rad/s, limit zone %.3g rad, "
                     "teach speed %.3g rad/s, damping %.3g Nm s/rad\n",
                     i + 1, method_name(c.static_friction), c.sigmoid_b_s_per_rad, c.dither_amplitude_ratio,
                     c.dither_period_s, c.dither_speed_threshold_rad_s, c.limit_zone_rad, c.teach_speed_limit_rad_s,
                     c.damping_Nm_s_per_rad);
  }
  const auto& p = m.payload();
  std::cout << fmt("\npayload %.3f kg at [%+.4f %+.4f %+.4f] m (flange frame)\n", p.mass_kg, p.com_m[0], p.com_m[1],
                   p.com_m[2]);
  return kExitOk;
}

}  // namespace ff::ffmodel
