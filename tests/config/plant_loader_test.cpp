// Plant files: every shipped plant loads and its truth differs from its model exactly as
// written; every rejection reason has a fixture in tests/fixtures/plants/ and one row below
// (file, line, column, key phrase); demo.yaml drives a PlantSim (brakes hold, gravity pulls).
#include "config/plant_loader.hpp"
#include "tests/support/fifo_without_writer.hpp"

#include "config/robot_loader.hpp"
#include "model/kinematics.hpp"
#include "model/plant.hpp"
#include "model/rnea.hpp"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <future>
#include <fstream>
#include <ostream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace {

using ff::config::format_error;
using ff::config::format_errors;
using ff::config::load_plant_file;
using ff::config::load_plant_text;
using ff::config::PlantDescription;
using ff::config::PlantLoadResult;
using ff::model::EffectSpec;

using namespace std::chrono_literals;

constexpr double kTwoPi = 6.28318530717958647692;

const std::string kSource = FF_SOURCE_DIR;
const std::string kFixtures = kSource + "/tests/fixtures/plants/";
const std::string kPlants = kSource + "/config/plants/";

PlantDescription load_or_fail(const std::string& path) {
  const PlantLoadResult r = load_plant_file(path);
  EXPECT_TRUE(r.plant) << format_errors(r.errors);
  return r.plant ? *r.plant : PlantDescription{};
}

const EffectSpec* find(const std::vector<EffectSpec>& effects, const std::string& name) {
  for (const EffectSpec& e : effects)
    if (e.effect == name) return &e;
  return nullptr;
}

// ---------------------------------------------------------------------------------------
// Rejections.

struct Rejection {
  const char* test_name;
  const char* file;
  const char* error_file;  // nullptr: the fixture itself; else relative to tests/fixtures/
  int line, col;
  const char* phrase;
};

