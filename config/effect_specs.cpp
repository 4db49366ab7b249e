#include "config/effect_specs.hpp"

#include <algorithm>
#include <string>
#include <vector>

namespace ff::config {

std::optional<model::EffectSpec> read_effect_spec(const Node& item, const EffectRules& rules,
                                                  Diagnostics& diag) {
  if (!item.is_mapping()) {
    diag.error(item, "expected a mapping {effect: NAME, PARAMETER: value, ...} for an effect, got a " +
                         std::string(to_string(item.kind)));
    return std::nullopt;
  }
  const Node* name_node = item.find("effect");
  if (name_node == nullptr || !name_node->is_scalar() || name_node->is_null()) {
    diag.error(name_node ? *name_node : item, "expected 'effect: NAME' naming an effect of the catalogue");
    return std::nullopt;
  }
  std::vector<std::string_view> names;
  for (const model::EffectInfo& e : model::effect_catalog())
    if (rules.allow_truth_only || !e.truth_only) names.push_back(e.name);
  const model::EffectInfo* info = model::find_effect(name_node->value);
  if (info == nullptr) {
    diag.error(*name_node, "unknown effect '" + name_node->value + "'" +
                               did_you_mean_suffix(name_node->value, names));
    return std::nullopt;
  }
  if (info->truth_only && !rules.allow_truth_only) {
    diag.error(*name_node, "effect '" + name_node->value + "' is plant truth only, not allowed in " +
                               std::string(rules.where));
    return std::nullopt;
  }
  if (info->scope != rules.scope) {
    diag.error(*name_node,
               "effect '" + name_node->value + "' is " +
                   (info->scope == model::EffectScope::arm
                        ? "arm-wide: not allowed per joint (use " + std::string(rules.payload_section) + ")"
                        : std::string("per joint: not allowed in an arm-wide list")));
    return std::nullopt;
  }

  model::EffectSpec spec;
  spec.effect = name_node->value;
  bool ok = true;
  std::vector<std::string_view> param_names;
  for (const model::EffectParamInfo& p : info->params) param_names.push_back(p.name);
  std::vector<std::string_view> suggested;  // a typo explains the missing parameter: report it once
  for (const MapEntry& e : item.entries) {
    if (e.key.value == "effect") continue;
    const model::EffectParamInfo* p = nullptr;
    for (const model::EffectParamInfo& q : info->params)
      if (q.name == e.key.value) p = &q;
    if (p == nullptr) {
      const auto m = did_you_mean(e.key.value, param_names);
      if (m) suggested.push_back(*m);
      diag.error(e.key, "unknown parameter '" + e.key.value + "' of effect '" + spec.effect + "'" +
                            (m ? " (did you mean '" + std::string(*m) + "'?)" : std::string()));
      ok = false;
      continue;
    }
    const Node& v = e.value;
    const std::optional<double> x =
        v.is_scalar() && v.style == ScalarStyle::plain ? parse_number(v.value) : std::nullopt;
    if (!x) {
      diag.error(v, "expected a finite number for '" + e.key.value + "' (" +
                        std::string(p->description) + ")");
      ok = false;
      continue;
    }
    if (*x < p->min || *x > p->max) {
      Key k{.name = p->name, .min = p->min, .max = p->max};
      diag.error(v, "expected '" + e.key.value + "' in " + range_text(k) + ", got " + v.value);
      ok = false;
      continue;
    }
    spec.params[e.key.value] = *x;
  }
  for (const model::EffectParamInfo& p : info->params) {
    if (spec.params.count(std::string(p.name)) != 0) continue;
    if (p.default_value) {
      spec.params[std::string(p.name)] = *p.default_value;
    } else if (item.find(p.name) == nullptr &&
               std::find(suggested.begin(), suggested.end(), p.name) == suggested.end()) {
      diag.error(item, "missing required parameter '" + std::string(p.name) + "' (" +
                           std::string(p.description) + ") of effect '" + spec.effect + "'");
      ok = false;
    }
  }
  if (!ok) return std::nullopt;
  return spec;
}

}  // namespace ff::config
