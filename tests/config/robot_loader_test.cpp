// Robot files: every rejection reason has a named fixture in tests/fixtures/config/ and one
// row below (exact line, column and a key phrase); the shipped files load with the papers'
// numbers in SI.
#include "config/robot_loader.hpp"
#include "tests/support/fifo_without_writer.hpp"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <future>
#include <ostream>
#include <random>
#include <set>
#include <string>

namespace {

using ff::config::format_error;
using ff::config::load_robot_file;
using ff::config::load_robot_text;
using ff::config::LoadResult;

constexpr double kDeg = 3.14159265358979323846 / 180.0;

const std::string kFixtures = std::string(FF_SOURCE_DIR) + "/tests/fixtures/config/";
const std::string kRobots = std::string(FF_SOURCE_DIR) + "/config/robots/";

struct Rejection {
  const char* test_name;  // spec-style
  const char* file;
  int line, col;
  const char* phrase;
};

// One row per rejection reason.
const Rejection kRejections[] = {
    {"rejects_empty_file", "empty.yaml", 1, 1, "empty file"},
    {"rejects_top_level_that_is_not_a_mapping", "not_a_mapping.yaml", 1, 1,
     "expected a mapping with 'robot' and 'joints' at the top level, got a list"},
    {"rejects_tab_indentation", "syntax_error_tab.yaml", 9, 1, "a tab: YAML indentation must use spaces"},
    {"rejects_invalid_utf8", "invalid_utf8.yaml", 3, 12, "UTF-8"},
    {"rejects_multiple_documents", "multiple_documents.yaml", 17, 1, "only one YAML document per file"},
    {"rejects_duplicate_key", "duplicate_key.yaml", 10, 7, "duplicate key 'mass_kg' (first at line 9)"},
    {"rejects_anchors_and_aliases", "anchor_alias.yaml", 10, 14, "anchors (&name) are not supported"},
    {"rejects_unknown_key_with_suggestion", "unknown_key_typo.yaml", 9, 7,
     "unknown key 'massx' in 'link' (did you mean 'mass_kg'?)"},
    {"rejects_unknown_top_level_key_with_suggestion", "unknown_top_level_key_typo.yaml", 17, 1,
     "unknown top-level key 'tpc' (did you mean 'tcp'?)"},
    {"rejects_nan", "nan_mass.yaml", 9, 16, "expected a finite number in kg for 'mass_kg', got 'nan'"},
    {"rejects_infinity", "infinite_speed.yaml", 5, 68,
     "expected a finite number in deg/s for 'speed_max_deg_s', got '.inf'"},
    {"rejects_number_overflowing_double", "overflow_number.yaml", 4, 37,
     "expected a finite number in metres for 'd_m', got '1e999'"},
    {"rejects_string_where_number_expected", "wrong_type_string_for_number.yaml", 5, 27,
     "expected a number in degrees for 'pos_min_deg', got 'minus165'"},
    {"rejects_quoted_number", "quoted_number.yaml", 6, 44,
     "expected a number in Nm/A for 'kt_joint_Nm_per_A', got the quoted string \"76\""},
    {"rejects_comma_as_decimal_separator", "comma_decimal.yaml", 9, 16,
     "expected a number in kg for 'mass_kg', got '30,5'"},
    {"rejects_joint_without_dh", "missing_required_dh.yaml", 3, 5,
     "missing required key 'dh' (a mapping) in 'joint'"},
    {"rejects_drive_without_kt", "missing_required_kt.yaml", 6, 12,
     "missing required key 'kt_joint_Nm_per_A' (a number in Nm/A) in 'drive'"},
    {"rejects_dh_without_direction", "missing_required_direction.yaml", 4, 9,
     "missing required key 'direction' (-1 or +1) in 'dh'"},
    {"rejects_robot_without_name", "missing_robot_name.yaml", 1, 8,
     "missing required key 'name' (a string) in 'robot'"},
    {"rejects_inverted_position_limits", "inverted_limits.yaml", 5, 45,
     "expected pos_max_deg greater than pos_min_deg (165), got -165"},
    {"rejects_position_limit_beyond_720_deg", "limit_beyond_720_deg.yaml", 5, 46,
     "expected 'pos_max_deg' in [-720, 720] degrees, got 800"},
    {"rejects_zero_speed_limit", "zero_speed_limit.yaml", 5, 68,
     "expected 'speed_max_deg_s' in (0, 3600] deg/s, got 0"},
    {"rejects_zero_kt", "zero_kt.yaml", 6, 44, "expected 'kt_joint_Nm_per_A' in [0.001, 1000] Nm/A, got 0"},
    {"rejects_negative_rated_current", "negative_rated_current.yaml", 6, 65,
     "expected 'rated_current_A' in (0, 1000] A, got -4"},
    {"rejects_peak_current_below_rated", "peak_below_rated.yaml", 6, 84,
     "expected peak_current_A >= rated_current_A (4 A), got 3"},
    {"rejects_dh_direction_other_than_plus_minus_one", "direction_zero.yaml", 4, 53,
     "expected -1 or +1 for 'direction', got '0'"},
    {"rejects_polarity_other_than_plus_minus_one", "polarity_two.yaml", 7, 73,
     "expected -1 or +1 for 'polarity', got '2'"},
    {"rejects_node_id_above_127", "node_id_out_of_range.yaml", 6, 22,
     "expected 'node_id' in [1, 127] (an integer), got 128"},
    {"rejects_fractional_node_id", "node_id_not_integer.yaml", 6, 22,
     "expected an integer for 'node_id', got '1.5'"},
    {"rejects_duplicate_node_id", "duplicate_node_id.yaml", 20, 22,
     "node_id 1 already used by joint 'J1' (line 6)"},
    {"rejects_duplicate_joint_name", "duplicate_joint_name.yaml", 17, 11,
     "joint name 'J1' already used by joint 1"},
    {"rejects_more_joints_than_kMaxJoints", "joint_count_over_max.yaml", 3, 3,
     "expected 1 to 8 joints, got 9"},
    {"rejects_empty_joint_list", "no_joints.yaml", 2, 9, "expected 1 to 8 joints, got 0"},
    {"rejects_joints_given_as_mapping", "joints_not_a_list.yaml", 2, 9,
     "expected a list for 'joints', got a mapping"},
    {"rejects_negative_mass", "negative_mass.yaml", 9, 16, "expected 'mass_kg' in [0, 500] kg, got -30"},
    {"rejects_massless_link_with_inertia", "massless_link_with_inertia.yaml", 11, 22,
     "a massless link (mass_kg: 0) must have zero inertia"},
    {"rejects_inertia_violating_triangle_inequality", "triangle_inequality.yaml", 11, 22,
     "violates the triangle inequality"},
    {"rejects_inertia_not_positive_semidefinite", "not_positive_definite.yaml", 11, 22,
     "inertia tensor is not positive semi-definite"},
    {"rejects_payload_inertia_not_positive_semidefinite", "payload_not_positive_definite.yaml", 17,
     38, "inertia tensor is not positive semi-definite"},
    {"rejects_com_without_three_numbers", "com_not_three_numbers.yaml", 10, 14,
     "expected a list of 3 numbers in metres for 'com_m'"},
    {"rejects_unsorted_friction_sets", "unsorted_friction_sets.yaml", 17, 27,
     "sorted by strictly increasing temperature_C: 20 after 40"},
    {"rejects_friction_sets_with_equal_temperatures", "equal_friction_temperatures.yaml", 17, 27,
     "sorted by strictly increasing temperature_C: 40 after 40"},
    {"rejects_empty_friction_set_list", "empty_friction_sets.yaml", 15, 13,
     "expected at least one friction set"},
    {"rejects_friction_without_effort_unit", "missing_effort_unit.yaml", 13, 7,
     "missing required key 'effort_unit' (one of A|Nm) in 'friction'"},
    {"rejects_unknown_effort_unit_with_suggestion", "unknown_effort_unit.yaml", 13, 20,
     "expected one of A|Nm for 'effort_unit', got 'mA' (did you mean 'A'?)"},
    {"rejects_unknown_effect_with_suggestion", "unknown_effect.yaml", 18, 20,
     "unknown effect 'stribek' (did you mean 'stribeck'?)"},
    {"rejects_unknown_effect_parameter_with_suggestion", "unknown_effect_parameter.yaml", 18, 46,
     "unknown parameter 'vs_rad' of effect 'stribeck' (did you mean 'vs_rad_s'?)"},
    {"rejects_effect_missing_required_parameter", "missing_effect_parameter.yaml", 18, 11,
     "missing required parameter 'vs_rad_s' (Stribeck velocity) of effect 'stribeck'"},
    {"rejects_effect_parameter_out_of_range", "effect_parameter_out_of_range.yaml", 18, 72,
     "expected 'exponent' in [0.1, 10], got 20"},
    {"rejects_arm_scope_effect_per_joint", "payload_effect_per_joint.yaml", 18, 20,
     "effect 'payload' is arm-wide: not allowed per joint"},
    {"rejects_truth_only_effect_in_robot_file", "truth_only_effect.yaml", 18, 20,
     "effect 'lugre' is plant truth only, not allowed in a robot file"},
    {"rejects_the_same_effect_twice_per_joint", "duplicate_effect.yaml", 19, 20,
     "effect 'stribeck' given twice for this joint"},
    {"rejects_unknown_static_friction_method_with_suggestion", "unknown_static_friction_method.yaml",
     17, 37, "got 'dihter' (did you mean 'dither'?)"},
    {"rejects_teach_speed_above_joint_speed_limit", "teach_speed_above_joint_max.yaml", 17, 45,
     "expected teach_speed_limit_deg_s <= limits.speed_max_deg_s (180), got 200"},
    {"rejects_k_zero", "k_zero.yaml", 17, 19, "expected 'k' in (0, 1], got 0"},
    {"rejects_k_above_one", "k_above_one.yaml", 17, 19, "expected 'k' in (0, 1], got 1.5"},
    {"rejects_a_zero_contact_force_threshold", "contact_force_threshold_zero.yaml", 17, 30,
     "expected 'force_threshold_N' in (0, 1000] N, got 0"},
    {"rejects_a_guiding_threshold_below_the_playback_one", "contact_teach_threshold_below_playback.yaml", 17, 59,
     "expected teach_force_threshold_N >= force_threshold_N (50 N)"},
    {"rejects_a_sensing_hold_dither_wider_than_a_hold", "contact_hold_dither_too_wide.yaml", 17, 36,
     "expected a dither amplitude hold_dither_speed_deg_s / (2 pi hold_dither_frequency_Hz) <= 0.25 deg"},
    {"rejects_absurd_contact_threshold", "absurd_contact_threshold.yaml", 17, 42,
     "'contact_threshold_Nm' in (0, 5000]"},
    {"rejects_lowpass_cutoff_at_nyquist", "lowpass_at_nyquist.yaml", 17, 35,
     "expected 'lowpass_cutoff_Hz' in (0, 500) Hz, got 500"},
    // Physical ranges (hole 10): finite but absurd numbers, one fixture per key.
    {"rejects_gravity_component_beyond_20_m_s2", "absurd_gravity.yaml", 2, 45,
     "expected 'gravity_m_s2' in [-20, 20] m/s^2, got -1e300"},
    {"rejects_gravity_longer_than_20_m_s2", "gravity_norm_above_20.yaml", 2, 38,
     "expected |gravity_m_s2| <= 20 m/s^2, got 21.2132"},
    {"rejects_absurd_speed_limit", "absurd_speed_limit.yaml", 6, 68,
     "expected 'speed_max_deg_s' in (0, 3600] deg/s, got 1e308"},
    {"rejects_absurd_kt", "absurd_kt.yaml", 7, 44,
     "expected 'kt_joint_Nm_per_A' in [0.001, 1000] Nm/A, got 1e308"},
    {"rejects_tiny_kt", "tiny_kt.yaml", 7, 44,
     "expected 'kt_joint_Nm_per_A' in [0.001, 1000] Nm/A, got 1e-300"},
    {"rejects_absurd_rated_current", "absurd_rated_current.yaml", 7, 65,
     "expected 'rated_current_A' in (0, 1000] A, got 1e308"},
    {"rejects_absurd_peak_current", "absurd_peak_current.yaml", 7, 84,
     "expected 'peak_current_A' in (0, 1000] A, got 1e308"},
    {"rejects_absurd_gear_ratio", "absurd_gear_ratio.yaml", 8, 58,
     "expected 'gear_ratio' in [0.01, 10000], got 1e308"},
    {"rejects_absurd_link_mass", "absurd_link_mass.yaml", 10, 16,
     "expected 'mass_kg' in [0, 500] kg, got 1e308"},
    {"rejects_absurd_inertia", "absurd_inertia.yaml", 12, 27,
     "expected 'xx' in [0, 1000] kg m^2, got 1e300"},
    {"rejects_absurd_product_of_inertia", "absurd_product_of_inertia.yaml", 12, 48,
     "expected 'xy' in [-1000, 1000] kg m^2, got -1e300"},
    {"rejects_absurd_friction_fc", "absurd_friction_fc.yaml", 17, 35,
     "expected 'fc' in [0, 5000] the table's units, got 1e308"},
    {"rejects_absurd_friction_fv", "absurd_friction_fv.yaml", 17, 46,
     "expected 'fv' in [0, 1000] the table's units, got 1e308"},
    {"rejects_absurd_friction_fb", "absurd_friction_fb.yaml", 17, 60,
     "expected 'fb' in [-1000, 1000] the table's units, got 1e308"},
    {"rejects_absurd_friction_ft", "absurd_friction_ft.yaml", 17, 72,
     "expected 'ft' in [-1000, 1000] the table's units, got -1e308"},
    {"rejects_absurd_effect_parameter", "absurd_effect_parameter.yaml", 19, 36,
     "expected 'fc_Nm' in [0, 5000], got 1e308"},
    {"rejects_absurd_sigmoid_slope", "absurd_sigmoid_b.yaml", 20, 41,
     "expected 'sigmoid_b_s_per_rad' in (0, 10000] s/rad, got 1e308"},
    {"rejects_absurd_dither_speed_threshold", "absurd_dither_speed_threshold.yaml", 20, 75,
     "expected 'dither_speed_threshold_deg_s' in (0, 360] deg/s, got 1e308"},
    {"rejects_absurd_teach_speed_limit", "absurd_teach_speed_limit.yaml", 21, 45,
     "expected 'teach_speed_limit_deg_s' in (0, 3600] deg/s, got 1e308"},
    {"rejects_absurd_joint_damping", "absurd_joint_damping.yaml", 21, 71,
     "expected 'damping_Nm_s_per_rad' in [0, 10000] Nm s/rad, got 1e308"},
    {"rejects_absurd_payload_mass", "absurd_payload_mass.yaml", 22, 20,
     "expected 'mass_kg' in [0, 1000] kg, got 1e300"},
    {"rejects_absurd_tcp_speed_limit", "absurd_tcp_speed_limit.yaml", 23, 38,
     "expected 'tcp_speed_limit_mm_s' in (0, 5000] mm/s, got 1e308"},
    {"rejects_absurd_tcp_damping", "absurd_tcp_damping.yaml", 23, 66,
     "expected 'tcp_damping_N_s_per_m' in [0, 1e+05] N s/m, got 1e308"},
    {"rejects_absurd_torque_rate_limit", "absurd_torque_rate_limit.yaml", 23, 95,
     "expected 'torque_rate_limit_Nm_s' in (0, 1e+06] Nm/s, got 1e308"},
};

// Readable test logs: print a row as its fixture name.
void PrintTo(const Rejection& r, std::ostream* os) { *os << r.file; }

class RobotFileRejection : public ::testing::TestWithParam<Rejection> {};

TEST_P(RobotFileRejection, reports_exactly_one_error_at_the_offending_node) {
  const Rejection& r = GetParam();
  const std::string path = kFixtures + r.file;
  const LoadResult result = load_robot_file(path);
  EXPECT_FALSE(result.robot.has_value());
  ASSERT_EQ(result.errors.size(), 1u) << ff::config::format_errors(result.errors);
  const auto& e = result.errors.front();
  EXPECT_EQ(e.file, path);
  EXPECT_EQ(e.line, r.line) << format_error(e);
  EXPECT_EQ(e.col, r.col) << format_error(e);
  EXPECT_NE(e.message.find(r.phrase), std::string::npos) << format_error(e);
}

INSTANTIATE_TEST_SUITE_P(fixtures, RobotFileRejection, ::testing::ValuesIn(kRejections),
                         [](const ::testing::TestParamInfo<Rejection>& p) {
                           return std::string(p.param.test_name);
                         });

TEST(RobotFileFixtures, every_fixture_has_a_row_and_every_row_a_fixture) {
  std::set<std::string> files;
  for (const auto& entry : std::filesystem::directory_iterator(kFixtures))
    if (entry.path().extension() == ".yaml") files.insert(entry.path().filename().string());
  std::set<std::string> rows;
  for (const Rejection& r : kRejections) rows.insert(r.file);
  EXPECT_EQ(files, rows);
  EXPECT_GE(rows.size(), 30u);
}

// ---------------------------------------------------------------------------------------
// The shipped files.

TEST(IndustrialRobotFile, loads_with_the_paper_tables_in_si) {
  const LoadResult r = load_robot_file(kRobots + "industrial-6kg-1400mm.yaml");
  ASSERT_TRUE(r.robot) << ff::config::format_errors(r.errors);
  const auto& robot = *r.robot;
  EXPECT_EQ(robot.name, "industrial-6kg-1400mm");
  ASSERT_EQ(robot.joints.size(), 6u);
  const auto& j = robot.joints;
  // Table III.
  const double alpha_deg[] = {0, 90, 0, 90, -90, 90};
  const double a_m[] = {0, 0.18, 0.59, 0.125, 0, 0};
  const double d_m[] = {0.415, 0, 0, 0.625, 0, 0};
  // Table I.
  const double pos_min_deg[] = {-165, -90, -200, -170, -120, -360};
  const double pos_max_deg[] = {165, 155, 70, 170, 120, 360};
  const double speed_deg_s[] = {180, 180, 200, 450, 320, 450};
  // Table II.
  const double kt[] = {76, 76, 56, 20, 22, 15};
  // Table IV.
  const double fc[] = {0.8210, 0.8733, 0.5092, 0.1109, 0.1333, 0.0991};
  const double fv[] = {1.966e-3, 8.08e-4, 3.910e-3, 6.51e-4, 2.280e-3, 1.46e-4};
  const double fb[] = {7.438e-6, 2.33e-5, 1.2064e-6, -1.397e-6, -8.39e-6, 2.112e-7};
  const double ft[] = {-1.824e-8, 9.477e-8, -4.337e-8, 2.13e-9, 1.461e-8, -5.47e-10};
  for (std::size_t i = 0; i < 6; ++i) {
    SCOPED_TRACE("joint " + std::to_string(i + 1));
    EXPECT_DOUBLE_EQ(j[i].alpha_rad, alpha_deg[i] * kDeg);
    EXPECT_DOUBLE_EQ(j[i].a_m, a_m[i]);
    EXPECT_DOUBLE_EQ(j[i].d_m, d_m[i]);
    EXPECT_EQ(j[i].direction, -1.0);  // theta = offset - pos
    EXPECT_DOUBLE_EQ(j[i].theta_offset_rad, i == 1 ? 90 * kDeg : 0.0);
    EXPECT_DOUBLE_EQ(j[i].pos_min_rad, pos_min_deg[i] * kDeg);
    EXPECT_DOUBLE_EQ(j[i].pos_max_rad, pos_max_deg[i] * kDeg);
    EXPECT_DOUBLE_EQ(j[i].speed_max_rad_s, speed_deg_s[i] * kDeg);
    EXPECT_EQ(j[i].kt_joint_Nm_per_A, kt[i]);
    EXPECT_EQ(j[i].node_id, static_cast<int>(i) + 1);
    EXPECT_GE(j[i].peak_current_A, j[i].rated_current_A);
    ASSERT_EQ(j[i].friction.sets.size(), 1u);
    EXPECT_EQ(j[i].friction.effort_unit, ff::model::EffortUnit::current_A);
    EXPECT_EQ(j[i].friction.velocity_unit, ff::model::VelocityUnit::deg_s);
    EXPECT_EQ(j[i].friction.sets[0].fc, fc[i]);  // table units: A over deg/s
    EXPECT_EQ(j[i].friction.sets[0].fv, fv[i]);
    EXPECT_EQ(j[i].friction.sets[0].fb, fb[i]);
    EXPECT_EQ(j[i].friction.sets[0].ft, ft[i]);
    EXPECT_EQ(j[i].friction.sets[0].temperature_C, 40.0);  // assumption (warm-up, not printed)
    EXPECT_EQ(j[i].temperature_source, ff::model::TemperatureSource::none);
    EXPECT_EQ(j[i].fixed_temperature_C, 40.0);
    // Breakaway assist on every joint (docs/teaching.md; the paper had sigmoid on 2, 3, 5).
    EXPECT_EQ(j[i].compensation.static_friction, ff::model::StaticFrictionMethod::dither);
    EXPECT_EQ(j[i].compensation.friction_uncertainty, 0.15);
    EXPECT_DOUBLE_EQ(j[i].compensation.wall_zone_rad, 3.0 * kDeg);
    EXPECT_GT(j[i].mass_kg, 0.0);
  }
  EXPECT_DOUBLE_EQ(j[1].pos_max_rad, 155.0 * kDeg);
  EXPECT_EQ(robot.compensation.k, 0.9);  // III.B
  EXPECT_EQ(robot.gravity_m_s2, Eigen::Vector3d(0, 0, -9.81));
  double mass_kg = 0;
  for (const auto& joint : j) mass_kg += joint.mass_kg;
  EXPECT_NEAR(mass_kg, 84.5, 1e-9);
  EXPECT_DOUBLE_EQ(j[0].compensation.dither_period_s, 0.040);  // written in ms
  EXPECT_DOUBLE_EQ(j[3].compensation.dither_period_s, 0.020);
  EXPECT_EQ(robot.compensation.passivity_margin, 0.025);
  EXPECT_DOUBLE_EQ(robot.compensation.release_stop_time_s, 0.4);
  EXPECT_DOUBLE_EQ(robot.compensation.overspeed_time_constant_s, 0.02);
}

TEST(PandaRobotFile, loads_the_published_parameters) {
  const LoadResult r = load_robot_file(kRobots + "franka-panda.yaml");
  ASSERT_TRUE(r.robot) << ff::config::format_errors(r.errors);
  const auto& j = r.robot->joints;
  ASSERT_EQ(j.size(), 7u);
  const double q_min[] = {-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973};
  const double q_max[] = {2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973};
  const double speed[] = {2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61};
  const double phi1[] = {5.4615e-01, 0.87224, 6.4068e-01, 1.2794e+00, 8.3904e-01, 3.0301e-01, 5.6489e-01};
  const double phi2[] = {5.1181e+00, 9.0657e+00, 1.0136e+01, 5.5903e+00, 8.3469e+00, 1.7133e+01, 1.0336e+01};
  const double phi3[] = {3.9533e-02, 2.5882e-02, -4.6070e-02, 3.6194e-02, 2.6226e-02, -2.1047e-02, 3.5526e-03};
  for (std::size_t i = 0; i < 7; ++i) {
    SCOPED_TRACE("joint " + std::to_string(i + 1));
    EXPECT_EQ(j[i].direction, 1.0);
    EXPECT_EQ(j[i].theta_offset_rad, 0.0);
    EXPECT_NEAR(j[i].pos_min_rad, q_min[i], 1e-14);
    EXPECT_NEAR(j[i].pos_max_rad, q_max[i], 1e-14);
    EXPECT_NEAR(j[i].speed_max_rad_s, speed[i], 1e-14);
    EXPECT_TRUE(j[i].friction.sets.empty());
    ASSERT_EQ(j[i].effects.size(), 1u);
    EXPECT_EQ(j[i].effects[0].effect, "coulomb");
    EXPECT_DOUBLE_EQ(j[i].effects[0].params.at("fc_Nm"), phi1[i] / 2);
    EXPECT_EQ(j[i].effects[0].params.at("b_s_per_rad"), phi2[i]);
    EXPECT_EQ(j[i].effects[0].params.at("v_offset_rad_s"), phi3[i]);
    EXPECT_EQ(j[i].friction.effort_unit, ff::model::EffortUnit::torque_Nm);
  }
  // Link 2: published inertia, which passes the triangle inequality by about 1.7e-6 kg m^2.
  EXPECT_EQ(j[1].mass_kg, 0.646926);
  EXPECT_EQ(j[1].inertia_com_kg_m2(0, 0), 7.9620e-03);
  EXPECT_EQ(j[1].inertia_com_kg_m2(0, 1), -3.9250e-03);
  EXPECT_EQ(j[1].inertia_com_kg_m2(1, 0), -3.9250e-03);
  EXPECT_EQ(j[1].inertia_com_kg_m2(0, 2), 1.0254e-02);
  EXPECT_EQ(j[1].inertia_com_kg_m2(2, 2), 2.5995e-02);
  EXPECT_EQ(j[0].com_m.z(), 0.0);  // not identifiable; README: use 0
  EXPECT_DOUBLE_EQ(j[3].a_m, 0.0825);
  EXPECT_DOUBLE_EQ(j[4].a_m, -0.0825);
  EXPECT_DOUBLE_EQ(j[4].d_m, 0.384);
  EXPECT_DOUBLE_EQ(r.robot->last_T_flange.translation().z(), 0.107);
}

// ---------------------------------------------------------------------------------------
// Rules at their edges, on a minimal one-joint file.

std::string one_joint(const std::string& inertia, const std::string& mass = "1",
                      const std::string& extra = "") {
  return "robot: {name: t}\n"
         "joints:\n"
         "  - name: J1\n"
         "    dh: {alpha_deg: 0, a_m: 0, d_m: 0.3, direction: 1}\n"
         "    limits: {pos_min_deg: -90, pos_max_deg: 90, speed_max_deg_s: 90}\n"
         "    drive: {node_id: 1, kt_joint_Nm_per_A: 1, rated_current_A: 1, peak_current_A: 1,\n"
         "            encoder_counts_per_rev: 4096, gear_ratio: 1, polarity: 1}\n"
         "    link: {mass_kg: " + mass + ", com_m: [0, 0, 0], inertia_kg_m2: " + inertia + "}\n" +
         extra;
}

TEST(InertiaRule, accepts_panda_link2_inertia_on_the_triangle_boundary) {
  const LoadResult r = load_robot_text(
      one_joint("{xx: 7.9620e-03, yy: 2.8110e-02, zz: 2.5995e-02, xy: -3.9250e-03, xz: 1.0254e-02, "
                "yz: 7.0400e-04}",
                "0.646926"),
      "t.yaml");
  EXPECT_TRUE(r.robot) << ff::config::format_errors(r.errors);
}

TEST(InertiaRule, accepts_the_exact_triangle_boundary_and_rejects_1e_5_beyond) {
  EXPECT_TRUE(load_robot_text(one_joint("{xx: 0.1, yy: 0.1, zz: 0.2}"), "t").robot);
  const LoadResult r = load_robot_text(one_joint("{xx: 0.1, yy: 0.1, zz: 0.20001}"), "t");
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_NE(r.errors[0].message.find("triangle inequality"), std::string::npos);
}

TEST(InertiaRule, accepts_point_mass_and_massless_frame) {
  EXPECT_TRUE(load_robot_text(one_joint("{xx: 0, yy: 0, zz: 0}"), "t").robot);
  EXPECT_TRUE(load_robot_text(one_joint("{xx: 0, yy: 0, zz: 0}", "0"), "t").robot);
}

TEST(CompensationRule, accepts_k_of_one_for_experiments_and_defaults_to_the_paper) {
  const LoadResult r = load_robot_text(one_joint("{xx: 0, yy: 0, zz: 0}", "1", "compensation: {k: 1.0}\n"), "t");
  ASSERT_TRUE(r.robot) << ff::config::format_errors(r.errors);
  EXPECT_EQ(r.robot->compensation.k, 1.0);
  const LoadResult d = load_robot_text(one_joint("{xx: 0, yy: 0, zz: 0}"), "t");
  ASSERT_TRUE(d.robot);
  EXPECT_EQ(d.robot->compensation.k, 0.9);
  EXPECT_DOUBLE_EQ(d.robot->compensation.tcp_speed_limit_m_s, 0.25);
  EXPECT_EQ(d.robot->joints[0].temperature_source, ff::model::TemperatureSource::none);
  EXPECT_EQ(d.robot->joints[0].fixed_temperature_C, 25.0);
  EXPECT_TRUE(d.robot->joints[0].friction.sets.empty());
  EXPECT_TRUE(d.robot->last_T_flange.isApprox(Eigen::Isometry3d::Identity()));
}

TEST(ContactRule, defaults_are_20_N_500_N_guiding_auto_joint_thresholds_and_no_force_limit) {
  const LoadResult d = load_robot_text(one_joint("{xx: 0, yy: 0, zz: 0}"), "t");
  ASSERT_TRUE(d.robot);
  EXPECT_EQ(d.robot->contact.force_threshold_N, 20.0);
  EXPECT_EQ(d.robot->contact.teach_force_threshold_N, 500.0);
  EXPECT_EQ(d.robot->contact.teach_joint_ratio, 8.0);
  EXPECT_EQ(d.robot->contact.max_force_N, 0.0);
  EXPECT_EQ(d.robot->contact.hold_dither_speed_rad_s, 0.0);  // a still hold
  EXPECT_EQ(d.robot->contact.hold_dither_frequency_Hz, 8.0);
  EXPECT_EQ(d.robot->joints[0].compensation.contact_threshold_Nm, 0.0);  // auto
  const LoadResult r = load_robot_text(
      one_joint("{xx: 0, yy: 0, zz: 0}", "1",
                "contact: {force_threshold_N: 30, teach_force_threshold_N: 200, teach_joint_ratio: 2, max_force_N: 80,\n"
                "          hold_dither_speed_deg_s: 3, hold_dither_frequency_Hz: 10}\n"),
      "t");
  ASSERT_TRUE(r.robot) << ff::config::format_errors(r.errors);
  EXPECT_EQ(r.robot->contact.force_threshold_N, 30.0);
  EXPECT_EQ(r.robot->contact.teach_force_threshold_N, 200.0);
  EXPECT_EQ(r.robot->contact.teach_joint_ratio, 2.0);
  EXPECT_EQ(r.robot->contact.max_force_N, 80.0);
  EXPECT_DOUBLE_EQ(r.robot->contact.hold_dither_speed_rad_s, 3.0 * M_PI / 180.0);
  EXPECT_EQ(r.robot->contact.hold_dither_frequency_Hz, 10.0);
}

TEST(PoseRule, converts_rpy_degrees_to_a_rotation) {
  const LoadResult r = load_robot_text(
      one_joint("{xx: 0, yy: 0, zz: 0}", "1", "tcp: {xyz_m: [0.1, 0, 0], rpy_deg: [0, 0, 90]}\n"), "t");
  ASSERT_TRUE(r.robot) << ff::config::format_errors(r.errors);
  const Eigen::Vector3d x = r.robot->flange_T_tcp.linear() * Eigen::Vector3d::UnitX();
  EXPECT_TRUE(x.isApprox(Eigen::Vector3d::UnitY(), 1e-12));
  EXPECT_DOUBLE_EQ(r.robot->flange_T_tcp.translation().x(), 0.1);
}

TEST(ErrorCollection, reports_every_error_not_only_the_first) {
  std::string text = one_joint("{xx: 1, yy: 1, zz: 1}", "-1", "compensation: {k: 2, lowpass_cutoff_Hz: 0}\n");
  text.replace(text.find("kt_joint_Nm_per_A: 1"), 20, "kt_joint_Nm_per_A: x");
  const LoadResult r = load_robot_text(text, "t.yaml");
  EXPECT_FALSE(r.robot);
  ASSERT_EQ(r.errors.size(), 4u) << ff::config::format_errors(r.errors);
  EXPECT_NE(r.errors[0].message.find("kt_joint_Nm_per_A"), std::string::npos);
  EXPECT_NE(r.errors[1].message.find("mass_kg"), std::string::npos);
  EXPECT_NE(r.errors[2].message.find("'k'"), std::string::npos);
  EXPECT_NE(r.errors[3].message.find("lowpass_cutoff_Hz"), std::string::npos);
}

TEST(LoadRobotFile, reports_a_missing_file_without_throwing) {
  const LoadResult r = load_robot_file(kFixtures + "does-not-exist.yaml");
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_NE(r.errors[0].message.find("cannot open"), std::string::npos);
}

TEST(LoadRobotText, never_crashes_on_random_bytes_or_mutated_files) {
  std::mt19937 rng(12345);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int n = 0; n < 300; ++n) {
    std::string text(static_cast<std::size_t>(n % 97), '\0');
    for (char& c : text) c = static_cast<char>(byte(rng));
    const LoadResult r = load_robot_text(text, "random");
    EXPECT_TRUE(r.robot.has_value() != !r.errors.empty());
  }
  // Mutations of a valid file reach deeper into the loader than random bytes.
  const std::string base = one_joint("{xx: 1, yy: 1, zz: 1}", "1", "compensation: {k: 0.9}\n");
  const std::string alphabet = " :-,[]{}\n\t#&*!'\"0123456789.eE+x";
  std::uniform_int_distribution<std::size_t> pos(0, base.size() - 1);
  std::uniform_int_distribution<std::size_t> pick(0, alphabet.size() - 1);
  for (int n = 0; n < 2000; ++n) {
    std::string text = base;
    for (int k = 0; k < 1 + n % 4; ++k) text[pos(rng)] = alphabet[pick(rng)];
    const LoadResult r = load_robot_text(text, "mutated");
    EXPECT_TRUE(r.robot.has_value() != !r.errors.empty());
    for (const auto& e : r.errors) EXPECT_FALSE(e.message.empty());
  }
  // Deep nesting is refused, not recursed into.
  EXPECT_FALSE(load_robot_text(std::string(100000, '['), "deep").errors.empty());
}

