// Physical bounds of every fitted parameter, in one table (docs/lab-effects.md, "Bounds"): a
// candidate whose best fit breaks one is not claimed but listed as rejected with the bound.
// Also the meaning of a signed result in words ("the model's inertia is 18 % too high"). Not RT.
#pragma once

#include <map>
#include <string>

namespace ff::ffmodel::lablib {

// What the bounds of one joint are relative to (measured over the log where it matters).
struct PlausibilityContext {
  double rated_payload_kg = 0.0;        // the robot's rated payload (or the estimate, see diagnose)
  double inertia_min_kg_m2 = 0.0;       // the model's effective inertia M_jj, min over the log
  double inertia_mean_kg_m2 = 0.0;      //   and mean
  double coulomb_Nm = 0.0;              // the joint's modelled Coulomb level (0: none)
  double viscous_Nm_s_per_rad = 0.0;    // the joint's modelled viscous coefficient
  double temp_lo_C = 25.0, temp_hi_C = 25.0;  // temperature range of the log
  double speed_max_rad_s = 0.0;         // largest |dq| of the log
  double peak_torque_Nm = 0.0;          // Kt x peak current (torque logs: the configured limit)
  double rated_current_A = 0.0;
  double kt_ratio_config = 1.0;         // the config's kt_ratio (torque_constant) of the joint
  double presliding_min_rad = 0.0;      // hysteresis: the search's smallest pre-sliding distance
  // The log's ddq is the central difference of the raw dq (--ddq-filter off): a negative
  // inertia change is then the errors-in-variables bias (docs/lab-effects.md "Acceleration from
  // a log"), not a finding.
  bool ddq_raw_difference = false;
  // Stribeck velocity range (0: not checked): the slowest speed the log is scored at (the rest
  // threshold, lab/predict.hpp) and the fastest (the log's top |dq| on moving rows).
  double stribeck_v_scored_min_rad_s = 0.0;
  double stribeck_v_scored_max_rad_s = 0.0;
};

struct Plausibility {
  bool ok = true;
  std::string bound;    // the bound broken (empty when ok)
  std::string meaning;  // signed effects: what the sign and size mean, in words
};

// Checks a candidate's fitted parameters (catalogue names) against the table.
Plausibility judge(const std::string& effect, const std::map<std::string, double>& params,
                   const PlausibilityContext& c);

// Multiples in the table (also printed by diagnose --help and docs/lab-effects.md).
inline constexpr double kPayloadMaxRated = 3.0;     // mass <= 3 x rated payload
inline constexpr double kPayloadComMax_m = 0.5;     // COM within 0.5 m of the flange
inline constexpr double kStribeckMaxCoulomb = 3.0;  // Stribeck extra <= 3 fc
// A Stribeck velocity the log resolves: at the slowest scored speed v_min the term still has
// >= kStribeckSeenMin of its extra, exp(-(v_min / vs)^delta) >= 0.1 (further below, delta_fs is
// an extrapolation of the term's tail: 237 Nm at vs 0.015 rad/s fitted on 0.031 rad/s and up),
// and vs <= the log's top speed (beyond it the term is a reshaped Coulomb + viscous line).
inline constexpr double kStribeckSeenMin = 0.1;
// True when (vs, exponent) is inside that range (a bound that is the shape's alone: add and
// fit skip the shapes outside it; judge names it).
bool stribeck_shape_resolved(double vs_rad_s, double exponent, const PlausibilityContext& c);
inline constexpr double kLoadFrictionMuMax = 0.5;
inline constexpr double kKtRatioMin = 0.5, kKtRatioMax = 2.0;
inline constexpr double kOffsetMaxRated = 0.25;     // |i0| <= 25 % of the rated current
inline constexpr double kTorqueOffsetMaxPeak = 0.05;  // |tau0| <= 5 % of the peak torque
inline constexpr double kHysteresisLevelMin = 0.5, kHysteresisLevelMax = 2.0;  // Dahl fc / model fc
inline constexpr double kHysteresisPreslidingMax_rad = 0.1;  // ~6 deg
inline constexpr double kInertiaMaxFactor = 10.0;   // inertia change <= 10 x the model's max M_jj
inline constexpr double kTorqueMaxPeak = 1.0;       // any friction-like term <= the peak torque

}  // namespace ff::ffmodel::lablib
