// model/effects.hpp: hand-computed values of eq. (9) with Table IV, temperature tables,
// every effect of the vocabulary, regressor rows, the Dahl state solution.
#include "model/effects.hpp"

#include <gtest/gtest.h>

#include <random>

namespace ff::model {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

FrictionTable table_iv_j1() {
  FrictionTable t;  // paper 000 Table IV, J1, read as amperes over deg/s
  t.effort_unit = EffortUnit::current_A;
  t.velocity_unit = VelocityUnit::deg_s;
  t.sets.push_back({40.0, 0.8210, 1.966e-3, 7.438e-6, -1.824e-8});
  return t;
}

JointFriction build(const FrictionTable& t, std::vector<EffectSpec> effects = {}, double kt = 76.0) {
  JointFriction f;
  std::string err;
  EXPECT_TRUE(JointFriction::build(t, effects, kt, &f, &err)) << err;
  return f;
}

EffectInput at_speed(double v_rad_s) {
  EffectInput in;
  in.dq_rad_s = v_rad_s;
  in.temp_C = 40.0;
  return in;
}

TEST(Friction, table_iv_j1_at_10_deg_s_in_amperes_times_kt) {
  const JointFriction f = build(table_iv_j1());
  // 0.8210 + 1.966e-3*10 + 7.438e-6*100 - 1.824e-8*1000 = 0.84138556 A; x 76 Nm/A.
  EXPECT_NEAR(f.torque_Nm(at_speed(10 * kDeg), {}), 0.84138556 * 76.0, 1e-9);
  EXPECT_NEAR(f.torque_Nm(at_speed(-10 * kDeg), {}), -0.84138556 * 76.0, 1e-9);  // odd-symmetric
  const auto terms = f.terms(at_speed(10 * kDeg), {});
  EXPECT_NEAR(terms.coulomb_Nm, 0.8210 * 76.0, 1e-12);  // Table V: 62 Nm vs 61 Nm printed
}

TEST(Friction, coulomb_is_indeterminate_at_rest_so_the_model_returns_zero) {
  const JointFriction f = build(table_iv_j1());
  EXPECT_EQ(f.torque_Nm(at_speed(0.0), {}), 0.0);
}

TEST(Friction, reading_the_table_as_torque_is_one_change) {
  FrictionTable t = table_iv_j1();
  t.effort_unit = EffortUnit::torque_Nm;
  t.velocity_unit = VelocityUnit::rad_s;
  const JointFriction f = build(t);
  EXPECT_NEAR(f.torque_Nm(at_speed(2.0), {}), 0.8210 + 1.966e-3 * 2 + 7.438e-6 * 4 - 1.824e-8 * 8, 1e-12);
}

TEST(Friction, temperature_table_interpolates_viscous_terms) {
  FrictionTable t;
  t.sets.push_back({20.0, 0.1, 2e-3, 0, 0});
  t.sets.push_back({40.0, 0.1, 1e-3, 0, 0});
  const JointFriction lin = build(t, {}, 20.0);
  EXPECT_NEAR(lin.table_at(30.0).fv, 1.5e-3, 1e-15);
  EXPECT_NEAR(lin.table_at(10.0).fv, 2e-3, 1e-15);  // clamped below the table
  EXPECT_NEAR(lin.table_at(50.0).fv, 1e-3, 1e-15);  // and above
  t.interpolation = TableInterpolation::nearest;
  const JointFriction near = build(t, {}, 20.0);
  EXPECT_EQ(near.table_at(29.0).fv, 2e-3);
  EXPECT_EQ(near.table_at(31.0).fv, 1e-3);
}

TEST(Effects, catalogue_lists_every_kind_once) {
  for (int k = 0; k <= static_cast<int>(EffectKind::lugre); ++k) {
    const auto kind = static_cast<EffectKind>(k);
    int hits = 0;
    for (const auto& e : effect_catalog()) hits += e.kind == kind;
    EXPECT_EQ(hits, 1) << k;
    EXPECT_EQ(find_effect(effect_info(kind).name), &effect_info(kind));
  }
  EXPECT_EQ(find_effect("stribek"), nullptr);
}

TEST(Effects, from_spec_rejects_unknown_and_missing_parameters) {
  Effect e;
  std::string err;
  EXPECT_FALSE(Effect::from_spec({"stribeck", {{"delta_fs_Nm", 1.0}}}, &e, &err));
  EXPECT_NE(err.find("vs_rad_s"), std::string::npos);
  EXPECT_FALSE(Effect::from_spec({"viscous", {{"fv", 1.0}}}, &e, &err));
  EXPECT_NE(err.find("no parameter 'fv'"), std::string::npos);
  EXPECT_FALSE(Effect::from_spec({"viscous", {{"fv_Nm_s_per_rad", -1.0}}}, &e, &err));
  ASSERT_TRUE(Effect::from_spec({"stribeck", {{"delta_fs_Nm", 2.0}, {"vs_rad_s", 0.1}}}, &e, &err));
  EXPECT_EQ(e.param("exponent"), 2.0);  // default filled
}

TEST(Effects, hand_values) {
  auto eval = [](EffectSpec spec, EffectInput in) {
    Effect e;
    std::string err;
    EXPECT_TRUE(Effect::from_spec(spec, &e, &err)) << err;
    return effect_torque_Nm(e, in, 0.0);
  };
  EffectInput in;
  in.q_rad = 0.25;
  in.dq_rad_s = 0.1;
  in.ddq_rad_s2 = 2.0;
  in.temp_C = 50.0;
  in.load_Nm = -30.0;
  EXPECT_NEAR(eval({"stribeck", {{"delta_fs_Nm", 2.0}, {"vs_rad_s", 0.1}}}, in), 2.0 * std::exp(-1.0), 1e-12);
  EXPECT_NEAR(eval({"temperature_viscous", {{"dfv_dT_Nm_s_per_rad_K", -0.2}, {"reference_C", 40}}}, in), -0.2 * 10 * 0.1, 1e-12);
  EXPECT_NEAR(eval({"position_ripple", {{"period_rad", 1.0}, {"a1_Nm", 0.5}, {"b2_Nm", 0.3}}}, in),
              0.5 * std::sin(2 * M_PI * 0.25) + 0.3 * std::cos(4 * M_PI * 0.25), 1e-12);
  EXPECT_NEAR(eval({"inertia", {{"j_kg_m2", 0.7}}}, in), 1.4, 1e-12);
  EXPECT_NEAR(eval({"load_friction", {{"mu", 0.05}}}, in), 1.5, 1e-12);
  EXPECT_NEAR(eval({"velocity_poly", {{"fb_Nm_s2_per_rad2", 3.0}, {"ft_Nm_s3_per_rad3", 10.0}}}, in), 3 * 0.01 + 10 * 0.001, 1e-12);
  // Panda friction (Gaz 2019): phi1/(1+exp(-phi2 (v+phi3))) - phi1/(1+exp(-phi2 phi3)).
  const double phi1 = 0.54615, phi2 = 5.1181, phi3 = 0.039533;
  const double published = phi1 / (1 + std::exp(-phi2 * (0.1 + phi3))) - phi1 / (1 + std::exp(-phi2 * phi3));
  EXPECT_NEAR(eval({"coulomb", {{"fc_Nm", phi1 / 2}, {"b_s_per_rad", phi2}, {"v_offset_rad_s", phi3}}}, in), published, 1e-12);
}

TEST(Effects, regressor_row_times_linear_parameters_is_the_torque) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const std::vector<EffectSpec> specs = {
      {"coulomb", {{"fc_Nm", 1.3}, {"b_s_per_rad", 20.0}}},
      {"viscous", {{"fv_Nm_s_per_rad", 2.0}}},
      {"velocity_poly", {{"fb_Nm_s2_per_rad2", -0.5}, {"ft_Nm_s3_per_rad3", 0.2}}},
      {"stribeck", {{"delta_fs_Nm", 2.0}, {"vs_rad_s", 0.05}, {"exponent", 1.3}}},
      {"temperature_viscous", {{"dfv_dT_Nm_s_per_rad_K", 0.02}, {"reference_C", 30.0}}},
      {"position_ripple", {{"period_rad", 0.3}, {"a1_Nm", 1}, {"b1_Nm", -2}, {"a2_Nm", 0.5}, {"b3_Nm", 0.1}}},
      {"inertia", {{"j_kg_m2", 0.4}}},
      {"load_friction", {{"mu", 0.03}}},
  };
  for (const auto& spec : specs) {
    Effect e;
    std::string err;
    ASSERT_TRUE(Effect::from_spec(spec, &e, &err)) << err;
    const LinearPart lp = linear_part(e.kind);
    ASSERT_GT(lp.count, 0) << spec.effect;
    for (int k = 0; k < 20; ++k) {
      EffectInput in{3 * u(rng), 2 * u(rng), 5 * u(rng), 40 + 20 * u(rng), 50 * u(rng)};
      std::array<double, kMaxEffectParams> row{};
      effect_regressor(e, in, 0.0, row);
      double sum = 0.0;
      for (int i = 0; i < lp.count; ++i) sum += row[i] * e.p[lp.index[i]];
      EXPECT_NEAR(sum, effect_torque_Nm(e, in, 0.0), 1e-12) << spec.effect;
    }
  }
}

