#include "daemon/contact_check.hpp"

#include <cmath>
#include <limits>

namespace ff::daemon {

namespace {
constexpr double kAutoJointThresholdRatio = 0.10;  // of the joint's peak torque Kt x I_peak
}

double joint_contact_threshold_Nm(const model::Model& m, int joint) noexcept {
  const double t = m.compensation(joint).contact_threshold_Nm;
  if (t > 0.0) return t;
  const model::JointModel& jm = m.joint(joint);
  return kAutoJointThresholdRatio * jm.kt_joint_Nm_per_A * jm.peak_current_A;
}

namespace {
void set_wrench(ContactReport& r, const model::WrenchEstimate& w) noexcept {
  for (int i = 0; i < 3; ++i) {
    r.F_N[static_cast<std::size_t>(i)] = w.wrench[i];
    r.M_Nm[static_cast<std::size_t>(i)] = w.wrench[3 + i];
    r.F_band_N[static_cast<std::size_t>(i)] = w.band[i];
  }
  r.force_N = w.wrench.head<3>().norm();
  r.force_band_N = w.band.head<3>().norm();
}
}  // namespace

ContactReport judge_contact(const model::Model& m, Mode mode, const model::ExternalTorqueEstimate& tau,
                            const model::WrenchEstimate& wrench, const model::WrenchEstimate* limit_wrench) noexcept {
  ContactReport r;
  set_wrench(r, wrench);
  const bool moving = mode == Mode::playback || mode == Mode::identify;
  const bool guiding = mode == Mode::teach;
  const model::ContactSettings& c = m.contact();
  const double joint_scale = guiding ? c.teach_joint_ratio : 1.0;
  // (CD1): the joint with the largest excess over its threshold.
  double worst = -std::numeric_limits<double>::infinity();
  for (int j = 0; j < m.joints(); ++j) {
    const double threshold = joint_scale * joint_contact_threshold_Nm(m, j);
    const double excess = std::abs(tau.tau_ext_Nm[j]) - tau.band_Nm[j] - threshold;
    if (!(excess > worst)) continue;  // a NaN never names a joint
    worst = excess;
    r.joint = j;
    r.tau_ext_Nm = tau.tau_ext_Nm[j];
    r.tau_band_Nm = tau.band_Nm[j];
    r.threshold = threshold;
  }
  if (!moving && !guiding) return r;
  if (worst > 0.0) {
    r.kind = ContactKind::joint;
    return r;
  }
  // (CD2)
  const double f_threshold = guiding ? c.teach_force_threshold_N : c.force_threshold_N;
  if (r.force_N - r.force_band_N > f_threshold) {
    r.kind = ContactKind::force;
    r.threshold = f_threshold;
    return r;
  }
  // (CD3)
  const model::WrenchEstimate& limited = limit_wrench ? *limit_wrench : wrench;
  if (mode == Mode::playback && c.max_force_N > 0.0 && limited.wrench.head<3>().norm() > c.max_force_N) {
    set_wrench(r, limited);
    r.kind = ContactKind::force_limit;
    r.threshold = c.max_force_N;
  }
  return r;
}

}  // namespace ff::daemon
