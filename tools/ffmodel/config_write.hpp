// Writing fitted values back into a robot file by splicing (config/splice.hpp): numbers are
// replaced in place, new keys and list items are inserted with the surrounding indentation,
// so the file keeps its structure and comments. Not RT.
#pragma once

#include "model/robot_description.hpp"

#include <optional>
#include <string>
#include <vector>

namespace ff::ffmodel {

struct JointEdit {
  // Replace the values of the friction table sets (same count as in the file), or, with
  // replace_sets, rewrite the whole sets list (identify: one set per temperature bin).
  std::optional<std::vector<model::FrictionSet>> sets;
  bool replace_sets = false;
  // New parameter values of effects already in the file (matched by effect name).
  std::vector<model::EffectSpec> effect_params;
  // An effect to append under friction.effects.
  std::optional<model::EffectSpec> add_effect;
  // New drive.kt_joint_Nm_per_A (identify's Kt calibration); the key must exist (schema: required).
  std::optional<double> kt_joint_Nm_per_A;
};

struct ConfigEdit {
  std::vector<std::optional<JointEdit>> joints;  // indexed by joint (0-based)
  std::optional<model::PayloadDescription> payload;
};

// Returns the new text; throws CliError(1) if the file's layout cannot be edited (e.g. a
// value that is not a plain scalar), naming the path. The result is re-parsed and loaded
// by the caller as a check.
std::string apply_config_edit(const std::string& text, const std::string& file, const ConfigEdit& edit);

// A flow mapping {effect: NAME, key: value, ...} of a spec (numbers as %.9g).
std::string effect_flow_text(const model::EffectSpec& spec);

}  // namespace ff::ffmodel