const Rejection kRejections[] = {
    {"rejects_unknown_truth_key_with_suggestion", "unknown_truth_key.yaml", nullptr, 5, 3,
     "unknown key 'substep' in 'truth' (did you mean 'substeps'?)"},
    {"rejects_misspelt_truth_section_with_suggestion", "inline_truth_typo.yaml", nullptr, 10, 1,
     "unknown top-level key 'trut' (did you mean 'truth'?)"},
    {"rejects_misspelt_inline_robot_key_once", "misspelt_inline_robot_key.yaml", nullptr, 3, 1,
     "unknown top-level key 'jonts' (did you mean 'joints'?)"},
    {"rejects_plant_without_truth", "missing_truth.yaml", nullptr, 2, 1,
     "missing required key 'truth' (a mapping)"},
    {"rejects_payload_effect_per_joint", "payload_effect_per_joint.yaml", nullptr, 6, 26,
     "effect 'payload' is arm-wide: not allowed per joint (use 'truth.payload')"},
    {"rejects_negative_noise", "negative_noise.yaml", nullptr, 5, 35,
     "expected 'current_noise_A' in [0, 100] A, got -0.01"},
    {"rejects_joint_name_out_of_order", "joint_name_mismatch.yaml", nullptr, 6, 14,
     "expected joint name 'J2' (truth.joints are in joint order: entry 2 is joint 'J2'), got 'J3'"},
    {"rejects_zero_substeps", "substeps_zero.yaml", nullptr, 4, 13,
     "expected 'substeps' in [1, 64] (an integer), got 0"},
    {"rejects_missing_robot_file", "bad_robot_file.yaml", nullptr, 2, 13,
     "cannot load robot_file '../no-such-robot.yaml'"},
    {"reports_errors_of_the_included_robot_file_in_that_file", "error_in_robot_file.yaml",
     "config/negative_mass.yaml", 9, 16, "expected 'mass_kg' in [0, 500] kg, got -30"},
    {"rejects_robot_keys_next_to_robot_file", "robot_key_next_to_robot_file.yaml", nullptr, 3, 1,
     "robot key 'compensation' next to robot_file"},
    {"rejects_more_truth_joints_than_robot_joints", "too_many_truth_joints.yaml", nullptr, 4, 11,
     "expected at most 6 entries in truth.joints"},
    {"rejects_kt_ratio_together_with_torque_constant", "kt_ratio_and_torque_constant.yaml", nullptr,
     6, 17, "kt_ratio and a torque_constant effect both given"},
    {"rejects_mass_scale_at_the_open_bound", "mass_scale_out_of_range.yaml", nullptr, 4, 15,
     "expected 'mass_scale' in (0.5, 2), got 2"},
    {"rejects_zero_current_bandwidth", "zero_current_bandwidth.yaml", nullptr, 5, 40,
     "expected 'current_bandwidth_Hz' in (0, 1e+06] Hz, got 0"},
    {"rejects_breakaway_other_than_number_or_auto", "breakaway_not_auto.yaml", nullptr, 5, 32,
     "expected auto or a number in Nm for 'breakaway_Nm', got 'automatic'"},
    {"rejects_the_same_truth_effect_twice", "duplicate_truth_effect.yaml", nullptr, 8, 20,
     "effect 'stribeck' given twice for this joint"},
    {"rejects_friction_scale_of_a_joint_without_table", "friction_scale_without_table.yaml", nullptr,
     17, 34, "friction_scale scales the eq. (9) table, and joint 'A1' has no friction sets"},
    // Physical ranges (hole 10): finite but absurd numbers, one fixture per key.
    {"rejects_absurd_truth_payload_mass", "absurd_payload_mass.yaml", nullptr, 4, 22,
     "expected 'mass_kg' in [0, 1000] kg, got 1e300"},
    {"rejects_absurd_breakaway", "absurd_breakaway.yaml", nullptr, 6, 32,
     "expected 'breakaway_Nm' in [0, 5000] Nm, got 1e308"},
    {"rejects_absurd_current_noise", "absurd_current_noise.yaml", nullptr, 6, 53,
     "expected 'current_noise_A' in [0, 100] A, got 1e308"},
    {"rejects_absurd_current_quantum", "absurd_current_quantum.yaml", nullptr, 6, 79,
     "expected 'current_quantum_A' in [0, 100] A, got 1e308"},
    {"rejects_absurd_velocity_noise", "absurd_velocity_noise.yaml", nullptr, 7, 30,
     "expected 'velocity_noise_rad_s' in [0, 100] rad/s, got 1e308"},
    {"rejects_absurd_encoder_quantum", "absurd_encoder_quantum.yaml", nullptr, 7, 59,
     "expected 'encoder_quantum_rad' in [0, 1] rad, got 1e308"},
    {"rejects_absurd_winding_resistance", "absurd_winding_resistance.yaml", nullptr, 8, 42,
     "expected 'winding_resistance_ohm' in [0, 1000] ohm, got 1e308"},
    {"rejects_absurd_thermal_capacity", "absurd_thermal_capacity.yaml", nullptr, 8, 71,
     "expected 'thermal_capacity_J_per_K' in (0, 1e+07] J/K, got 1e308"},
    {"rejects_absurd_thermal_resistance", "absurd_thermal_resistance.yaml", nullptr, 8, 105,
     "expected 'thermal_resistance_K_per_W' in (0, 100] K/W, got 1e308"},
    {"rejects_absurd_truth_effect_parameter", "absurd_truth_effect_parameter.yaml", nullptr, 9, 50,
     "expected 'delta_fs_Nm' in [0, 5000], got 1e308"},
};

void PrintTo(const Rejection& r, std::ostream* os) { *os << r.file; }

class PlantFileRejection : public ::testing::TestWithParam<Rejection> {};

TEST_P(PlantFileRejection, reports_exactly_one_error_at_the_offending_node) {
  const Rejection& r = GetParam();
  const std::string path = kFixtures + r.file;
  const PlantLoadResult result = load_plant_file(path);
  EXPECT_FALSE(result.plant.has_value());
  ASSERT_EQ(result.errors.size(), 1u) << format_errors(result.errors);
  const auto& e = result.errors.front();
  const std::string expected_file =
      r.error_file == nullptr
          ? path
          : std::filesystem::path(kSource + "/tests/fixtures/" + r.error_file).lexically_normal().string();
  EXPECT_EQ(e.file, expected_file);
  EXPECT_EQ(e.line, r.line) << format_error(e);
  EXPECT_EQ(e.col, r.col) << format_error(e);
  EXPECT_NE(e.message.find(r.phrase), std::string::npos) << format_error(e);
}

INSTANTIATE_TEST_SUITE_P(fixtures, PlantFileRejection, ::testing::ValuesIn(kRejections),
                         [](const ::testing::TestParamInfo<Rejection>& p) {
                           return std::string(p.param.test_name);
                         });

TEST(PlantFileFixtures, every_fixture_has_a_row_and_every_row_a_fixture) {
  std::set<std::string> files;
  for (const auto& entry : std::filesystem::directory_iterator(kFixtures))
    if (entry.path().extension() == ".yaml") files.insert(entry.path().filename().string());
  std::set<std::string> rows;
  for (const Rejection& r : kRejections) rows.insert(r.file);
  EXPECT_EQ(files, rows);
}

