#include "config/plant_loader.hpp"

#include "config/effect_specs.hpp"
#include "config/robot_loader.hpp"
#include "config/schema.hpp"
#include "config/yaml_dom.hpp"

#include <algorithm>
#include <filesystem>

namespace ff::config {
namespace {

using model::EffectSpec;
using model::JointDescription;
using model::PlantJointOptions;
using model::RobotDescription;

// ---------------------------------------------------------------------------------------
// The schema: one table per section. Ranges are in the key's own unit.

constexpr Key kPlantTopKeys[] = {
    {.name = "robot_file", .type = Type::string,
     .description = "take the robot (model) keys from this robot file, relative to the plant "
                    "file's directory; otherwise they are written here"},
    {.name = "truth", .type = Type::mapping, .required = true, .section = "truth",
     .description = "how the real arm differs from the model, sensors, temperatures, drives"},
};
constexpr Section kPlantTop{kTopLevel, kPlantTopKeys,
                            "Top level of a plant file: the robot keys (robot schema) or robot_file, "
                            "plus truth."};

constexpr Key kTruthKeys[] = {
    {.name = "seed", .type = Type::integer, .default_number = 1, .min = 0, .max = 9007199254740992.0,
     .description = "random seed of the sensor noise"},
    {.name = "substeps", .type = Type::integer, .default_number = 4, .min = 1, .max = 64,
     .description = "plant integration substeps per period"},
    {.name = "ambient_C", .unit = kCelsius, .default_number = 25, .min = -50, .max = 200,
     .description = "ambient temperature the joints cool to"},
    {.name = "initial_temperature_C", .unit = kCelsius, .default_number = 25, .min = -50,
     .max = 200, .description = "joint temperature at start"},
    {.name = "stick_velocity_rad_s", .unit = kRadPerS, .default_number = 1e-4, .min = 0,
     .max = 1, .min_open = true, .description = "below this a reversing joint sticks"},
    {.name = "mass_scale", .default_number = 1, .min = 0.5, .max = 2, .min_open = true,
     .max_open = true, .description = "every link mass and inertia x this (not the payload)"},
    {.name = "payload", .type = Type::mapping, .section = "payload",
     .description = "the true payload, replaces the model's (robot schema); default the model's"},
    {.name = "drive", .type = Type::mapping, .section = "truth drive",
     .description = "drive-side settings of the emulated drives"},
    {.name = "joints", .type = Type::sequence, .section = "truth joint",
     .description = "per joint, in joint order; may be shorter than the robot's joint list"},
};
constexpr Section kTruth{"truth", kTruthKeys,
                         "The real arm behind the drives (model::PlantSim, model::PlantOptions)."};

constexpr Key kTruthDriveKeys[] = {
    {.name = "watchdog_timeout_ms", .type = Type::integer, .unit = kMs, .default_number = 10,
     .min = 0, .max = 60000,
     .description = "a drive faults after this long without SYNC or set-point; 0: no watchdog"},
    {.name = "heartbeat_period_ms", .unit = kMs, .default_number = 100, .min = 0, .max = 65535,
     .description = "CANopen producer heartbeat period; 0: none"},
};
constexpr Section kTruthDrive{"truth drive", kTruthDriveKeys, "Emulated drives (ffsim)."};

constexpr Key kTruthJointKeys[] = {
    {.name = "name", .type = Type::string,
     .description = "must be the name of the robot joint at this position"},
    {.name = "friction_scale", .default_number = 1, .min = 0, .max = 10,
     .description = "fc, fv, fb, ft of every eq. (9) set of the true table x this"},
    {.name = "kt_ratio", .default_number = 1, .min = 0.1, .max = 10,
     .description = "true Kt / model Kt: shorthand for {effect: torque_constant, kt_ratio: X}"},
    {.name = "effects", .type = Type::sequence,
     .description = "added to the true friction, any effect of the vocabulary incl. lugre "
                    "(not payload); replaces the model's effect of the same name"},
    {.name = "breakaway_Nm", .type = Type::number_or_auto, .unit = kNm,
     .default_text = "auto", .min = 0, .max = 5000,
     .description = "static friction; auto = friction at creeping speed"},
    {.name = "current_noise_A", .unit = kAmpere, .min = 0, .max = 100,
     .description = "standard deviation of the measured current"},
    {.name = "current_quantum_A", .unit = kAmpere, .min = 0, .max = 100,
     .description = "resolution of the measured current; 0 = none"},
    {.name = "velocity_noise_rad_s", .unit = kRadPerS, .min = 0, .max = 100,
     .description = "standard deviation of the measured velocity"},
    {.name = "encoder_quantum_rad", .type = Type::number_or_auto, .unit = kRad,
     .default_text = "auto", .min = 0, .max = 1,
     .description = "position resolution; auto = 2 pi / (encoder_counts_per_rev gear_ratio); 0 = none"},
    {.name = "current_bandwidth_Hz", .unit = kHz, .default_number = 1000, .min = 0, .max = 1e6,
     .min_open = true, .description = "current loop bandwidth (first order)"},
    {.name = "winding_resistance_ohm", .unit = kOhm, .default_number = 1, .min = 0, .max = 1000,
     .description = "copper loss R I^2 heats the joint"},
    {.name = "thermal_capacity_J_per_K", .unit = kJPerK, .default_number = 3000, .min = 0,
     .max = 1e7, .min_open = true, .description = "heat capacity of the joint"},
    {.name = "thermal_resistance_K_per_W", .unit = kKPerW, .default_number = 0.4, .min = 0,
     .max = 100, .min_open = true, .description = "joint to ambient"},
};
constexpr Section kTruthJoint{"truth joint", kTruthJointKeys,
                              "One joint of the truth: what differs from the model, and its sensors."};

constexpr const Section* kAllSections[] = {&kPlantTop, &kTruth, &kTruthDrive, &kTruthJoint};

constexpr double kTwoPi = 6.28318530717958647692;

// Adds spec to effects, replacing an effect of the same name.
void merge_effect(std::vector<EffectSpec>& effects, EffectSpec spec) {
  for (EffectSpec& e : effects)
    if (e.effect == spec.effect) {
      e = std::move(spec);
      return;
    }
  effects.push_back(std::move(spec));
}

// One truth.joints entry (item may be nullptr: defaults). mj/tj (model and truth joint) are
// nullptr when the robot part failed to load: then only the entry itself is checked.
void read_truth_joint(const Node* item, const Node& parent, std::size_t index,
                      const JointDescription* mj, JointDescription* tj, PlantJointOptions& o,
                      Diagnostics& d) {
  const Fields f(item, kTruthJoint, d, &parent);
  if (mj != nullptr && f.has("name") && f.text("name") != mj->name)
    d.error(f.where("name"), "expected joint name '" + mj->name + "' (truth.joints are in joint order: entry " +
                                 std::to_string(index + 1) + " is joint '" + mj->name + "'), got '" +
                                 f.text("name") + "'");

  o.breakaway_Nm = f.is_auto("breakaway_Nm") ? -1.0 : f.number("breakaway_Nm");
  if (!f.is_auto("encoder_quantum_rad"))
    o.encoder_quantum_rad = f.number("encoder_quantum_rad");
  else if (mj != nullptr && mj->encoder_counts_per_rev > 0.0 && mj->gear_ratio > 0.0)
    o.encoder_quantum_rad = kTwoPi / (mj->encoder_counts_per_rev * mj->gear_ratio);
  o.current_noise_A = f.number("current_noise_A");
  o.current_quantum_A = f.number("current_quantum_A");
  o.velocity_noise_rad_s = f.number("velocity_noise_rad_s");
  o.current_bandwidth_Hz = f.number("current_bandwidth_Hz");
  o.winding_resistance_ohm = f.number("winding_resistance_ohm");
  o.thermal_capacity_J_per_K = f.number("thermal_capacity_J_per_K");
  o.thermal_resistance_K_per_W = f.number("thermal_resistance_K_per_W");

  std::vector<EffectSpec> added;
  if (const Node* list = f.node("effects")) {
    const EffectRules rules{.scope = model::EffectScope::joint, .allow_truth_only = true,
                            .where = "a plant truth", .payload_section = "'truth.payload'"};
    for (const Node& e : list->items) {
      std::optional<EffectSpec> spec = read_effect_spec(e, rules, d);
      if (!spec) continue;
      const bool twice = std::any_of(added.begin(), added.end(),
                                     [&](const EffectSpec& a) { return a.effect == spec->effect; });
      if (twice) {
        d.error(*e.find("effect"), "effect '" + spec->effect + "' given twice for this joint: merge the entries");
        continue;
      }
      added.push_back(std::move(*spec));
    }
  }
  if (f.has("kt_ratio")) {
    if (std::any_of(added.begin(), added.end(),
                    [](const EffectSpec& a) { return a.effect == "torque_constant"; })) {
      d.error(f.where("kt_ratio"),
              "kt_ratio and a torque_constant effect both given for this joint: keep one");
    } else {
      added.push_back(EffectSpec{"torque_constant", {{"kt_ratio", f.number("kt_ratio")}}});
    }
  }
  if (tj == nullptr) return;

  const double scale = f.number("friction_scale");
  if (f.has("friction_scale") && scale != 1.0 && tj->friction.sets.empty())
    d.error(f.where("friction_scale"), "friction_scale scales the eq. (9) table, and joint '" + tj->name +
                                           "' has no friction sets (add a coulomb/viscous effect instead)");
  for (model::FrictionSet& s : tj->friction.sets) {
    s.fc *= scale;
    s.fv *= scale;
    s.fb *= scale;
    s.ft *= scale;
  }
  for (EffectSpec& spec : added) merge_effect(tj->effects, std::move(spec));
  if (tj->effects.size() > static_cast<std::size_t>(model::kMaxEffectsPerJoint))
    d.error(f.where("effects"), "joint '" + tj->name + "' has " + std::to_string(tj->effects.size()) +
                                    " effects in the truth (model's and truth's), at most " +
                                    std::to_string(model::kMaxEffectsPerJoint));
}

// The truth: section. model is nullptr when the robot part failed (then only the section's
// own keys are checked).
void read_truth(const Node& tn, const RobotDescription* model, Diagnostics& d, PlantDescription& out) {
  const Fields t(&tn, kTruth, d);
  model::PlantOptions& o = out.options;
  o.seed = static_cast<std::uint64_t>(t.integer("seed"));
  o.substeps = static_cast<int>(t.integer("substeps"));
  o.ambient_C = t.number("ambient_C");
  o.initial_temperature_C = t.number("initial_temperature_C");
  o.stick_velocity_rad_s = t.number("stick_velocity_rad_s");

  const Fields drv(t.node("drive"), kTruthDrive, d, &tn);
  out.drive.watchdog_timeout = std::chrono::milliseconds(drv.integer("watchdog_timeout_ms"));
  out.drive.heartbeat_period_ms = drv.raw_number("heartbeat_period_ms");

  std::optional<model::PayloadDescription> payload;
  if (const Node* p = t.node("payload")) payload = read_payload(p, tn, d);

  const std::size_t n = model != nullptr ? model->joints.size() : 0;
  const Node* joints = t.node("joints");
  if (model != nullptr && joints != nullptr && joints->items.size() > n)
    d.error(*joints, "expected at most " + std::to_string(n) +
                         " entries in truth.joints (one per robot joint, in order), got " +
                         std::to_string(joints->items.size()));
  if (model == nullptr) {
    if (joints != nullptr)
      for (std::size_t i = 0; i < joints->items.size() && i < o.joint.size(); ++i)
        read_truth_joint(&joints->items[i], tn, i, nullptr, nullptr, o.joint[i], d);
    return;
  }

  out.model = *model;
  out.truth = *model;
  const double mass_scale = t.number("mass_scale");
  for (JointDescription& j : out.truth.joints) {
    j.mass_kg *= mass_scale;
    j.inertia_com_kg_m2 *= mass_scale;
  }
  if (payload) out.truth.payload = *payload;
  for (std::size_t i = 0; i < n && i < o.joint.size(); ++i) {
    const Node* item = joints != nullptr && i < joints->items.size() ? &joints->items[i] : nullptr;
    read_truth_joint(item, joints != nullptr ? *joints : tn, i, &model->joints[i], &out.truth.joints[i],
                     o.joint[i], d);
  }
  if (!d.ok()) return;
  std::string error;
  if (!model::Model::build(out.truth, &error))
    d.error(tn, "the truth does not build a model: " + error);
}

void sort_by_position(std::vector<ConfigError>& errors) {
  std::stable_sort(errors.begin(), errors.end(), [](const ConfigError& a, const ConfigError& b) {
    return a.line != b.line ? a.line < b.line : a.col < b.col;
  });
}

PlantLoadResult load(std::string_view text, const std::string& name) {
  PlantLoadResult result;
  DomResult dom = parse_yaml(text, name);
  if (!dom.errors.empty()) {
    result.errors = std::move(dom.errors);
    return result;
  }
  Diagnostics d(name);
  if (dom.root == nullptr || dom.root->is_null() || !dom.root->is_mapping()) {
    const std::string got = dom.root == nullptr || dom.root->is_null()
                                ? std::string("an empty file")
                                : std::string("a ") + to_string(dom.root->kind);
    d.error(dom.root && !dom.root->is_null() ? dom.root->line : 1,
            dom.root && !dom.root->is_null() ? dom.root->col : 1,
            "expected a mapping with the robot keys (or robot_file) and 'truth' at the top level, got " +
                got);
    result.errors = std::move(d.errors());
    return result;
  }
  const Node& root = *dom.root;
  const std::span<const std::string_view> robot_keys = robot_top_level_keys();
  const bool included = root.find("robot_file") != nullptr;

  // Each unknown top-level key is reported once, by the reader whose keys it resembles
  // (then that reader also knows not to report the key it suggests as missing): read_robot
  // for a misspelt robot key of an inline robot, the plant's table otherwise. With
  // robot_file, robot keys are an error.
  std::vector<std::string_view> candidates(robot_keys.begin(), robot_keys.end());
  for (const Key& k : kPlantTop.keys) candidates.push_back(k.name);
  std::vector<std::string_view> robot_skips;                                     // read_robot leaves these
  std::vector<std::string_view> plant_skips(robot_keys.begin(), robot_keys.end());  // and we these
  for (const MapEntry& e : root.entries) {
    const std::string_view k = e.key.value;
    if (std::find(robot_keys.begin(), robot_keys.end(), k) != robot_keys.end()) {
      if (included)
        d.error(e.key, "robot key '" + e.key.value +
                           "' next to robot_file: the robot comes from robot_file (remove one of them)");
      continue;
    }
    const auto m = did_you_mean(k, candidates);
    const bool robot_typo = !included && m && std::find(robot_keys.begin(), robot_keys.end(), *m) !=
                                                  robot_keys.end();
    (robot_typo ? plant_skips : robot_skips).push_back(k);
  }
  const Fields top(&root, kPlantTop, d, nullptr, plant_skips);

  std::optional<RobotDescription> robot;
  std::vector<ConfigError> robot_errors;  // errors of an included robot file (its own name)
  if (!included) {
    robot = read_robot(root, d, robot_skips);
    if (robot) robot->source_file = name;
  } else if (top.has("robot_file")) {
    const std::string& written = top.node("robot_file")->value;
    std::filesystem::path p(written);
    if (p.is_relative()) p = std::filesystem::path(name).parent_path() / p;
    const std::string path = p.lexically_normal().string();
    LoadResult lr = load_robot_file(path);
    if (lr.robot) {
      robot = std::move(lr.robot);
    } else if (lr.errors.size() == 1 && lr.errors.front().line == 0) {
      // Unreadable: say so where the plant file names it.
      d.error(*top.node("robot_file"),
              "cannot load robot_file '" + written + "' (" + path + "): " + lr.errors.front().message);
    } else {
      robot_errors = std::move(lr.errors);
    }
  }

  PlantDescription plant;
  plant.source_file = name;
  if (const Node* tn = top.node("truth")) read_truth(*tn, robot ? &*robot : nullptr, d, plant);

  result.errors = std::move(d.errors());
  sort_by_position(result.errors);
  result.errors.insert(result.errors.end(), robot_errors.begin(), robot_errors.end());
  if (result.errors.empty() && robot) result.plant = std::move(plant);
  return result;
}

}  // namespace

PlantLoadResult load_plant_text(std::string_view text, const std::string& name) {
  try {
    return load(text, name);
  } catch (const std::exception& e) {  // bad_alloc, filesystem_error: report, never throw
    PlantLoadResult r;
    r.errors.push_back({name, 0, 0, std::string("cannot load: ") + e.what()});
    return r;
  }
}

PlantLoadResult load_plant_file(const std::string& path) {
  std::string text, error;
  if (!read_config_file(path, text, error)) {
    PlantLoadResult r;
    r.errors.push_back({path, 0, 0, error});
    return r;
  }
  return load_plant_text(text, path);
}

bool build_plant(const PlantDescription& plant, std::optional<model::Model>& model,
                 std::optional<model::Model>& truth, std::string* error) {
  std::string e;
  model = model::Model::build(plant.model, &e);
  if (!model) {
    if (error) *error = "model: " + e;
    return false;
  }
  truth = model::Model::build(plant.truth, &e);
  if (!truth) {
    model.reset();
    if (error) *error = "truth: " + e;
    return false;
  }
  return true;
}

std::string plant_schema_doc() {
  std::string out =
      "# Plant file schema (keys carry their units; the loader converts to SI)\n\n"
      "A plant file is a robot file (forcefreed --help-config) or `robot_file: PATH`, plus `truth:`.\n\n";
  for (const Section* s : kAllSections) out += describe_section(*s) + "\n";
  out += "## truth joint effects\n{effect: NAME, PARAMETER: value, ...}; NAME any per-joint effect "
         "of the catalogue, truth-only ones included:\n";
  for (const model::EffectInfo& e : model::effect_catalog()) {
    if (e.scope != model::EffectScope::joint) continue;
    // Appends, not "literal" + string: GCC 12 false -Wrestrict (PR 105329).
    out.append("  ").append(e.name).append(":");
    for (const model::EffectParamInfo& p : e.params)
      out.append(" ").append(p.name).append(p.default_value ? "" : "*").append(" ").append(range_text(
          Key{.name = p.name, .min = p.min, .max = p.max}));
    out.append(e.truth_only ? " (truth only)" : "").append("\n");
  }
  out += "  (* = required)\n";
  return out;
}

}  // namespace ff::config
