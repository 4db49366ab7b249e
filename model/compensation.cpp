#include "model/compensation.hpp"

#include "model/kinematics.hpp"
#include "model/rnea.hpp"

#include <algorithm>
#include <cmath>

namespace ff::model {
namespace {
constexpr double kTwoPi = 6.28318530717958647692;
}

TeachSettings TeachSettings::from_model(const Model& m) noexcept {
  TeachSettings s;
  s.k = m.compensation().k;
  for (int j = 0; j < m.joints(); ++j) s.static_friction[j] = m.compensation(j).static_friction;
  return s;
}

double friction_temperature_C(const Model& m, int joint, double measured_C, bool measured_valid) noexcept {
  const JointModel& j = m.joint(joint);
  if (j.temperature_source != TemperatureSource::none && measured_valid && std::isfinite(measured_C))
    return measured_C;
  return j.fixed_temperature_C;
}

void teach_torque(const Model& m, Workspace& ws, const TeachSettings& s, const TeachInput& in,
                  std::chrono::nanoseconds period, ShaperState& shaper, TeachOutput& out) noexcept {
  const int n = m.joints();
  const double dt = std::chrono::duration<double>(period).count();
  const double t = std::chrono::duration<double>(in.t).count();
  const CompensationSettings& c = m.compensation();
  const double scale = std::clamp(s.speed_limit_scale, 0.0, 1.0);

  forward_kinematics(m, ws, in.q_rad);
  gravity_torque_after_fk(m, ws);
  out.gravity_Nm = ws.tau;

  // TCP speed (rule 4).
  jacobian_tcp(m, ws);
  const Eigen::Vector3d v_tcp = ws.J.topRows<3>() * in.dq_rad_s;
  out.tcp_speed_m_s = v_tcp.norm();
  const double tcp_limit = c.tcp_speed_limit_m_s * scale;
  const double tcp_scale = fade_down(out.tcp_speed_m_s, c.velocity_fade_start_ratio * tcp_limit, tcp_limit);
  out.damping_Nm = VecJ::Zero(n);
  if (out.tcp_speed_m_s > tcp_limit) {
    const Eigen::Vector3d F = -c.tcp_damping_N_s_per_m * (out.tcp_speed_m_s - tcp_limit) * v_tcp / out.tcp_speed_m_s;
    out.damping_Nm += ws.J.topRows<3>().transpose() * F;
  }

  out.friction_Nm.resize(n);
  out.dither_Nm.resize(n);
  out.limit_Nm.resize(n);
  out.tau_Nm.resize(n);
  if (!shaper.primed) shaper.tau_Nm = VecJ::Zero(n);
  const double alpha = 1.0 - std::exp(-kTwoPi * c.lowpass_cutoff_Hz * dt);
  const double max_step = c.torque_rate_limit_Nm_s * dt;

  for (int j = 0; j < n; ++j) {
    const JointModel& jm = m.joint(j);
    const JointCompensation& jc = m.compensation(j);
    const double q = in.q_rad[j], v = in.dq_rad_s[j], av = std::abs(v);
    std::uint8_t flags = out.tcp_speed_m_s > c.velocity_fade_start_ratio * tcp_limit ? kTcpLimited : 0;

    EffectInput ei;
    ei.q_rad = q;
    ei.dq_rad_s = v;
    ei.temp_C = in.temp_C[j];
    const JointFriction::Terms ft = m.friction(j).terms(ei, {});
    const double fc = ft.coulomb_Nm;

    // Rule 1: static friction.
    double coulomb = 0.0, dither = 0.0;
    switch (s.static_friction[j]) {
      case StaticFrictionMethod::sign: coulomb = fc * sign_of(v); break;
      case StaticFrictionMethod::sigmoid:
        coulomb = fc * sigmoid_sign(v, jc.sigmoid_b_s_per_rad);  // eq. (8)
        break;
      case StaticFrictionMethod::dither: {
        const double w = std::min(av / jc.dither_speed_threshold_rad_s, 1.0);
        coulomb = w * fc * sign_of(v);
        dither = (1.0 - w) * jc.dither_amplitude_ratio * fc * std::sin(kTwoPi * t / jc.dither_period_s);
        break;
      }
    }
    // Rule 2: velocity limit.
    const double v_lim = jc.teach_speed_limit_rad_s * scale;
    const double viscous = ft.viscous_Nm * fade_down(av, c.velocity_fade_start_ratio * v_lim, v_lim);
    if (av > v_lim) {
      out.damping_Nm[j] -= jc.damping_Nm_s_per_rad * (av - v_lim) * sign_of(v);
      flags |= kOverSpeed;
    }
    // Rule 3: position zone and reverse torque at the limit.
    const double to_max = jm.pos_max_rad - q, to_min = q - jm.pos_min_rad;
    double zone_scale = 1.0;
    if (v >= 0.0 && to_max < jc.limit_zone_rad) zone_scale = std::min(zone_scale, std::max(to_max, 0.0) / jc.limit_zone_rad);
    if (v <= 0.0 && to_min < jc.limit_zone_rad) zone_scale = std::min(zone_scale, std::max(to_min, 0.0) / jc.limit_zone_rad);
    if (zone_scale < 1.0) flags |= kInLimitZone;
    double limit = 0.0;
    if (to_max <= 0.0) limit -= fc;
    if (to_min <= 0.0) limit += fc;
    if (limit != 0.0) flags |= kAtLimit;

    const double scale_j = zone_scale * tcp_scale;
    const double friction = s.k * (coulomb + viscous + ft.other_Nm) * scale_j;
    out.friction_Nm[j] = friction;
    out.dither_Nm[j] = dither * scale_j;
    out.limit_Nm[j] = limit;
    // A dither joint's Coulomb/dither blend bypasses shaping: as the joint starts to slide
    // the blend hands the torque from the dither over to the Coulomb term within a few
    // cycles, and a rate-limited Coulomb term would lag the vanishing dither and let the
    // joint stick again.
    const double fast = s.static_friction[j] == StaticFrictionMethod::dither ? s.k * coulomb * scale_j : 0.0;

    // Shaping of the smooth part: first-order low-pass, then the rate limit.
    const double smooth = out.gravity_Nm[j] + friction - fast + limit + out.damping_Nm[j];
    double shaped = smooth;
    if (shaper.primed) {
      const double prev = shaper.tau_Nm[j];
      const double filtered = prev + alpha * (smooth - prev);
      shaped = prev + std::clamp(filtered - prev, -max_step, max_step);
    }
    shaper.tau_Nm[j] = shaped;

    const double peak_Nm = jm.kt_joint_Nm_per_A * jm.peak_current_A;
    double tau = shaped + fast + out.dither_Nm[j];
    if (std::abs(tau) > peak_Nm) {
      tau = std::copysign(peak_Nm, tau);
      flags |= kSaturated;
    }
    out.tau_Nm[j] = tau;
    out.flags[j] = flags;
  }
  shaper.primed = true;
}

}  // namespace ff::model