TEST(PlantLoader, reports_unreadable_files_without_throwing) {
  const PlantLoadResult dir = load_plant_file(kPlants);
  ASSERT_EQ(dir.errors.size(), 1u);
  EXPECT_NE(dir.errors[0].message.find("a directory"), std::string::npos);
  const PlantLoadResult none = load_plant_file(kPlants + "no-such-plant.yaml");
  ASSERT_EQ(none.errors.size(), 1u);
  EXPECT_EQ(none.errors[0].message, "cannot open the file: No such file or directory");
  const PlantLoadResult empty = load_plant_text("", "x.yaml");
  ASSERT_EQ(empty.errors.size(), 1u);
  EXPECT_NE(empty.errors[0].message.find("got an empty file"), std::string::npos);
  const PlantLoadResult list = load_plant_text("- 1\n", "x.yaml");
  ASSERT_EQ(list.errors.size(), 1u);
  EXPECT_NE(list.errors[0].message.find("got a list"), std::string::npos)
      << format_errors(list.errors);
}

TEST(PlantLoader, resolves_robot_file_relative_to_the_name_of_a_text) {
  const std::string text = "robot_file: ../robots/industrial-6kg-1400mm.yaml\ntruth: {}\n";
  const PlantLoadResult r = load_plant_text(text, kPlants + "in-memory.yaml");
  ASSERT_TRUE(r.plant) << format_errors(r.errors);
  EXPECT_EQ(r.plant->model.joints.size(), 6u);
  EXPECT_EQ(r.plant->source_file, kPlants + "in-memory.yaml");
}

// ---------------------------------------------------------------------------------------
// Defaults and how the truth is made.

// A robot written inline, with a model Stribeck on A1 (to be replaced by the truth's).
const char* const kInline = R"(robot: {name: two-joint}
joints:
  - name: A1
    dh: {alpha_deg: 0, a_m: 0, d_m: 0.3, direction: 1}
    limits: {pos_min_deg: -90, pos_max_deg: 90, speed_max_deg_s: 90}
    drive: {node_id: 1, kt_joint_Nm_per_A: 10, rated_current_A: 2, peak_current_A: 6,
            encoder_counts_per_rev: 4096, gear_ratio: 100, polarity: 1}
    link: {mass_kg: 2, com_m: [0.1, 0, 0], inertia_kg_m2: {xx: 0.01, yy: 0.02, zz: 0.02}}
    friction:
      effort_unit: Nm
      velocity_unit: rad_s
      sets: [{temperature_C: 25, fc: 1.0, fv: 0.5, fb: 0.1, ft: 0.01}]
      effects: [{effect: stribeck, delta_fs_Nm: 0.3, vs_rad_s: 0.01}]
  - name: A2
    dh: {alpha_deg: 90, a_m: 0.2, d_m: 0, direction: 1}
    limits: {pos_min_deg: -90, pos_max_deg: 90, speed_max_deg_s: 90}
    drive: {node_id: 2, kt_joint_Nm_per_A: 5, rated_current_A: 2, peak_current_A: 6,
            encoder_counts_per_rev: 1000, gear_ratio: 50, polarity: 1}
    link: {mass_kg: 1, com_m: [0.1, 0, 0], inertia_kg_m2: {xx: 0.01, yy: 0.01, zz: 0.01}}
)";

TEST(PlantLoader, empty_truth_gives_the_plant_defaults_and_the_drive_encoders) {
  const PlantLoadResult r = load_plant_text(std::string(kInline) + "truth: {}\n", "inline.yaml");
  ASSERT_TRUE(r.plant) << format_errors(r.errors);
  const PlantDescription& p = *r.plant;
  const ff::model::PlantOptions defaults;
  EXPECT_EQ(p.options.seed, defaults.seed);
  EXPECT_EQ(p.options.substeps, defaults.substeps);
  EXPECT_EQ(p.options.ambient_C, defaults.ambient_C);
  EXPECT_EQ(p.options.initial_temperature_C, defaults.initial_temperature_C);
  EXPECT_EQ(p.options.stick_velocity_rad_s, defaults.stick_velocity_rad_s);
  EXPECT_EQ(p.drive.watchdog_timeout, 10ms);
  EXPECT_EQ(p.drive.heartbeat_period_ms, 100.0);
  for (int j = 0; j < 2; ++j) {
    const auto& o = p.options.joint[static_cast<std::size_t>(j)];
    const ff::model::PlantJointOptions d;
    EXPECT_LT(o.breakaway_Nm, 0.0);  // auto
    EXPECT_EQ(o.current_noise_A, d.current_noise_A);
    EXPECT_EQ(o.current_bandwidth_Hz, d.current_bandwidth_Hz);
    EXPECT_EQ(o.thermal_capacity_J_per_K, d.thermal_capacity_J_per_K);
    EXPECT_EQ(o.thermal_resistance_K_per_W, d.thermal_resistance_K_per_W);
    EXPECT_EQ(o.winding_resistance_ohm, d.winding_resistance_ohm);
  }
  EXPECT_DOUBLE_EQ(p.options.joint[0].encoder_quantum_rad, kTwoPi / (4096.0 * 100.0));
  EXPECT_DOUBLE_EQ(p.options.joint[1].encoder_quantum_rad, kTwoPi / (1000.0 * 50.0));
  // No changes: the truth is the model.
  EXPECT_EQ(p.truth.joints[0].friction.sets[0].fc, p.model.joints[0].friction.sets[0].fc);
  EXPECT_EQ(p.truth.joints[0].mass_kg, 2.0);
  ASSERT_EQ(p.truth.joints[0].effects.size(), 1u);
}

