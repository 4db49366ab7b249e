// Reading effect specifications ({effect: NAME, PARAM_unit: value, ...}) against
// model::effect_catalog(): shared by robot files (friction.effects) and plant
// files (truth:), which differ only in the rules passed in. Not RT.
#pragma once

#include "config/schema.hpp"
#include "config/yaml_dom.hpp"
#include "model/effect_catalog.hpp"
#include "model/robot_description.hpp"

#include <optional>
#include <string_view>

namespace ff::config {

struct EffectRules {
  model::EffectScope scope = model::EffectScope::joint;  // where the list sits
  bool allow_truth_only = false;                         // plant truth: yes; robot file: no
  std::string_view where = "a robot file";               // for messages
  std::string_view payload_section = "the top-level 'payload' section";  // where a payload goes
};

// Validates one list item; returns the spec when it is valid (errors go to diag).
std::optional<model::EffectSpec> read_effect_spec(const Node& item, const EffectRules& rules,
                                                  Diagnostics& diag);

}  // namespace ff::config