TEST(RobotSchemaDoc, lists_every_section_with_units_and_defaults) {
  const std::string doc = ff::config::robot_schema_doc();
  for (const char* s : {"## dh", "pos_min_deg: a number in degrees", "kt_joint_Nm_per_A",
                        "required", "default 0.9", "stribeck", "## friction set"})
    EXPECT_NE(doc.find(s), std::string::npos) << s;
}

}  // namespace

namespace {

TEST(ReadRobot, leaves_other_top_level_keys_to_another_reader) {
  // The plant-file hook: robot keys plus a section that another function reads.
  const std::string text = one_joint("{xx: 0, yy: 0, zz: 0}") + "truth: {anything: 1}\n";
  const auto dom = ff::config::parse_yaml(text, "plant.yaml");
  ASSERT_TRUE(dom.root);
  ff::config::Diagnostics d("plant.yaml");
  const std::string_view others[] = {"truth"};
  EXPECT_TRUE(ff::config::read_robot(*dom.root, d, others));
  EXPECT_TRUE(d.ok());
  ff::config::Diagnostics strict("plant.yaml");
  EXPECT_FALSE(ff::config::read_robot(*dom.root, strict));
  ASSERT_EQ(strict.errors().size(), 1u);
  EXPECT_EQ(strict.errors()[0].message, "unknown top-level key 'truth'");
}

TEST(LoadRobotFile, refuses_a_directory) {
  const LoadResult r = load_robot_file(kFixtures);
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_NE(r.errors[0].message.find("directory"), std::string::npos);
}

using ff::test_support::returns_without_a_writer;

TEST(LoadRobotFile, refuses_a_fifo_at_once_instead_of_waiting_for_a_writer) {
  const std::string fifo = (std::filesystem::temp_directory_path() /
                            ("ff_robot_fifo_" + std::to_string(::getpid()) + ".yaml")).string();
  ::unlink(fifo.c_str());
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  LoadResult r;
  EXPECT_TRUE(returns_without_a_writer(fifo, [&] { r = load_robot_file(fifo); }))
      << "load_robot_file blocked on a FIFO";
  ::unlink(fifo.c_str());
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_FALSE(r.robot);
  EXPECT_EQ(r.errors[0].line, 0);
  EXPECT_EQ(r.errors[0].message, "cannot read: not a regular file (a FIFO)");
}

TEST(LoadRobotFile, refuses_a_device_such_as_dev_zero) {
  const LoadResult r = load_robot_file("/dev/zero");
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_EQ(r.errors[0].message, "cannot read: not a regular file (a device)");
}

}  // namespace