TEST(PlantLoader, applies_every_truth_key) {
  const std::string truth_text = R"(truth:
  seed: 7
  substeps: 8
  ambient_C: 18
  initial_temperature_C: 30
  stick_velocity_rad_s: 2.0e-4
  mass_scale: 1.5
  payload: {mass_kg: 3, com_m: [0, 0, 0.1]}
  drive: {watchdog_timeout_ms: 25, heartbeat_period_ms: 50}
  joints:
    - name: A1
      friction_scale: 2
      kt_ratio: 1.2
      effects:
        - {effect: stribeck, delta_fs_Nm: 0.9, vs_rad_s: 0.02, exponent: 1}
        - {effect: lugre, sigma0_Nm_per_rad: 100, fc_Nm: 0.2, fs_Nm: 0.3, vs_rad_s: 0.02}
      breakaway_Nm: 4.5
      current_noise_A: 0.01
      current_quantum_A: 0.001
      velocity_noise_rad_s: 0.002
      encoder_quantum_rad: 0
      current_bandwidth_Hz: 500
      winding_resistance_ohm: 2
      thermal_capacity_J_per_K: 1000
      thermal_resistance_K_per_W: 0.8
)";
  const PlantLoadResult r = load_plant_text(std::string(kInline) + truth_text, "inline.yaml");
  ASSERT_TRUE(r.plant) << format_errors(r.errors);
  const PlantDescription& p = *r.plant;
  EXPECT_EQ(p.options.seed, 7u);
  EXPECT_EQ(p.options.substeps, 8);
  EXPECT_EQ(p.options.ambient_C, 18.0);
  EXPECT_EQ(p.options.initial_temperature_C, 30.0);
  EXPECT_EQ(p.options.stick_velocity_rad_s, 2e-4);
  EXPECT_EQ(p.drive.watchdog_timeout, 25ms);
  EXPECT_EQ(p.drive.heartbeat_period_ms, 50.0);
  // Masses and inertias x1.5, the payload replaced, the model untouched.
  EXPECT_DOUBLE_EQ(p.truth.joints[0].mass_kg, 3.0);
  EXPECT_DOUBLE_EQ(p.truth.joints[1].inertia_com_kg_m2(0, 0), 0.015);
  EXPECT_EQ(p.model.joints[0].mass_kg, 2.0);
  EXPECT_EQ(p.truth.payload.mass_kg, 3.0);
  EXPECT_EQ(p.model.payload.mass_kg, 0.0);
  // Every table coefficient x2.
  const auto& ts = p.truth.joints[0].friction.sets[0];
  EXPECT_DOUBLE_EQ(ts.fc, 2.0);
  EXPECT_DOUBLE_EQ(ts.fv, 1.0);
  EXPECT_DOUBLE_EQ(ts.fb, 0.2);
  EXPECT_DOUBLE_EQ(ts.ft, 0.02);
  EXPECT_EQ(ts.temperature_C, 25.0);
  // The model's Stribeck replaced (one entry, the truth's numbers), lugre and Kt added.
  const auto& te = p.truth.joints[0].effects;
  EXPECT_EQ(te.size(), 3u);
  EXPECT_EQ(std::count_if(te.begin(), te.end(), [](const EffectSpec& e) { return e.effect == "stribeck"; }), 1);
  ASSERT_TRUE(find(te, "stribeck"));
  EXPECT_EQ(find(te, "stribeck")->params.at("delta_fs_Nm"), 0.9);
  EXPECT_EQ(find(te, "stribeck")->params.at("exponent"), 1.0);
  ASSERT_TRUE(find(te, "lugre"));
  EXPECT_EQ(find(te, "lugre")->params.at("sigma1_Nm_s_per_rad"), 0.0);  // catalogue default
  ASSERT_TRUE(find(te, "torque_constant"));
  EXPECT_EQ(find(te, "torque_constant")->params.at("kt_ratio"), 1.2);
  EXPECT_EQ(find(p.model.joints[0].effects, "stribeck")->params.at("delta_fs_Nm"), 0.3);
  // Joint options.
  const auto& o = p.options.joint[0];
  EXPECT_EQ(o.breakaway_Nm, 4.5);
  EXPECT_EQ(o.current_noise_A, 0.01);
  EXPECT_EQ(o.current_quantum_A, 0.001);
  EXPECT_EQ(o.velocity_noise_rad_s, 0.002);
  EXPECT_EQ(o.encoder_quantum_rad, 0.0);
  EXPECT_EQ(o.current_bandwidth_Hz, 500.0);
  EXPECT_EQ(o.winding_resistance_ohm, 2.0);
  EXPECT_EQ(o.thermal_capacity_J_per_K, 1000.0);
  EXPECT_EQ(o.thermal_resistance_K_per_W, 0.8);
  // Joint 2 has no entry: defaults, encoder from its drive.
  EXPECT_DOUBLE_EQ(p.options.joint[1].encoder_quantum_rad, kTwoPi / (1000.0 * 50.0));
  // Both build; the truth's Kt is 1.2 x the model's.
  std::optional<ff::model::Model> model, truth;
  std::string error;
  ASSERT_TRUE(ff::config::build_plant(p, model, truth, &error)) << error;
  EXPECT_DOUBLE_EQ(truth->friction(0).kt_effective_Nm_per_A(), 12.0);
  EXPECT_DOUBLE_EQ(model->friction(0).kt_effective_Nm_per_A(), 10.0);
}

