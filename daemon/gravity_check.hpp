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
// The probe (GC2, docs/teaching.md section 5), for what a hold cannot see (a Kt x 1.5, a
// mass x 1.5): on the first teach request after enable (GC1 consistent or cannot tell), the
// hold pose of every joint follows a triangle, up by A, down to -A, back to 0, at speed v
// (probe_amplitude, probe_speed), and teach waits for it. While a joint slides up the drive
// delivers s (G + F), sliding down s (G - F) (s: the file's Kt over the true one, F the
// sliding friction), so the mean of the two cancels the friction and leaves s G:
//   e = (mean_up(tau_meas - G) + mean_down(tau_meas - G)) / 2                      (GC2)
// judged by (GC1) with fc replaced by probe_asymmetry x fc (friction that differs between
// the two directions). Only samples after probe_settle past each reversal, and only where
// the joint itself moves at more than half of v in the target's direction, count (the probe
// then rests probe_settle at the start pose, and the cycle takes the pose the arm stopped
// in as its new hold pose, so that no spring torque is left for teach to start from); a joint
// with too few of them (held by a hand, stuck) cannot tell. A consistent (or cannot tell)
// verdict stands until the drives are disabled or the model is reloaded (forget_probe()); an
// inconsistent one refuses teach until the enabling device is released and taken again
// (new_enabling_session(): the next teach probes again, since a hand on the arm reads as
// inconsistent too; a client's retries within one session do not re-probe). GC1 keeps running.
//
// The unverified window (GC3, docs/teaching.md section 5): a joint the probe moved but could
// not tell (its |G| at the probe pose too small against its band, e.g. J2 with the arm
// upright) may hide any scale error, which shows only where its gravity is large. Turning
// joint j alone by D from the probe pose q0 turns the distal mass rigidly about its axis, so
//   G_j(q0 + D e_j) = G_j(q0) cos D + G_j(q0 + pi/2 e_j) sin D = R cos(D - phi)       (GC3)
// exactly. Teach keeps such a joint inside the pose range around q0 where
// |G_j| < probe_window_margin x T_j, T_j = hidden_j / (1/2 - r) the level from which the probe
// tells (GC1's cannot-tell rule); leaving it ends teach in hold (daemon/cycle.cpp), and the
// next teach request probes there, where it can tell. A joint whose R never reaches that
// level gets no window (its gravity is too small to matter anywhere), nor does a joint the
// probe could not move (its verdict says nothing about gravity).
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
  // The probe (GC2). probe_amplitude_rad 0: no probe, GC1 alone decides.
  double probe_amplitude_rad = 0.017453292519943295;  // A: 1 deg
  double probe_speed_rad_s = 0.03490658503988659;     // v: 2 deg/s
  std::chrono::nanoseconds probe_settle{std::chrono::milliseconds(250)};  // after a reversal
  double probe_asymmetry = 0.25;  // up/down friction difference allowed, share of fc
  double probe_window_margin = 1.25;  // (GC3): the window's edge, a share above the level the probe tells
};

// The window of one joint (GC3): q0 the probe pose, g0_Nm = G_j(q0), g90_Nm = G_j(q0 + pi/2
// e_j), limit_Nm the level at its edges. false: no window (|G_j| stays below limit_Nm at every
// angle, or is not below it at q0); else [*lo_rad, *hi_rad] around q0.
bool gravity_window(double q0_rad, double g0_Nm, double g90_Nm, double limit_Nm, double* lo_rad, double* hi_rad) noexcept;

enum class ProbeState : std::uint8_t { idle, running, done };

// (GC1) for one joint. fc_Nm >= 0 the model's static friction, delta its uncertainty.
GravityVerdict judge_gravity_joint(double tau_meas_Nm, double tau_model_Nm, double fc_Nm, double delta,
                                   double floor_Nm, double relative_margin, double* band_Nm) noexcept;

