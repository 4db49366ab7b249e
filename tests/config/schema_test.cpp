// Schema machinery: number parsing, suggestions, and a Fields round on a small table.
#include "config/schema.hpp"

#include <gtest/gtest.h>

#include <clocale>

namespace {

using namespace ff::config;

TEST(ParseNumber, accepts_plain_decimal_and_exponent_forms) {
  EXPECT_EQ(parse_number("1.5"), 1.5);
  EXPECT_EQ(parse_number("-2"), -2.0);
  EXPECT_EQ(parse_number("+3"), 3.0);
  EXPECT_EQ(parse_number("1.966e-3"), 1.966e-3);
  EXPECT_EQ(parse_number(".5"), 0.5);
}

TEST(ParseNumber, rejects_non_finite_partial_and_localized_text) {
  for (const char* s : {"nan", "NaN", "inf", "-inf", ".inf", ".nan", "1e999", "-1e999", "1,5", "1.5x",
                        " 1", "1 ", "", "+", "0x10", "++1", "1e"})
    EXPECT_FALSE(parse_number(s)) << s;
}

TEST(ParseNumber, ignores_the_c_locale_decimal_separator) {
  // Whatever locale the process runs in, "1.5" is one and a half (from_chars is locale-free).
  std::setlocale(LC_NUMERIC, "de_DE.UTF-8");  // may not exist; harmless then
  EXPECT_EQ(parse_number("1.5"), 1.5);
  EXPECT_FALSE(parse_number("1,5"));
  std::setlocale(LC_NUMERIC, "C");
}

TEST(ParseInteger, requires_full_consumption) {
  EXPECT_EQ(parse_integer("127"), 127);
  EXPECT_EQ(parse_integer("+1"), 1);
  EXPECT_FALSE(parse_integer("1.0"));
  EXPECT_FALSE(parse_integer("1e3"));
  EXPECT_FALSE(parse_integer("99999999999999999999"));
}

TEST(DidYouMean, finds_typos_and_unit_suffix_slips) {
  const std::string_view keys[] = {"mass_kg", "com_m", "inertia_kg_m2"};
  EXPECT_EQ(did_you_mean("massx", keys), "mass_kg");
  EXPECT_EQ(did_you_mean("mass", keys), "mass_kg");
  EXPECT_EQ(did_you_mean("com", keys), "com_m");
  EXPECT_EQ(did_you_mean("inertia", keys), "inertia_kg_m2");
  EXPECT_FALSE(did_you_mean("temperature", keys));
  EXPECT_EQ(edit_distance("kitten", "sitting"), 3u);
  EXPECT_EQ(edit_distance("", "abc"), 3u);
}

constexpr std::string_view kModes[] = {"fast", "slow"};
constexpr Key kKeys[] = {
    {.name = "angle_deg", .unit = kDeg, .required = true, .min = -180, .max = 180,
     .description = "an angle"},
    {.name = "gain", .default_number = 2, .min = 0, .min_open = true, .description = "a gain"},
    {.name = "mode", .type = Type::choice, .default_text = "slow", .choices = kModes,
     .description = "a mode"},
    {.name = "offset_m", .type = Type::vec3, .unit = kMetre, .description = "an offset"},
};
constexpr Section kTest{"test", kKeys, "A test section."};

TEST(Fields, converts_to_si_and_applies_defaults) {
  const auto dom = parse_yaml("angle_deg: 90\noffset_m: [1, 2, 3]\n", "t");
  ASSERT_TRUE(dom.root);
  Diagnostics d("t");
  const Fields f(dom.root.get(), kTest, d);
  EXPECT_TRUE(d.ok());
  EXPECT_DOUBLE_EQ(f.number("angle_deg"), kPi / 2);
  EXPECT_EQ(f.raw_number("angle_deg"), 90.0);
  EXPECT_EQ(f.number("gain"), 2.0);
  EXPECT_EQ(f.text("mode"), "slow");
  EXPECT_EQ(f.choice("mode"), 1u);
  EXPECT_EQ(f.vec3("offset_m"), Eigen::Vector3d(1, 2, 3));
  EXPECT_TRUE(f.has("angle_deg"));
  EXPECT_FALSE(f.has("gain"));
}

TEST(Fields, reports_each_problem_at_its_node) {
  const auto dom = parse_yaml("gain: 0\nmode: fats\nextra: 1\noffset_m: [1, x, 3]\n", "t");
  ASSERT_TRUE(dom.root);
  Diagnostics d("t");
  const Fields f(dom.root.get(), kTest, d);
  ASSERT_EQ(d.errors().size(), 5u) << format_errors(d.errors());
  EXPECT_EQ(d.errors()[0].message, "unknown key 'extra' in 'test'");
  EXPECT_EQ(d.errors()[0].line, 3);
  EXPECT_EQ(d.errors()[1].message, "missing required key 'angle_deg' (a number in degrees) in 'test'");
  EXPECT_EQ(d.errors()[2].message, "expected 'gain' > 0, got 0");
  EXPECT_EQ(d.errors()[3].message, "expected one of fast|slow for 'mode', got 'fats' (did you mean 'fast'?)");
  EXPECT_EQ(d.errors()[4].line, 4);
  EXPECT_EQ(d.errors()[4].col, 15);
  EXPECT_FALSE(f.clean());
}

constexpr Key kAutoKeys[] = {
    {.name = "limit_Nm", .type = Type::number_or_auto, .unit = kNm, .default_text = "auto",
     .min = 0, .description = "auto or a limit"},
    {.name = "step_rad", .type = Type::number_or_auto, .unit = kRad, .min = 0,
     .description = "a step, default 0"},
};
constexpr Section kAuto{"auto test", kAutoKeys, "number_or_auto keys."};

TEST(Fields, number_or_auto_takes_auto_a_number_or_the_default) {
  const auto dom = parse_yaml("limit_Nm: 2.5\nstep_rad: auto\n", "t");
  ASSERT_TRUE(dom.root);
  Diagnostics d("t");
  const Fields f(dom.root.get(), kAuto, d);
  EXPECT_TRUE(d.ok()) << format_errors(d.errors());
  EXPECT_FALSE(f.is_auto("limit_Nm"));
  EXPECT_EQ(f.number("limit_Nm"), 2.5);
  EXPECT_TRUE(f.is_auto("step_rad"));

  const auto empty = parse_yaml("{}\n", "t");
  const Fields g(empty.root.get(), kAuto, d);
  EXPECT_TRUE(g.is_auto("limit_Nm"));   // default_text "auto"
  EXPECT_FALSE(g.is_auto("step_rad"));  // default 0
  EXPECT_EQ(g.number("step_rad"), 0.0);

  const auto bad = parse_yaml("limit_Nm: -1\nstep_rad: 'auto'\n", "t");
  Diagnostics e("t");
  const Fields h(bad.root.get(), kAuto, e);
  ASSERT_EQ(e.errors().size(), 2u) << format_errors(e.errors());
  EXPECT_EQ(e.errors()[0].message, "expected 'limit_Nm' >= 0 Nm, got -1");
  EXPECT_NE(e.errors()[1].message.find("expected auto or a number in rad for 'step_rad'"),
            std::string::npos);
  EXPECT_NE(describe_section(kAuto).find("limit_Nm: auto or a number in Nm, range >= 0, default auto"),
            std::string::npos)
      << describe_section(kAuto);
}

TEST(Fields, suggests_keys_another_reader_owns) {
  const auto dom = parse_yaml("trut: {}\n", "t");
  Diagnostics d("t");
  constexpr std::string_view kOther[] = {"truth"};
  const Fields f(dom.root.get(), kTest, d, nullptr, kOther);
  ASSERT_FALSE(d.errors().empty());
  EXPECT_EQ(d.errors()[0].message, "unknown key 'trut' in 'test' (did you mean 'truth'?)");
}

TEST(DescribeSection, prints_type_unit_range_default_and_description) {
  const std::string doc = describe_section(kTest);
  EXPECT_NE(doc.find("angle_deg: a number in degrees, range [-180, 180], required. an angle"),
            std::string::npos)
      << doc;
  EXPECT_NE(doc.find("gain: a number, range > 0, default 2. a gain"), std::string::npos) << doc;
  EXPECT_NE(doc.find("mode: one of fast|slow, default slow"), std::string::npos) << doc;
}

TEST(FormatError, is_file_line_col_message) {
  EXPECT_EQ(format_error({"r.yaml", 3, 7, "expected a number"}), "r.yaml:3:7: expected a number");
  EXPECT_EQ(format_error({"r.yaml", 0, 0, "cannot open the file"}), "r.yaml: cannot open the file");
}

}  // namespace