TEST(PlantLoader, reports_every_error_of_a_broken_truth_at_once) {
  const std::string truth_text = R"(truth:
  substeps: 65
  joints:
    - {name: A1, current_noise_A: -1, thermal_capacity_J_per_K: 0}
    - {name: A2, effects: [{effect: stribek, delta_fs_Nm: 1, vs_rad_s: 0.1}]}
)";
  const PlantLoadResult r = load_plant_text(std::string(kInline) + truth_text, "inline.yaml");
  EXPECT_FALSE(r.plant);
  ASSERT_EQ(r.errors.size(), 4u) << format_errors(r.errors);
  EXPECT_EQ(r.errors[0].line, 21);
  EXPECT_EQ(r.errors[1].line, 23);
  EXPECT_EQ(r.errors[2].line, 23);
  EXPECT_EQ(r.errors[3].line, 24);
  EXPECT_NE(r.errors[3].message.find("did you mean 'stribeck'"), std::string::npos);
}

// ---------------------------------------------------------------------------------------
// The shipped plants.

std::vector<std::string> shipped_plants() {
  std::vector<std::string> files;
  for (const auto& entry : std::filesystem::directory_iterator(kPlants))
    if (entry.path().extension() == ".yaml") files.push_back(entry.path().filename().string());
  std::sort(files.begin(), files.end());
  return files;
}

TEST(ShippedPlants, all_load_build_and_simulate) {
  const std::vector<std::string> files = shipped_plants();
  EXPECT_EQ(files.size(), 13u);  // demo, demo-payload, mismatch, ten hidden-<effect>
  for (const std::string& f : files) {
    SCOPED_TRACE(f);
    const PlantDescription p = load_or_fail(kPlants + f);
    std::optional<ff::model::Model> model, truth;
    std::string error;
    ASSERT_TRUE(ff::config::build_plant(p, model, truth, &error)) << error;
    EXPECT_EQ(model->joints(), 6);
    ff::model::PlantSim sim(*truth, p.options);
    for (int i = 0; i < 10; ++i) sim.step(1ms);
    EXPECT_TRUE(sim.state().q_rad.allFinite());
    // Every shipped plant states which joints hide what in its first comment lines.
    std::ifstream in(kPlants + f);
    std::string first;
    std::getline(in, first);
    EXPECT_EQ(first.rfind("# ", 0), 0u);
  }
}

