// Contact detection, collision reaction and the force limit (issue 11; docs/physics.md
// "Contact detection"; thesis 001 9.2 detects contact at 20 N). The decision is
// judge_contact(), once, on the cycle's external-torque estimate (model/external_torque.hpp,
// the momentum observer) and flange wrench (model/wrench.hpp); the cycle's mode logic
// reacts (daemon/cycle.cpp check_contact(): hold, and a `contact` event carrying this report).
//
// Detection judges the momentum observer's detection residual, a faster lag (1/K_c, 150 1/s)
// of the same estimate than the one shown (1/K, 50 1/s): a 60 N step while moving is then
// confirmed in 18 ms instead of 48 (docs/physics.md X7).
// Every estimate carries a +- band (the friction uncertainty), so the true magnitude is at
// least the estimate's minus its band. A contact is a lower bound beyond a threshold: what the
// estimate can tell from friction, and so no detection from friction alone (the band's
// assumption: the model's friction within (1 +- delta), docs/teaching.md A1):
//   joint j   |tau_ext_j| - band_j > T_j                                            (CD1)
//   wrench    |F| - |band_F| > F_c          (|F - F_true| <= |band_F|, the per-axis band's norm) (CD2)
// Force-limited playback (playback only; max_force_N > 0): the estimate itself, no band,
//   limit     |F| > F_max                                                          (CD3)
// Thresholds by mode (robot file: joints[].compensation.contact_threshold_Nm, contact:):
//   playback, identify   T_j = contact_threshold_Nm (auto: 10 % of Kt x I_peak), F_c = force_threshold_N
//   teach                r T_j and teach_force_threshold_N: the operator's hand is the
//                        external force while guiding, so only a far larger one is a collision
//                        (UR and Franka use a separate, higher limit while hand guiding)
//   hold, disabled, fault  none (hold already stops; the estimate is reset on every mode change)
// The first test that fires names the report's kind: a joint (the largest excess), else the
// wrench, else the force limit. A detection counts once a test has fired on every cycle for
// contact.confirm_ms (3 ms) in a row, every drive's data fresh in each of them
// (ContactConfirmation): a one-cycle measurement glitch (a velocity jump after a late TPDO
// reads as a momentum impulse, tens of Nm for one cycle) is no contact.
// RT: noexcept, no allocation.
#pragma once

#include "daemon/control_api.hpp"
#include "model/external_torque.hpp"
#include "model/robot_model.hpp"
#include "model/wrench.hpp"

namespace ff::daemon {

// T_j for playback and identify (the auto rule resolved).
double joint_contact_threshold_Nm(const model::Model& m, int joint) noexcept;

// (CD1)-(CD3) for a cycle in `mode`; report.kind none when nothing fires. (CD1) and (CD2)
// judge `tau` and `wrench`, the observer's detection residual (gain K_c; model/
// external_torque.hpp); (CD3), a limit on the force itself, judges `limit_wrench`, the
// estimate (gain K: the accurate one), when given, else `wrench`. The report carries what it
// judged either way (joint: the joint with the largest excess over its band; the force limit:
// the estimate's force).
ContactReport judge_contact(const model::Model& m, Mode mode, const model::ExternalTorqueEstimate& tau,
                            const model::WrenchEstimate& wrench,
                            const model::WrenchEstimate* limit_wrench = nullptr) noexcept;

// The persistence rule above. RT.
class ContactConfirmation {
 public:
  // cycles: contact.confirm_ms over the cycle period, at least 1.
  void set_cycles(int cycles) noexcept { cycles_ = cycles < 1 ? 1 : cycles; }
  void reset() noexcept { count_ = 0; }
  // This cycle's judgement; true once it has fired on `cycles` consecutive fresh cycles.
  bool update(const ContactReport& r, bool fresh) noexcept {
    count_ = r.kind != ContactKind::none && fresh ? count_ + 1 : 0;
    return count_ >= cycles_;
  }

 private:
  int cycles_ = 1, count_ = 0;
};

}  // namespace ff::daemon
