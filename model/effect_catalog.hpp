// The effect vocabulary of docs/design.md as one constexpr table: name, scope, parameters
// (name with unit, range, default), whether it is linear in its parameters, one sentence
// of physics. config/ validates EffectSpec against it; model/effects.hpp evaluates it;
// the model lab ranks candidates from it. Not RT (configure time only).
#pragma once

#include <array>
#include <limits>
#include <optional>
#include <span>
#include <string_view>

namespace ff::model {

enum class EffectKind {
  coulomb,
  viscous,
  velocity_poly,
  stribeck,
  temperature_viscous,
  position_ripple,
  inertia,
  payload,
  torque_constant,
  current_offset,
  torque_offset,
  load_friction,
  hysteresis,
  lugre,  // plant truth only: LuGre (Canudas de Wit 1995), the "other form" of hysteresis
};

enum class EffectScope { joint, arm };

struct EffectParamInfo {
  std::string_view name;  // carries the unit: fc_Nm, vs_rad_s, ...
  double min;
  double max;
  std::optional<double> default_value;  // nullopt: required
  std::string_view description;
};

struct EffectInfo {
  EffectKind kind;
  std::string_view name;
  EffectScope scope;
  bool linear;          // torque linear in the parameters (a regressor row exists)
  bool truth_only;      // accepted in a plant's truth: section, not in a controller model
  std::span<const EffectParamInfo> params;
  std::string_view physics;  // one sentence, used by diagnose and --help
};

// All effects, in docs/design.md order.
std::span<const EffectInfo> effect_catalog() noexcept;
const EffectInfo* find_effect(std::string_view name) noexcept;
const EffectInfo& effect_info(EffectKind kind) noexcept;

inline constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace ff::model
