// add: fits one effect together with the joint's existing linear friction parameters (joint
// level) or one payload over the given joints (arm level), in the physical forms of
// docs/lab-effects.md (hysteresis replaces the Coulomb term; torque_constant leaves a friction
// table in A alone). A fit outside the physical bounds (lab/plausibility.hpp) is refused.
// Not RT.
#pragma once

#include "model/robot_model.hpp"
#include "tools/ffmodel/lab/predict.hpp"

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
};
struct AddOptions {
  double rated_payload_kg = 0.0;  // as DiagnoseOptions
  const Prediction* prediction = nullptr;  // predict(m, log) when the caller has it (fit), else computed
};
// Errors: an unknown effect, an arm-level effect on one joint, a fit outside the bounds, ...
Result<AddResult> add_effect(const model::Model& m, const log::Log& log, const std::string& effect,
                             const std::vector<int>& joints0, const AddOptions& options = {});

}  // namespace ff::ffmodel::lablib
