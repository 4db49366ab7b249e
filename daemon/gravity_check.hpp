// Gravity consistency of the robot file, checked in hold (docs/teaching.md section 5): while
// the drives hold the arm still, each joint's measured torque (the drive's current through
// the model's Kt, model/external_torque.hpp motor_torque_from_current_Nm) must be the model's
// gravity torque G(q) give or take what static friction can hold. A wrong Kt, link mass or
// payload shows here before teach lets the arm fall (teach commands only G: docs/teaching.md
// section 2, assumption A3) -- but only where it made the arm sag beyond its static
// friction: the drive's current follows the command, so the measured torque is the hold
// law's command (docs/teaching.md section 5 says what that leaves unseen). The decision is
// judge_gravity_joint() (the formula, once) and judge_gravity(); daemon/modes.hpp refuses
// teach on GravityCheck::verdict().
//
// Per joint, over a settled window of hold cycles (means of the measured and model torque):
//   band = fc (1 + delta) + r |G| + floor                                         (GC1)
//   inconsistent  |tau_meas - G| > band
//   cannot tell   (1/2 - r) |G| <= fc (1 + delta) + floor: even a model wrong by half of G
//                 would stay inside the band (G ~ 0: a vertical joint, an upright arm)
//   consistent    otherwise
// fc: the model's static friction at rest (Coulomb plus the terms acting at creeping speed)
// at the joint temperature, delta: its friction_uncertainty,
// r: relative_margin (a model 10-15 % wrong must still teach), floor: noise_floor_ratio x
// the joint's peak torque (current noise, quantisation, offset drift). The arm's verdict:
// inconsistent if any joint is; else cannot tell if every joint is; else consistent.
//
// RT: update() is noexcept and allocation-free (fixed-size arrays, model::Workspace).
#pragma once

#include "daemon/drive_io.hpp"  // JointActual; control_api.hpp: GravityVerdict, GravityReport
#include "model/robot_model.hpp"
#include "model/rnea.hpp"

#include <array>
#include <chrono>
#include <cstdint>

namespace ff::daemon {

struct GravityCheckSettings {
  std::chrono::nanoseconds settle{std::chrono::milliseconds(50)};   // at rest before the window
  std::chrono::nanoseconds window{std::chrono::milliseconds(100)};  // averaged cycles
  double still_rad_s = 0.005;       // |dq| at rest (0.29 deg/s; ffsim's noise is 1e-4 rad/s)
  double relative_margin = 0.20;    // r of (GC1)
  double noise_floor_ratio = 0.005; // floor of (GC1), fraction of Kt x peak current
};

// (GC1) for one joint. fc_Nm >= 0 the model's static friction, delta its uncertainty.
GravityVerdict judge_gravity_joint(double tau_meas_Nm, double tau_model_Nm, double fc_Nm, double delta,
                                   double floor_Nm, double relative_margin, double* band_Nm) noexcept;

// The arm's verdict from per-joint means (the second half of the header comment).
GravityReport judge_gravity(const model::Model& m, const double* tau_meas_Nm, const double* tau_model_Nm,
                            const double* temp_C, const GravityCheckSettings& s) noexcept;

class GravityCheck {
 public:
  GravityCheck(const model::Model& m, const GravityCheckSettings& s, std::chrono::nanoseconds period) noexcept;
  // RT: after a reload (daemon/reload.hpp); the check starts over.
  void set_model(const model::Model& m) noexcept {
    model_ = &m;
    restart();
  }
  // RT, once a cycle. holding: the cycle is in hold (its law commands the torque the
  // currents show). A cycle that is not at rest (a joint moving, a drive not enabled or
  // stale, a non-finite value) restarts the check: the verdict is pending until the next
  // full window. temp_C: the friction temperature per joint (daemon/cycle.cpp).
  void update(bool holding, const std::array<JointActual, kJ>& act, const model::VecJ& temp_C,
              model::Workspace& ws) noexcept;
  void restart() noexcept;
  const GravityReport& report() const noexcept { return report_; }
  GravityVerdict verdict() const noexcept { return report_.verdict; }

 private:
  const model::Model* model_;
  GravityCheckSettings s_;
  int settle_cycles_, window_cycles_;
  int still_ = 0, count_ = 0;
  std::array<double, kJ> sum_meas_{}, sum_model_{}, sum_temp_{};
  GravityReport report_{};
  model::VecJ q_;
};

}  // namespace ff::daemon