TEST(ShippedPlants, demo_is_the_paper_robot_with_realistic_sensors_and_nothing_hidden) {
  const PlantDescription p = load_or_fail(kPlants + "demo.yaml");
  const double rated[] = {3.0, 4.0, 3.0, 1.5, 1.5, 1.0};
  const double peak[] = {9.0, 12.0, 9.0, 4.5, 4.5, 3.0};
  const double gear[] = {121, 121, 101, 50, 50, 50};
  ASSERT_EQ(p.truth.joints.size(), 6u);
  EXPECT_EQ(p.model.name, "industrial-6kg-1400mm");
  EXPECT_EQ(p.options.ambient_C, 40.0);  // the friction table's temperature
  EXPECT_EQ(p.options.initial_temperature_C, 40.0);
  for (std::size_t j = 0; j < 6; ++j) {
    SCOPED_TRACE("joint " + std::to_string(j + 1));
    const auto& m = p.model.joints[j];
    const auto& t = p.truth.joints[j];
    EXPECT_EQ(m.peak_current_A, peak[j]);
    EXPECT_EQ(t.mass_kg, m.mass_kg);
    EXPECT_EQ(t.friction.sets[0].fc, m.friction.sets[0].fc);
    EXPECT_EQ(t.friction.sets[0].fv, m.friction.sets[0].fv);
    EXPECT_TRUE(t.effects.empty());
    const auto& o = p.options.joint[j];
    EXPECT_NEAR(o.current_noise_A, 0.005 * rated[j], 1e-12);      // 0.5 % of rated
    EXPECT_NEAR(o.current_quantum_A, 2 * peak[j] / 65536, 2e-6);  // 16 bit over +-peak
    EXPECT_DOUBLE_EQ(o.encoder_quantum_rad, kTwoPi / (1048576.0 * gear[j]));
    EXPECT_EQ(o.current_bandwidth_Hz, 1000.0);
    EXPECT_LT(o.breakaway_Nm, 0.0);
  }
  EXPECT_EQ(p.truth.payload.mass_kg, p.model.payload.mass_kg);
}

TEST(ShippedPlants, mismatch_scales_friction_and_mass_and_adds_stribeck_on_1_4_6) {
  const PlantDescription p = load_or_fail(kPlants + "mismatch.yaml");
  const double scale[] = {1.08, 0.93, 1.10, 0.90, 1.05, 0.95};
  std::set<double> distinct;
  for (std::size_t j = 0; j < 6; ++j) {
    SCOPED_TRACE("joint " + std::to_string(j + 1));
    const auto& m = p.model.joints[j];
    const auto& t = p.truth.joints[j];
    EXPECT_DOUBLE_EQ(t.friction.sets[0].fc, m.friction.sets[0].fc * scale[j]);
    EXPECT_DOUBLE_EQ(t.friction.sets[0].fv, m.friction.sets[0].fv * scale[j]);
    EXPECT_DOUBLE_EQ(t.friction.sets[0].fb, m.friction.sets[0].fb * scale[j]);
    EXPECT_DOUBLE_EQ(t.friction.sets[0].ft, m.friction.sets[0].ft * scale[j]);
    EXPECT_GE(scale[j], 0.9);
    EXPECT_LE(scale[j], 1.1);
    distinct.insert(scale[j]);
    EXPECT_DOUBLE_EQ(t.mass_kg, 1.02 * m.mass_kg);
    EXPECT_TRUE(t.inertia_com_kg_m2.isApprox(1.02 * m.inertia_com_kg_m2));
    const bool stribeck = j == 0 || j == 3 || j == 5;
    ASSERT_EQ(t.effects.size(), stribeck ? 1u : 0u);
    EXPECT_TRUE(m.effects.empty());
    if (stribeck) {
      const EffectSpec& s = t.effects[0];
      EXPECT_EQ(s.effect, "stribeck");
      const double coulomb_Nm = m.friction.sets[0].fc * m.kt_joint_Nm_per_A;
      EXPECT_NEAR(s.params.at("delta_fs_Nm") / coulomb_Nm, 0.30, 0.02);
      EXPECT_GE(s.params.at("vs_rad_s"), 0.02);
      EXPECT_LE(s.params.at("vs_rad_s"), 0.05);
    }
  }
  EXPECT_EQ(distinct.size(), 6u);  // varies per joint
}

// Sensor noise of demo.yaml as joint torque (1 sigma).
double noise_Nm(const PlantDescription& p, std::size_t j) {
  return p.options.joint[j].current_noise_A * p.model.joints[j].kt_joint_Nm_per_A;
}

struct Hidden {
  const char* file;
  const char* effect;
  std::vector<std::size_t> joints;  // 0-based
  const char* size_param;           // the parameter that sets the size ("" = not checked here)
  std::vector<double> per_unit;     // per hidden joint: size_Nm = param x this (e.g. at 1 rad/s)
};