// The arm's verdict from per-joint means (the second half of the header comment). fc_scale
// multiplies the static friction in the band (1 for GC1, probe_asymmetry for GC2); a joint
// whose judged[j] is false cannot tell (nullptr: every joint is judged).
GravityReport judge_gravity(const model::Model& m, const double* tau_meas_Nm, const double* tau_model_Nm,
                            const double* temp_C, const GravityCheckSettings& s, double fc_scale = 1.0,
                            const bool* judged = nullptr) noexcept;

class GravityCheck {
 public:
  GravityCheck(const model::Model& m, const GravityCheckSettings& s, std::chrono::nanoseconds period) noexcept;
  // RT: after a reload (daemon/reload.hpp); the check starts over.
  void set_model(const model::Model& m) noexcept {
    model_ = &m;
    restart();
    forget_probe();
  }
  // RT, once a cycle. holding: the cycle is in hold (its law commands the torque the
  // currents show). A cycle that is not at rest (a joint moving, a drive not enabled or
  // stale, a non-finite value) restarts the check: the verdict is pending until the next
  // full window. temp_C: the friction temperature per joint (daemon/cycle.cpp).
  void update(bool holding, const std::array<JointActual, kJ>& act, const model::VecJ& temp_C,
              model::Workspace& ws) noexcept;
  void restart() noexcept;
  // The probe (GC2). probe_needed(): GC1 has a verdict that lets teach go, the probe is on
  // and has not run since forget_probe() or found the arm inconsistent. start_probe() begins
  // it (RT); probing() while it
  // runs; probe_offset_rad() is the hold pose's offset this cycle (the same on every joint)
  // and probe_velocity_rad_s() its rate.
  bool probe_needed() const noexcept;
  void start_probe() noexcept;
  bool probing() const noexcept { return probe_ == ProbeState::running; }
  double probe_offset_rad() const noexcept;
  double probe_velocity_rad_s() const noexcept;
  void forget_probe() noexcept;
  void new_enabling_session() noexcept;
  // The probe's report once it started (unless GC1 is inconsistent), else GC1's.
  const GravityReport& report() const noexcept;
  GravityVerdict verdict() const noexcept { return report().verdict; }
  // (GC3): the first joint outside its unverified window at these positions, else -1 (no
  // probe verdict, or every joint verified or without a window). window_lo/hi: +-inf if none.
  int outside_window(const std::array<JointActual, kJ>& act) const noexcept;
  double window_lo_rad(int j) const noexcept { return window_lo_[static_cast<std::size_t>(j)]; }
  double window_hi_rad(int j) const noexcept { return window_hi_[static_cast<std::size_t>(j)]; }

 private:
  void update_probe(bool holding, const std::array<JointActual, kJ>& act, const model::VecJ& temp_C,
                    model::Workspace& ws) noexcept;
  double probe_time_s() const noexcept;

  const model::Model* model_;
  GravityCheckSettings s_;
  int settle_cycles_, window_cycles_;
  int still_ = 0, count_ = 0;
  std::array<double, kJ> sum_meas_{}, sum_model_{}, sum_temp_{};
  GravityReport report_{};
  model::VecJ q_;
  // The probe: its cycle count, per-joint sums of tau_meas - G (and G, temperature) per
  // direction, and sample counts.
  ProbeState probe_ = ProbeState::idle;
  double period_s_;
  int probe_cycle_ = 0;
  std::array<double, kJ> up_sum_{}, down_sum_{}, probe_grav_{}, probe_temp_{};
  std::array<int, kJ> up_n_{}, down_n_{};
  GravityReport probe_report_{};
  std::array<double, kJ> window_lo_{}, window_hi_{};  // (GC3)
  void clear_windows() noexcept;
  void set_windows(const std::array<JointActual, kJ>& act, const double* meas, const double* grav, const double* temp,
                   const bool* judged, model::Workspace& ws) noexcept;
};

}  // namespace ff::daemon
