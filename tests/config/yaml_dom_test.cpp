// The positioned DOM: positions are 1-based (line, column of the node's start), scalar byte
// ranges cover the scalar as written, and the restrictions are reported, not thrown.
#include "config/yaml_dom.hpp"

#include "config/robot_loader.hpp"

#include <gtest/gtest.h>

#include <string>
#include <string_view>

namespace {

using ff::config::find_path;
using ff::config::Node;
using ff::config::parse_yaml;
using ff::config::ScalarStyle;

std::string text_of(const std::string& text, const Node& n) {
  return text.substr(n.byte_begin, n.byte_end - n.byte_begin);
}

TEST(YamlDom, records_line_column_and_byte_range_of_scalars) {
  const std::string text =
      "# comment\n"
      "a: 1.5   # trailing\n"
      "b:\n"
      "  - {x: 'q', y: \"r s\"}\n"
      "  - plain text\n";
  const auto dom = parse_yaml(text, "t.yaml");
  ASSERT_TRUE(dom.errors.empty());
  ASSERT_TRUE(dom.root && dom.root->is_mapping());
  const Node* a = dom.root->find("a");
  ASSERT_TRUE(a);
  EXPECT_EQ(a->line, 2);
  EXPECT_EQ(a->col, 4);
  EXPECT_EQ(text_of(text, *a), "1.5");
  EXPECT_EQ(dom.root->entries[0].key.line, 2);
  EXPECT_EQ(dom.root->entries[0].key.col, 1);
  const Node* b = dom.root->find("b");
  ASSERT_TRUE(b && b->is_sequence());
  EXPECT_EQ(b->line, 4);
  EXPECT_EQ(b->col, 3);
  const Node* x = find_path(*dom.root, "b[0].x");
  ASSERT_TRUE(x);
  EXPECT_EQ(x->style, ScalarStyle::single_quoted);
  EXPECT_EQ(x->value, "q");
  EXPECT_EQ(text_of(text, *x), "'q'");
  EXPECT_EQ(x->col, 9);
  const Node* y = find_path(*dom.root, "b[0].y");
  ASSERT_TRUE(y);
  EXPECT_EQ(y->style, ScalarStyle::double_quoted);
  EXPECT_EQ(text_of(text, *y), "\"r s\"");
  const Node* p = find_path(*dom.root, "b[1]");
  ASSERT_TRUE(p);
  EXPECT_EQ(p->value, "plain text");
  EXPECT_EQ(text_of(text, *p), "plain text");
}

TEST(YamlDom, byte_offsets_account_for_multibyte_utf8) {
  const std::string text = "name: \xC3\xA9l\xC3\xA9ment  # \xE2\x82\xAC\nv: 42\n";
  const auto dom = parse_yaml(text, "t");
  ASSERT_TRUE(dom.root);
  const Node* name = dom.root->find("name");
  EXPECT_EQ(text_of(text, *name), "\xC3\xA9l\xC3\xA9ment");
  const Node* v = dom.root->find("v");
  EXPECT_EQ(text_of(text, *v), "42");
}

TEST(YamlDom, handles_crlf_line_ends_and_a_byte_order_mark) {
  const std::string crlf = "a: 1\r\nb: 22\r\n";
  auto dom = parse_yaml(crlf, "t");
  ASSERT_TRUE(dom.root);
  EXPECT_EQ(dom.root->find("b")->line, 2);
  EXPECT_EQ(text_of(crlf, *dom.root->find("b")), "22");
  const std::string bom = "\xEF\xBB\xBF" "a: 1\nb: x\n";
  dom = parse_yaml(bom, "t");
  ASSERT_TRUE(dom.root) << (dom.errors.empty() ? "" : dom.errors[0].message);
  EXPECT_EQ(dom.root->find("a")->line, 1);
  EXPECT_EQ(dom.root->find("a")->col, 4);
  EXPECT_EQ(text_of(bom, *dom.root->find("a")), "1");
  EXPECT_EQ(text_of(bom, *dom.root->find("b")), "x");
}

TEST(YamlDom, rejects_duplicate_keys_with_both_positions) {
  const auto dom = parse_yaml("a: 1\nb: 2\na: 3\n", "t");
  EXPECT_FALSE(dom.root);
  ASSERT_EQ(dom.errors.size(), 1u);
  EXPECT_EQ(dom.errors[0].line, 3);
  EXPECT_EQ(dom.errors[0].col, 1);
  EXPECT_EQ(dom.errors[0].message, "duplicate key 'a' (first at line 1)");
}

TEST(YamlDom, rejects_aliases_tags_and_complex_keys) {
  EXPECT_FALSE(parse_yaml("a: &x 1\nb: *x\n", "t").errors.empty());
  EXPECT_NE(parse_yaml("a: !!str 1\n", "t").errors.at(0).message.find("tags"), std::string::npos);
  EXPECT_NE(parse_yaml("? [1, 2]\n: 3\n", "t").errors.at(0).message.find("keys"), std::string::npos);
}

TEST(YamlDom, reports_syntax_errors_with_position) {
  const auto dom = parse_yaml("a: [1, 2\nb: 3\n", "t.yaml");
  ASSERT_EQ(dom.errors.size(), 1u);
  EXPECT_EQ(dom.errors[0].file, "t.yaml");
  EXPECT_GT(dom.errors[0].line, 0);
  EXPECT_NE(dom.errors[0].message.find("YAML syntax error"), std::string::npos);
}

TEST(YamlDom, a_null_empty_view_is_an_empty_stream_not_an_abort) {
  // std::string_view{} has data() == nullptr, which libyaml's input setter asserts against.
  const ff::config::DomResult r = parse_yaml(std::string_view{}, "null.yaml");
  EXPECT_EQ(r.root, nullptr);
  EXPECT_TRUE(r.errors.empty());
  EXPECT_FALSE(ff::config::load_robot_text(std::string_view{}, "null.yaml").errors.empty());
}

TEST(YamlDom, empty_stream_has_no_root_and_no_error) {
  const auto dom = parse_yaml("# only a comment\n", "t");
  EXPECT_TRUE(dom.errors.empty());
  EXPECT_FALSE(dom.root);
}

TEST(YamlDom, limits_nesting_depth) {
  std::string deep;
  for (int i = 0; i < ff::config::kMaxDepth + 1; ++i) deep += "[";
  const auto dom = parse_yaml(deep, "t");
  ASSERT_FALSE(dom.errors.empty());
  EXPECT_NE(dom.errors[0].message.find("nesting"), std::string::npos);
}

TEST(YamlDom, find_path_returns_null_for_missing_steps) {
  const auto dom = parse_yaml("a: {b: [1, 2]}\n", "t");
  ASSERT_TRUE(dom.root);
  EXPECT_EQ(find_path(*dom.root, "a.b[1]")->value, "2");
  EXPECT_EQ(find_path(*dom.root, "a.b[2]"), nullptr);
  EXPECT_EQ(find_path(*dom.root, "a.c"), nullptr);
  EXPECT_EQ(find_path(*dom.root, "a.b[x]"), nullptr);
  EXPECT_EQ(find_path(*dom.root, "a[0]"), nullptr);
}

TEST(YamlDom, null_is_an_empty_or_tilde_plain_scalar) {
  const auto dom = parse_yaml("a:\nb: ~\nc: ''\n", "t");
  ASSERT_TRUE(dom.root);
  EXPECT_TRUE(dom.root->find("a")->is_null());
  EXPECT_TRUE(dom.root->find("b")->is_null());
  EXPECT_FALSE(dom.root->find("c")->is_null());
}

}  // namespace