TEST(ShippedPlants, each_hidden_plant_hides_one_effect_on_the_named_joints_above_the_noise) {
  const Hidden kHidden[] = {
      {"hidden-stribeck.yaml", "stribeck", {0, 3}, "delta_fs_Nm", {1.0, 1.0}},
      // x (20 - 40) K at 1 rad/s
      {"hidden-temperature_viscous.yaml", "temperature_viscous", {2, 4}, "dfv_dT_Nm_s_per_rad_K",
       {-20.0, -20.0}},
      {"hidden-position_ripple.yaml", "position_ripple", {0, 3}, "a1_Nm", {1.0, 1.0}},
      {"hidden-inertia.yaml", "inertia", {3, 5}, "j_kg_m2", {5.0, 5.0}},  // at 5 rad/s^2
      {"hidden-current_offset.yaml", "current_offset", {2, 4}, "i0_A", {}},
      // at typical gravity loads: J2 200 Nm, J3 60 Nm
      {"hidden-load_friction.yaml", "load_friction", {1, 2}, "mu", {200.0, 60.0}},
      {"hidden-hysteresis.yaml", "lugre", {3, 5}, "fc_Nm", {1.0, 1.0}},
      // at 2 rad/s: fb v^2 on J3, ft v^3 on J5
      {"hidden-velocity_poly.yaml", "velocity_poly", {2, 4}, "", {}},
      {"hidden-torque_constant.yaml", "torque_constant", {1}, "", {}},
  };
  for (const Hidden& h : kHidden) {
    SCOPED_TRACE(h.file);
    const PlantDescription p = load_or_fail(kPlants + h.file);
    for (std::size_t j = 0; j < 6; ++j) {
      SCOPED_TRACE("joint " + std::to_string(j + 1));
      const auto& t = p.truth.joints[j];
      const bool hidden = std::find(h.joints.begin(), h.joints.end(), j) != h.joints.end();
      EXPECT_EQ(t.mass_kg, p.model.joints[j].mass_kg);
      EXPECT_EQ(t.friction.sets[0].fc, p.model.joints[j].friction.sets[0].fc);
      ASSERT_EQ(t.effects.size(), hidden ? 1u : 0u);
      if (!hidden) continue;
      EXPECT_EQ(t.effects[0].effect, h.effect);
      if (std::string(h.effect) == "current_offset") {
        const double i0 = std::abs(t.effects[0].params.at("i0_A"));
        EXPECT_GE(i0, 3 * p.options.joint[j].current_noise_A);
        EXPECT_LE(i0, 30 * p.options.joint[j].current_noise_A);
      } else if (*h.size_param != '\0') {
        const std::size_t k = static_cast<std::size_t>(
            std::find(h.joints.begin(), h.joints.end(), j) - h.joints.begin());
        const double size_Nm = t.effects[0].params.at(h.size_param) * h.per_unit.at(k);
        EXPECT_GE(size_Nm, 3 * noise_Nm(p, j)) << size_Nm;
        EXPECT_LE(size_Nm, 30 * noise_Nm(p, j)) << size_Nm;
      }
    }
    EXPECT_EQ(p.truth.payload.mass_kg, 0.0);
  }
  // Specific forms: Stribeck with another exponent than the candidate's default, ripple with
  // two harmonics, temperatures away from the table's, Kt 8 % off.
  const PlantDescription s = load_or_fail(kPlants + "hidden-stribeck.yaml");
  EXPECT_NE(s.truth.joints[0].effects[0].params.at("exponent"), 2.0);
  const PlantDescription r = load_or_fail(kPlants + "hidden-position_ripple.yaml");
  EXPECT_NE(r.truth.joints[0].effects[0].params.at("b2_Nm"), 0.0);
  const PlantDescription tv = load_or_fail(kPlants + "hidden-temperature_viscous.yaml");
  EXPECT_EQ(tv.options.ambient_C, 20.0);
  EXPECT_EQ(tv.options.initial_temperature_C, 20.0);
  EXPECT_EQ(tv.truth.joints[2].effects[0].params.at("reference_C"), 40.0);
  const PlantDescription kt = load_or_fail(kPlants + "hidden-torque_constant.yaml");
  EXPECT_EQ(kt.truth.joints[1].effects[0].params.at("kt_ratio"), 1.08);
}

