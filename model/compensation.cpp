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

double release_damping_Nm_s_per_rad(double M, double v0, double R, double T, double D_max) noexcept {
  if (!(T > 0.0) || !(M > 0.0) || !(v0 > 0.0)) return 0.0;
  if (!(R > 0.0)) return std::min(M * std::log(100.0) / T, D_max);  // exponential decay only
  if (M * v0 / R <= T) return 0.0;                                   // the residual alone stops it
  auto stop_time = [&](double D) { return M / D * std::log1p(D * v0 / R); };
  if (stop_time(D_max) > T) return D_max;
  double lo = 0.0, hi = D_max;  // T(D) falls with D: bisection, fixed count (RT)
  for (int i = 0; i < 40; ++i) {
    const double mid = 0.5 * (lo + hi);
    (stop_time(mid) > T ? lo : hi) = mid;
  }
  return hi;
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

  // TCP speed (rule 5).
  jacobian_tcp(m, ws);
  const Eigen::Vector3d v_tcp = ws.J.topRows<3>() * in.dq_rad_s;
  out.tcp_speed_m_s = v_tcp.norm();
  const double tcp_limit = c.tcp_speed_limit_m_s * scale;
  const double tcp_scale = fade_down(out.tcp_speed_m_s, c.velocity_fade_start_ratio * tcp_limit, tcp_limit);
  VecJ tcp_damping = VecJ::Zero(n);
  if (out.tcp_speed_m_s > tcp_limit) {
    const Eigen::Vector3d F = -c.tcp_damping_N_s_per_m * (out.tcp_speed_m_s - tcp_limit) * v_tcp / out.tcp_speed_m_s;
    tcp_damping = ws.J.topRows<3>().transpose() * F;
  }
  // Joint inertias for the gains (eq. 1-2: M(q)); after the Jacobian, which it overwrites.
  mass_matrix(m, ws, in.q_rad);
  out.inertia_kg_m2 = ws.M.diagonal();

  out.friction_Nm.resize(n);
  out.dither_Nm.resize(n);
  out.limit_Nm.resize(n);
  out.damping_Nm.resize(n);
  out.tau_Nm.resize(n);
  if (!shaper.primed) shaper.tau_Nm = VecJ::Zero(n);
  if (in.t <= shaper.t_last || shaper.v_peak_rad_s.size() != n) shaper.v_peak_rad_s = VecJ::Zero(n);
  shaper.t_last = in.t;
  const double peak_decay = std::min(dt / kReleasePeakTau_s, 1.0);
  const double alpha = 1.0 - std::exp(-kTwoPi * c.lowpass_cutoff_Hz * dt);
  const double max_step = c.torque_rate_limit_Nm_s * dt;

  for (int j = 0; j < n; ++j) {
    const JointModel& jm = m.joint(j);
    const JointCompensation& jc = m.compensation(j);
    const double q = in.q_rad[j], v = in.dq_rad_s[j], av = std::abs(v);
    const double M = std::max(out.inertia_kg_m2[j], 1e-9);
    std::uint8_t flags = out.tcp_speed_m_s > c.velocity_fade_start_ratio * tcp_limit ? kTcpLimited : 0;

    EffectInput ei;
    ei.q_rad = q;
    ei.dq_rad_s = v;
    ei.temp_C = in.temp_C[j];
    const JointFriction::Terms ft = m.friction(j).terms(ei, {});
    const double fc = ft.coulomb_Nm;
    const double delta = jc.friction_uncertainty;
    const double cg = guaranteed_fraction(c.passivity_margin, delta);  // c of the guarantee
    const double k = std::min(s.k, cg);

    // Rule 2 first: the speed limit fades the friction compensation out below v_lim.
    const double v_lim = jc.teach_speed_limit_rad_s * scale;
    const double speed_fade = fade_down(av, c.velocity_fade_start_ratio * v_lim, v_lim);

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
        const double A = std::min(jc.dither_amplitude_ratio, cg) * fc;  // (G1): below static friction
        // Square wave (Fig. 9b: "changes symbol with time"): full amplitude for each half
        // period, so a joint that breaks free keeps c fc for the whole half (the Coulomb
        // blend w then takes over) instead of a sine's brief peak.
        dither = (1.0 - w) * A * (std::fmod(t, jc.dither_period_s) < 0.5 * jc.dither_period_s ? 1.0 : -1.0);
        break;
      }
    }
    coulomb *= speed_fade;
    const double viscous = ft.viscous_Nm * speed_fade;

    // Rules 2, 3: damping, every gain capped for discrete-time stability.
    const double D_cap = kDampingGainMax * M / dt;
    // Over-speed damping acts from the viscous fade's start r v_lim: with the gain capped,
    // braking before v_lim is what keeps a firm push within 1.1 v_lim (docs/teaching.md).
    const double v_brake = c.velocity_fade_start_ratio * v_lim;
    double D_over = 0.0;
    if (av > v_brake) D_over = std::min(std::max(jc.damping_Nm_s_per_rad, M / c.overspeed_time_constant_s), D_cap);
    if (av > v_lim) flags |= kOverSpeed;
    // Rule 3: release damping, engaged by the slow-down from the recent peak speed.
    const double residual_Nm = c.passivity_margin * (1.0 - delta) * fc;  // worst case (lower bound)
    const double dv = kReleaseSlowdown * v_lim;
    double& v_peak = shaper.v_peak_rad_s[j];
    v_peak = std::max(av, v_peak - (v_peak - av) * peak_decay);
    // A slow-down the limits cause (TCP fade, over-speed braking) is not a release.
    if (tcp_scale < 1.0 || av > v_brake) v_peak = av;
    // Not below 2 dv of peak speed: the stick-slip of a breakaway must not engage it.
    const double brake = std::clamp((v_peak - av) / dv, 0.0, 1.0) * std::clamp(v_peak / dv - 1.0, 0.0, 1.0);
    double D_rel = 0.0;
    if (c.release_stop_time_s > 0.0) {
      const double t_engage = residual_Nm > 0.0 ? dv * M / residual_Nm : c.release_stop_time_s;  // (T1b)
      const double T = std::max(c.release_stop_time_s - t_engage, 0.25 * c.release_stop_time_s);
      D_rel = brake * release_damping_Nm_s_per_rad(M, v_lim, residual_Nm, T, D_cap - D_over);
    }
    const double joint_damping = -D_rel * v - D_over * std::max(av - v_brake, 0.0) * sign_of(v);

    // Rule 4: position zone, virtual wall (or the paper's reverse torque).
    const double to_max = jm.pos_max_rad - q, to_min = q - jm.pos_min_rad;
    double zone_scale = 1.0;
    if (v >= 0.0 && to_max < jc.limit_zone_rad) zone_scale = std::min(zone_scale, std::max(to_max, 0.0) / jc.limit_zone_rad);
    if (v <= 0.0 && to_min < jc.limit_zone_rad) zone_scale = std::min(zone_scale, std::max(to_min, 0.0) / jc.limit_zone_rad);
    if (zone_scale < 1.0) flags |= kInLimitZone;
    double limit = 0.0;
    // Wall torque at the soft limit (docs/teaching.md section 3), at least kWallPeakFraction of
    // the joint's peak torque: a file without a friction table (fc = 0) keeps a wall.
    const double wall_Nm = std::max(c.wall_force_ratio * (1.0 + delta) * fc,
                                    kWallPeakFraction * jm.kt_joint_Nm_per_A * jm.peak_current_A);
    if (jc.wall_zone_rad > 0.0 && wall_Nm > 0.0) {
      const double K = std::min(wall_Nm / jc.wall_zone_rad, kStiffnessGainMax * M / (dt * dt));
      const double zone = wall_Nm / K;  // starts earlier where K was capped
      const double x = std::max(zone - to_max, 0.0) - std::max(zone - to_min, 0.0);  // > 0 towards max
      if (x != 0.0) {
        const double D_room = std::max(D_cap - D_rel - D_over, 0.0);
        const double D_w = std::min(c.wall_damping_ratio * 2.0 * std::sqrt(K * M), D_room);
        limit = -K * x - D_w * v;
        flags |= kInLimitZone;
      }
    } else {
      if (to_max <= 0.0) limit -= fc;
      if (to_min <= 0.0) limit += fc;
    }
    if (to_max <= 0.0 || to_min <= 0.0) flags |= kAtLimit;

    const double scale_j = zone_scale * tcp_scale;
    const double friction = k * (coulomb + viscous + ft.other_Nm) * scale_j;
    out.friction_Nm[j] = friction;
    out.dither_Nm[j] = dither * scale_j;
    out.limit_Nm[j] = limit;
    out.damping_Nm[j] = tcp_damping[j] + joint_damping;
    // After shaping: the dither, a dither joint's Coulomb term (as the joint starts to slide
    // the blend hands the torque from the dither to the Coulomb term within a few cycles; a
    // rate-limited Coulomb term would lag the vanishing dither and let the joint stick
    // again), the joint damping and the wall (brakes must not lag).
    const double coulomb_fast = s.static_friction[j] == StaticFrictionMethod::dither ? k * coulomb * scale_j : 0.0;
    const double fast = coulomb_fast + out.dither_Nm[j] + joint_damping + limit;

    // Shaping of the smooth part: first-order low-pass, then the rate limit.
    const double smooth = out.gravity_Nm[j] + friction - coulomb_fast + tcp_damping[j];
    double shaped = smooth;
    if (shaper.primed) {
      const double prev = shaper.tau_Nm[j];
      const double filtered = prev + alpha * (smooth - prev);
      shaped = prev + std::clamp(filtered - prev, -max_step, max_step);
    }
    shaper.tau_Nm[j] = shaped;

    const double peak_Nm = jm.kt_joint_Nm_per_A * jm.peak_current_A;
    double tau = shaped + fast;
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
