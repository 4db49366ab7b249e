// Plant files: what ffsim and the model lab's simulations run. A plant file is a robot file
// (the model the controller is given, same schema, or `robot_file: PATH` naming one) plus a
// top-level `truth:` section saying what the real arm differs in, its sensors, temperatures
// and drive-side settings. The schema is the tables in plant_loader.cpp; plant_schema_doc()
// prints them. Every problem is reported as FILE:LINE:COL: what was expected (errors in an
// included robot file name that file). Not RT (configure time); no exception leaves these
// functions.
//
// How the truth is made from the model (in this order, per joint):
//   - truth.mass_scale multiplies every link mass and inertia tensor (not the payload);
//   - truth.payload, if given, replaces the model's payload;
//   - friction_scale multiplies fc, fv, fb, ft of every eq. (9) set of the joint's table
//     (not the effects; a joint without sets must leave it at 1);
//   - effects are added; one whose name the model already has for that joint replaces it;
//     kt_ratio is shorthand for {effect: torque_constant, kt_ratio: X} (not both);
//     truth-only effects (lugre) are allowed, arm-wide ones (payload) are not.
// Rules beyond the per-key tables: truth.joints lists at most one entry per robot joint, in
// joint order, and an entry's name (optional) must be that joint's; the truth must build
// (model::Model::build, e.g. at most model::kMaxEffectsPerJoint effects per joint).
// robot_file is resolved relative to the plant file's directory (load_plant_text: relative to
// the directory part of `name`); with robot_file, the robot keys must not appear here.
#pragma once

#include "config/config_error.hpp"
#include "model/plant.hpp"
#include "model/robot_description.hpp"
#include "model/robot_model.hpp"

#include <chrono>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace ff::config {

// Drive-side settings of the emulated drives (ffsim): truth.drive in a plant file.
struct DriveSimSettings {
  std::chrono::milliseconds watchdog_timeout{10};  // no SYNC/RPDO for this long -> fault; 0: off
  double heartbeat_period_ms = 100;                // CANopen producer heartbeat; 0: none
};

struct PlantDescription {
  model::RobotDescription model;  // what the controller is given
  model::RobotDescription truth;  // the model with the truth section applied
  model::PlantOptions options;    // sensors, temperatures, integration (model::PlantSim)
  DriveSimSettings drive;
  std::string source_file;        // the plant file (model.source_file names the robot part)
};

struct PlantLoadResult {
  std::optional<PlantDescription> plant;  // set only when errors is empty
  std::vector<ConfigError> errors;        // plant-file errors in file order, then robot_file's
};

PlantLoadResult load_plant_file(const std::string& path);
PlantLoadResult load_plant_text(std::string_view text, const std::string& name);

// Builds both models (Model::build); false with *error ("model: ..." or "truth: ...").
bool build_plant(const PlantDescription& plant, std::optional<model::Model>& model,
                 std::optional<model::Model>& truth, std::string* error);

// The plant-file schema (the truth section; the robot keys are robot_schema_doc()),
// generated from the same tables that validate it.
std::string plant_schema_doc();

}  // namespace ff::config
