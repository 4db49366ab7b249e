// Robot files: YAML -> model::RobotDescription (SI inside), every problem reported as
// FILE:LINE:COL: what was expected. The schema (keys, units, defaults, ranges) is the
// tables in robot_loader.cpp; robot_schema_doc() prints them. Not RT (configure time);
// no exception leaves these functions.
//
// Rules beyond the per-key table (all checked, with the offending node's position):
//   - 1..model::kMaxJoints joints; drive node_id unique, 1..127.
//   - dh.direction and drive.polarity are -1 or +1.
//   - limits: pos_min_deg < pos_max_deg, both within +-720 deg; speed_max_deg_s > 0;
//     compensation.teach_speed_limit_deg_s <= limits.speed_max_deg_s.
//   - peak_current_A >= rated_current_A.
//   - link inertia (about the COM, link-frame axes; xy, xz, yz are the off-diagonal
//     elements of the tensor matrix, as URDF's ixy): positive semi-definite, and the
//     principal moments satisfy the triangle inequality, both with a tolerance of
//     1e-9 * trace. A massless link (mass_kg: 0) is legal only with zero inertia (a frame
//     with nothing attached); a point mass (mass > 0, zero inertia) is legal.
//   - friction.sets, if the key is present, is non-empty and sorted by strictly increasing
//     temperature_C; omit it for a joint without an eq. (9) term.
//   - friction.effects: names and parameters from model::effect_catalog(); arm-scope
//     effects (payload) and plant-truth-only effects (lugre) are rejected in robot files.
//   - compensation.k in (0, 1] (paper 000 uses 0.9; 1.0 is allowed for experiments).
#pragma once

#include "config/config_error.hpp"
#include "config/schema.hpp"
#include "config/yaml_dom.hpp"
#include "model/robot_description.hpp"

#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace ff::config {

struct LoadResult {
  std::optional<model::RobotDescription> robot;  // set only when errors is empty
  std::vector<ConfigError> errors;               // every error found, in file order per section
};

// path: a regular file of at most kMaxConfigBytes.
LoadResult load_robot_file(const std::string& path);
LoadResult load_robot_text(std::string_view text, const std::string& name);

inline constexpr std::size_t kMaxConfigBytes = 4u << 20;  // 4 MiB: a robot file is a few kB

// The hook for other file kinds that embed a robot (a plant file: the robot keys plus a
// truth: section read by its own function with the same DOM and schema pieces). Reads
// the robot keys of the top-level mapping root into a description; other_top_level_keys
// are left to the caller. Returns nullopt when diag gained an error.
std::optional<model::RobotDescription> read_robot(
    const Node& root, Diagnostics& diag, std::span<const std::string_view> other_top_level_keys = {});

// The robot-file schema, generated from the same tables that validate it.
std::string robot_schema_doc();

// Pieces plant files reuse (same tables, same checks).
// The keys of a robot file's top level (robot, joints, flange, ...).
std::span<const std::string_view> robot_top_level_keys();
// A payload mapping {mass_kg, com_m, inertia_kg_m2} (the 'payload' and 'inertia' tables,
// with the inertia checks); node may be nullptr (no payload); parent positions errors.
model::PayloadDescription read_payload(const Node* node, const Node& parent, Diagnostics& diag);
// Reads a config file of at most kMaxConfigBytes into text; false with a message (no
// position: "cannot open the file", ...) otherwise. Never throws.
bool read_config_file(const std::string& path, std::string& text, std::string& error);

}  // namespace ff::config
