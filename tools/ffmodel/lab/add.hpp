// add: fits one effect together with the joint's existing linear friction parameters (joint
// level) or one payload over the given joints (arm level), in the physical forms of
// docs/lab-effects.md (hysteresis replaces the Coulomb term; torque_constant leaves a friction
// table in A alone). A fit outside the physical bounds (lab/plausibility.hpp) is refused.
// Not RT.
#pragma once

#include "model/robot_model.hpp"
#include "tools/ffmodel/lab/predict.hpp"

#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace ff::ffmodel::lablib {

struct AddResult {
  std::string effect;
  std::vector<int> joints0;
  std::map<std::string, double> params;  // of the effect (arm-level: payload)
  std::vector<double> rmse_before, rmse_after;  // per joint in joints0 (rest excluded)
  model::Model fitted;                   // the model with the effect and re-fitted friction
  // Per joint: new friction table sets (same count as before) and the effect spec to add.
  std::vector<std::vector<model::FrictionSet>> new_sets;
  std::vector<std::vector<model::EffectSpec>> new_effect_params;  // updated existing effects
  std::vector<std::optional<model::EffectSpec>> added_spec;
  std::optional<model::PayloadDescription> payload;
  double explained = std::numeric_limits<double>::quiet_NaN();  // refit_friction: held-out explained
};
struct AddOptions {
  double rated_payload_kg = 0.0;  // as DiagnoseOptions
  const Prediction* prediction = nullptr;  // predict(m, log) when the caller has it (fit), else computed
};
// Errors: an unknown effect, an arm-level effect on one joint, a fit outside the bounds, ...
Result<AddResult> add_effect(const model::Model& m, const log::Log& log, const std::string& effect,
                             const std::vector<int>& joints0, const AddOptions& options = {});

// refit_friction: re-fits the friction joint0 already has, every term at once (no effect
// added): the table's fc, the linear parameters of its effects, and a Stribeck term's velocity
// and exponent on add's grid (the Stribeck term is then fitted whole, its old value added back
// to the residual), all jointly on the log's moving rows. The table's speed terms fv, fb, ft
// stay (identify's, over the whole speed range: free, they trade with a Stribeck shape).
// The case: a term fitted on a level another command moved since (a Stribeck extra fitted on
// the config's Coulomb, then `identify` re-fitted the Coulomb). The fit reports its held-out
// explained fraction (5 interleaved folds, nested over the shapes, as diagnose's claim); refused (an error)
// when it is below kClaimExplained or a refitted term breaks a bound (lab/plausibility.hpp,
// the Stribeck extra judged against the refitted Coulomb level). Not RT.
inline constexpr const char* kRefitFriction = "refit_friction";
Result<AddResult> refit_friction(const model::Model& m, const log::Log& log, int joint0, const AddOptions& options = {});

}  // namespace ff::ffmodel::lablib