TEST(Effects, dahl_state_matches_fine_integration_and_lags_after_reversal) {
  Effect e;
  std::string err;
  ASSERT_TRUE(Effect::from_spec({"hysteresis", {{"sigma_Nm_per_rad", 400.0}, {"fc_Nm", 2.0}}}, &e, &err));
  // Thesis 001 eq. (3.7)-(3.8) in tau: dtau/dt = sigma v - (sigma/fc)|v| tau. Euler, tiny steps.
  double tau_exact = 0.0, tau_euler = 0.0;
  EffectInput in;
  for (int k = 0; k < 2000; ++k) {
    in.dq_rad_s = 0.02 * std::sin(2 * M_PI * k / 1000.0);
    tau_exact = effect_advance_state(e, in, tau_exact, 1e-3);
    for (int s = 0; s < 1000; ++s)
      tau_euler += 1e-6 * (400.0 * in.dq_rad_s - 200.0 * std::abs(in.dq_rad_s) * tau_euler);
  }
  EXPECT_NEAR(tau_exact, tau_euler, 1e-3);
  // Long motion saturates at fc; right after a reversal the torque still has the old sign.
  double tau = 0.0;
  in.dq_rad_s = 0.1;
  for (int k = 0; k < 1000; ++k) tau = effect_advance_state(e, in, tau, 1e-3);
  EXPECT_NEAR(tau, 2.0, 1e-6);  // exp(-200/rad * 0.1 rad) left
  in.dq_rad_s = -0.1;
  tau = effect_advance_state(e, in, tau, 1e-3);
  EXPECT_GT(tau, 1.0);
}