TEST(ShippedPlants, hidden_payload_is_a_4_kg_tool_the_model_lacks) {
  const PlantDescription p = load_or_fail(kPlants + "hidden-payload.yaml");
  EXPECT_EQ(p.model.payload.mass_kg, 0.0);
  EXPECT_EQ(p.truth.payload.mass_kg, 4.0);
  EXPECT_EQ(p.truth.payload.com_m, Eigen::Vector3d(0, 0, 0.05));
  for (std::size_t j = 0; j < 6; ++j) EXPECT_TRUE(p.truth.joints[j].effects.empty());
}

// ---------------------------------------------------------------------------------------
// demo.yaml drives the plant simulation.

TEST(DemoPlant, braked_arm_stays_put_and_released_arm_falls_under_gravity) {
  const PlantDescription p = load_or_fail(kPlants + "demo.yaml");
  std::optional<ff::model::Model> model, truth;
  std::string error;
  ASSERT_TRUE(ff::config::build_plant(p, model, truth, &error)) << error;
  const int n = truth->joints();
  ff::model::VecJ q0 = ff::model::VecJ::Zero(n);
  q0[1] = 0.3;  // shoulder forward, elbow 0.5 rad: a pose where gravity pulls hard
  q0[2] = 0.5;
  ff::model::Workspace ws(*truth);
  ff::model::gravity_torque(*truth, ws, q0);
  const ff::model::VecJ g = ws.tau;

  ff::model::PlantSim sim(*truth, p.options);
  // Which joints gravity must move: holding torque well above breakaway.
  std::vector<int> pulled;
  for (int j = 0; j < n; ++j)
    if (std::abs(g[j]) > 1.5 * sim.breakaway_Nm(j)) pulled.push_back(j);
  ASSERT_FALSE(pulled.empty()) << g.transpose();

  sim.reset(q0);
  for (int j = 0; j < n; ++j) sim.set_brake(j, true);
  for (int i = 0; i < 1000; ++i) sim.step(1ms);
  EXPECT_LT((sim.state().q_rad - q0).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(sim.state().dq_rad_s.cwiseAbs().maxCoeff(), 0.0);

  forward_kinematics(*truth, ws, q0);
  const double z0 = ws.base_T_tcp.translation().z();
  sim.reset(q0);
  for (int j = 0; j < n; ++j) sim.set_brake(j, false);
  ff::model::VecJ q_early;
  for (int i = 0; i < 2000; ++i) {
    sim.step(1ms);
    if (i == 99) q_early = sim.state().q_rad;
  }
  for (const int j : pulled) {
    SCOPED_TRACE("joint " + std::to_string(j + 1));
    EXPECT_LT((q_early[j] - q0[j]) * g[j], 0.0);        // against the holding torque: falling
    EXPECT_GT(std::abs(sim.state().q_rad[j] - q0[j]), 0.03);  // moved noticeably in 2 s (the rotors' inertia slows it)
  }
  forward_kinematics(*truth, ws, sim.state().q_rad);
  EXPECT_LT(ws.base_T_tcp.translation().z(), z0 - 0.01);  // the TCP went down
  EXPECT_TRUE(sim.state().q_rad.allFinite());
}

// ---------------------------------------------------------------------------------------
// Documentation: README's plant schema is the generated one.

TEST(PlantSchemaDoc, lists_every_truth_key_and_is_in_the_readme) {
  const std::string doc = ff::config::plant_schema_doc();
  for (const char* key : {"robot_file", "seed", "substeps", "ambient_C", "mass_scale",
                          "watchdog_timeout_ms", "friction_scale", "kt_ratio", "breakaway_Nm",
                          "encoder_quantum_rad", "thermal_resistance_K_per_W", "lugre"})
    EXPECT_NE(doc.find(key), std::string::npos) << key;
  std::ifstream in(kSource + "/config/README.md");
  std::stringstream readme;
  readme << in.rdbuf();
  EXPECT_NE(readme.str().find(doc), std::string::npos)
      << "config/README.md is out of date: paste plant_schema_doc() into it";
}

using ff::test_support::returns_without_a_writer;

TEST(PlantLoader, refuses_a_fifo_at_once_instead_of_waiting_for_a_writer) {
  const std::string fifo = (std::filesystem::temp_directory_path() /
                            ("ff_plant_fifo_" + std::to_string(::getpid()) + ".yaml")).string();
  ::unlink(fifo.c_str());
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  PlantLoadResult r;
  EXPECT_TRUE(returns_without_a_writer(fifo, [&] { r = load_plant_file(fifo); }))
      << "load_plant_file blocked on a FIFO";
  ::unlink(fifo.c_str());
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_FALSE(r.plant);
  EXPECT_EQ(r.errors[0].message, "cannot read: not a regular file (a FIFO)");
}

}  // namespace
