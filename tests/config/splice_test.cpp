// Writing values back into a file: comments, order and layout survive.
#include "config/splice.hpp"

#include "config/robot_loader.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

namespace {

using namespace ff::config;

std::string read(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(SpliceScalars, rewrites_friction_values_of_the_shipped_file_keeping_comments) {
  const std::string path = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";
  const std::string text = read(path);
  const auto dom = parse_yaml(text, path);
  ASSERT_TRUE(dom.root);
  const Node* fc = find_path(*dom.root, "joints[0].friction.sets[0].fc");
  const Node* fv = find_path(*dom.root, "joints[3].friction.sets[0].fv");
  ASSERT_TRUE(fc && fv);
  const ScalarEdit e_fc = number_edit(*fc, 0.9), e_fv = number_edit(*fv, 7.5e-4);
  EXPECT_EQ(e_fc.new_text, "0.9");
  const std::string out = splice_scalars(text, {e_fv, e_fc});  // any order
  // Everything outside the two scalars is unchanged, comments included.
  EXPECT_EQ(out.substr(0, fc->byte_begin), text.substr(0, fc->byte_begin));
  EXPECT_EQ(out.substr(fc->byte_begin, 3), "0.9");
  EXPECT_EQ(out.substr(fc->byte_begin + 3), text.substr(fc->byte_end, fv->byte_begin - fc->byte_end) +
                                                e_fv.new_text + text.substr(fv->byte_end));
  EXPECT_NE(out.find("# Table IV J1"), std::string::npos);
  EXPECT_NE(out.find("# ESTIMATES, not from the paper"), std::string::npos);
  const LoadResult r = load_robot_text(out, "spliced");
  ASSERT_TRUE(r.robot) << format_errors(r.errors);
  EXPECT_EQ(r.robot->joints[0].friction.sets[0].fc, 0.9);
  EXPECT_EQ(r.robot->joints[3].friction.sets[0].fv, 7.5e-4);
  EXPECT_EQ(r.robot->joints[1].friction.sets[0].fc, 0.8733);
}

TEST(SpliceScalars, replaces_quoted_scalars_including_their_quotes) {
  const std::string text = "name: 'old'  # keep\n";
  const auto dom = parse_yaml(text, "t");
  const Node* n = dom.root->find("name");
  EXPECT_EQ(splice_scalars(text, {{n->byte_begin, n->byte_end, "\"new\""}}), "name: \"new\"  # keep\n");
}

TEST(SpliceScalars, leaves_text_unchanged_for_overlapping_or_out_of_range_edits) {
  const std::string text = "a: 1\n";
  EXPECT_FALSE(edits_valid(text, {{0, 3, "x"}, {2, 4, "y"}}));
  EXPECT_EQ(splice_scalars(text, {{0, 3, "x"}, {2, 4, "y"}}), text);
  EXPECT_EQ(splice_scalars(text, {{3, 99, "x"}}), text);
  EXPECT_TRUE(edits_valid(text, {{3, 4, "2"}, {0, 1, "b"}}));
  EXPECT_EQ(splice_scalars(text, {{3, 4, "2"}, {0, 1, "b"}}), "b: 2\n");
}

TEST(AddKey, appends_to_a_block_mapping_with_its_indentation) {
  const std::string text =
      "top:\n"
      "  a: 1   # one\n"
      "  b: [1, 2]\n"
      "other: 3\n";
  const auto dom = parse_yaml(text, "t");
  ASSERT_TRUE(dom.root);
  const auto out = add_key(text, *dom.root, "top", "c", "4");
  ASSERT_TRUE(out);
  EXPECT_EQ(*out, "top:\n  a: 1   # one\n  b: [1, 2]\n  c: 4\nother: 3\n");
  const auto top = add_key(text, *dom.root, "", "z", "0");
  ASSERT_TRUE(top);
  EXPECT_EQ(*top, text + "z: 0\n");
  EXPECT_FALSE(add_key(text, *dom.root, "top", "a", "5"));      // exists
  EXPECT_FALSE(add_key(text, *dom.root, "missing", "a", "5"));  // no such mapping
}

TEST(AddKey, refuses_flow_mappings_and_nested_block_values) {
  const std::string flow = "m: {a: 1}\n";
  auto dom = parse_yaml(flow, "t");
  EXPECT_FALSE(add_key(flow, *dom.root, "m", "b", "2"));
  const std::string nested = "m:\n  a:\n    x: 1\n";
  dom = parse_yaml(nested, "t");
  EXPECT_FALSE(add_key(nested, *dom.root, "m", "b", "2"));
}

}  // namespace
