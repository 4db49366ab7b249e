// ffmodel dynamics --config FILE --q ... [--dq ...] [--ddq ...] [--temp ...] [--deg] [--json]
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"

#include "model/compensation.hpp"
#include "model/rnea.hpp"

#include <chrono>
#include <iostream>

namespace ff::ffmodel {

namespace {
constexpr const char* kHelp =
    "usage: ffmodel dynamics --config FILE --q v1,...,vn [--dq ...] [--ddq ...] [--temp ...] [--deg] [--json]\n"
    "One state of the arm (n = the config's joint count; each list needs exactly n values):\n"
    "  --q     joint positions, rad (deg with --deg)\n"
    "  --dq    joint velocities, rad/s (deg/s with --deg); default 0\n"
    "  --ddq   joint accelerations, rad/s^2 (always rad); default 0\n"
    "  --temp  joint temperatures, degC; default: each joint's configured fixed temperature\n"
    "Prints, per joint: gravity G(q) [Nm]; inverse dynamics tau(q, dq, ddq) (RNEA, gravity included)\n"
    "[Nm]; friction torque_Nm of the joint's friction model (table + effects, sign(v) Coulomb) [Nm] and,\n"
    "when the friction table is in A, the same as current friction/Kt [A]; the teaching command of\n"
    "model/compensation.hpp teach_torque() with TeachSettings::from_model (t = 0, shaper unprimed, so\n"
    "no low-pass/rate-limit history) and its breakdown (gravity, friction, dither, limit, damping, flags).\n"
    "Wrong count of values: exit 2.\n";

model::VecJ state_vector(const Args& a, const std::string& name, int n, double scale, bool required) {
  model::VecJ v = model::VecJ::Zero(n);
  if (!a.has(name)) {
    if (required) throw CliError(kExitInvalid, "--" + name + " is required (" + std::to_string(n) + " values)");
    return v;
  }
  const auto values = parse_number_list(name, a.get(name));
  if (static_cast<int>(values.size()) != n)
    throw CliError(kExitInvalid, "--" + name + " has " + std::to_string(values.size()) + " value" +
                                     (values.size() == 1 ? "" : "s") + ", the robot has " + std::to_string(n) +
                                     " joints");
  for (int i = 0; i < n; ++i) v[i] = values[static_cast<std::size_t>(i)] * scale;
  return v;
}

std::string flag_text(std::uint8_t f) {
  std::string s;
  auto add = [&s](const char* t) { s += (s.empty() ? "" : ","); s += t; };
  if (f & model::kInLimitZone) add("limit_zone");
  if (f & model::kAtLimit) add("at_limit");
  if (f & model::kOverSpeed) add("over_speed");
  if (f & model::kTcpLimited) add("tcp_limited");
  if (f & model::kSaturated) add("saturated");
  return s.empty() ? "-" : s;
}

Json flag_json(std::uint8_t f) {
  return {{"in_limit_zone", (f & model::kInLimitZone) != 0}, {"at_limit", (f & model::kAtLimit) != 0},
          {"over_speed", (f & model::kOverSpeed) != 0}, {"tcp_limited", (f & model::kTcpLimited) != 0},
          {"saturated", (f & model::kSaturated) != 0}};
}
}  // namespace

int cmd_dynamics(int argc, char** argv, int first) {
  const Args a = parse_args(argc, argv, first, {"config", "q", "dq", "ddq", "temp"}, {"json", "deg"});
  if (a.help) {
    std::cout << kHelp;
    return kExitOk;
  }
  const LoadedRobot r = load_robot(a.get("config"));
  const model::Model& m = r.model;
  const int n = m.joints();
  const double ang = a.flag("deg") ? 1.0 / model::kRadToDeg : 1.0;
  const model::VecJ q = state_vector(a, "q", n, ang, true);
  const model::VecJ dq = state_vector(a, "dq", n, ang, false);
  const model::VecJ ddq = state_vector(a, "ddq", n, 1.0, false);
  model::VecJ temp(n);
  for (int i = 0; i < n; ++i) temp[i] = m.joint(i).fixed_temperature_C;
  if (a.has("temp")) temp = state_vector(a, "temp", n, 1.0, true);

  model::Workspace ws(m);
  model::gravity_torque(m, ws, q);
  const model::VecJ G = ws.tau;
  model::inverse_dynamics(m, ws, q, dq, ddq);
  const model::VecJ tau = ws.tau;
  model::VecJ fric_Nm(n), fric_A(n);
  std::vector<bool> fric_in_A(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    model::EffectInput in;
    in.q_rad = q[i];
    in.dq_rad_s = dq[i];
    in.ddq_rad_s2 = ddq[i];
    in.temp_C = temp[i];
    in.load_Nm = tau[i];
    const auto& f = m.friction(i);
    fric_Nm[i] = f.torque_Nm(in, {});
    fric_in_A[static_cast<std::size_t>(i)] = f.table().effort_unit == model::EffortUnit::current_A;
    fric_A[i] = fric_Nm[i] / f.kt_effective_Nm_per_A();
  }
  const model::TeachSettings settings = model::TeachSettings::from_model(m);
  model::TeachInput tin;
  tin.q_rad = q;
  tin.dq_rad_s = dq;
  tin.temp_C = temp;
  tin.t = std::chrono::nanoseconds(0);
  model::ShaperState shaper;
  model::TeachOutput out;
  model::teach_torque(m, ws, settings, tin, std::chrono::milliseconds(1), shaper, out);

  if (a.flag("json")) {
    Json j;
    j["robot"] = m.name();
    j["state"] = {{"q_rad", vec_json(q)}, {"dq_rad_s", vec_json(dq)}, {"ddq_rad_s2", vec_json(ddq)},
                  {"temp_C", vec_json(temp)}};
    j["gravity_Nm"] = vec_json(G);
    j["tau_Nm"] = vec_json(tau);
    j["friction_Nm"] = vec_json(fric_Nm);
    Json fa = Json::array();
    for (int i = 0; i < n; ++i) fa.push_back(fric_in_A[static_cast<std::size_t>(i)] ? num(fric_A[i]) : Json(nullptr));
    j["friction_A"] = fa;
    Json t;
    t["settings"] = {{"k", num(settings.k)}, {"t_s", 0.0}, {"shaper_primed", false}};
    t["tau_Nm"] = vec_json(out.tau_Nm);
    t["gravity_Nm"] = vec_json(out.gravity_Nm);
    t["friction_Nm"] = vec_json(out.friction_Nm);
    t["dither_Nm"] = vec_json(out.dither_Nm);
    t["limit_Nm"] = vec_json(out.limit_Nm);
    t["damping_Nm"] = vec_json(out.damping_Nm);
    Json flags = Json::array();
    for (int i = 0; i < n; ++i) flags.push_back(flag_json(out.flags[static_cast<std::size_t>(i)]));
    t["flags"] = flags;
    t["tcp_speed_m_s"] = num(out.tcp_speed_m_s);
    j["teach"] = t;
    print_json(j);
    return kExitOk;
  }
  std::cout << m.name() << " at q [rad] =";
  for (int i = 0; i < n; ++i) std::cout << fmt(" %+.4f", q[i]);
  std::cout << "\njoint   G_Nm        tau_Nm      friction_Nm  friction_A | teach_Nm    gravity     friction    dither     limit      damping    flags\n";
  for (int i = 0; i < n; ++i) {
    const std::string fa = fric_in_A[static_cast<std::size_t>(i)] ? fmt("%+10.4f", fric_A[i]) : std::string("         -");
    std::cout << fmt("J%-5d %+10.4f  %+10.4f  %+10.4f  %s | %+10.4f  %+10.4f  %+10.4f  %+9.4f  %+9.4f  %+9.4f  %s\n", i + 1,
                     G[i], tau[i], fric_Nm[i], fa.c_str(), out.tau_Nm[i], out.gravity_Nm[i], out.friction_Nm[i],
                     out.dither_Nm[i], out.limit_Nm[i], out.damping_Nm[i],
                     flag_text(out.flags[static_cast<std::size_t>(i)]).c_str());
  }
  std::cout << fmt("teaching: k %.3g, t = 0 s, shaper unprimed; TCP speed %.4f m/s\n", settings.k, out.tcp_speed_m_s);
  return kExitOk;
}

}  // namespace ff::ffmodel