TEST(Effects, sensor_effects_change_the_current_not_the_torque) {
  std::vector<EffectSpec> fx = {{"torque_constant", {{"kt_ratio", 1.1}}}, {"current_offset", {{"i0_A", 0.05}}}};
  const JointFriction f = build(FrictionTable{}, fx, 20.0);
  EXPECT_NEAR(f.current_from_torque_A(22.0), 22.0 / (20.0 * 1.1) + 0.05, 1e-12);
  EXPECT_EQ(f.torque_Nm(at_speed(1.0), {}), 0.0);
}

TEST(Effects, torque_offset_is_the_torque_sensors_bias_not_a_torque) {
  const JointFriction f = build(FrictionTable{}, {{"torque_offset", {{"tau0_Nm", -0.3}}}}, 20.0);
  EXPECT_NEAR(f.measured_torque_Nm(2.0), 1.7, 1e-15);  // tau_meas = tau + tau0
  EXPECT_EQ(f.torque_offset_Nm(), -0.3);
  EXPECT_EQ(f.torque_Nm(at_speed(1.0), {}), 0.0);       // the motor supplies nothing for it
  EXPECT_EQ(f.current_from_torque_A(20.0), 1.0);         // nor does the current sensor see it
  Effect e;
  std::string err;
  ASSERT_TRUE(Effect::from_spec({"torque_offset", {{"tau0_Nm", 0.2}}}, &e, &err)) << err;
  ASSERT_EQ(linear_part(e.kind).count, 1);
  std::array<double, 1> row{};
  effect_regressor(e, at_speed(-0.5), 0.0, row);
  EXPECT_EQ(row[0], 1.0);
}

}  // namespace
}  // namespace ff::model

#include "model/fast_trig.hpp"

namespace ff::model {
namespace {

TEST(FastTrig, matches_libm_to_a_few_ulp_over_every_quadrant) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-50.0, 50.0);
  double worst = 0.0;
  for (int i = 0; i < 200000; ++i) {
    const double x = u(rng);
    double s = 0, c = 0;
    fast_sincos(x, &s, &c);
    worst = std::max({worst, std::abs(s - std::sin(x)), std::abs(c - std::cos(x))});
  }
  for (double x : {0.0, -0.0, M_PI / 4, M_PI / 2, M_PI, -M_PI, 1.5 * M_PI, 1e4, -1e4}) {
    double s = 0, c = 0;
    fast_sincos(x, &s, &c);
    worst = std::max({worst, std::abs(s - std::sin(x)), std::abs(c - std::cos(x))});
  }
  EXPECT_LT(worst, 5e-16);
}

}  // namespace
}  // namespace ff::model
