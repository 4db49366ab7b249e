// A small YAML document model built from libyaml's event API (not RT; configure time only).
// Every node remembers where it starts (1-based line and column, as libyaml's yaml_mark_t
// reports them) so that any later check can report FILE:LINE:COL. Scalars also keep their
// style and the byte range [byte_begin, byte_end) of their text in the file as written
// (quotes included for quoted styles), which splice_scalars() uses to rewrite values while
// keeping comments and layout.
//
// Restrictions (each reported as a ConfigError, never an exception): one document per
// file; mapping keys must be scalars; duplicate keys are rejected; anchors, aliases and
// explicit tags are rejected; nesting is limited to kMaxDepth levels.
#pragma once

#include "config/config_error.hpp"

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace ff::config {

enum class NodeKind { scalar, mapping, sequence };
enum class ScalarStyle { plain, single_quoted, double_quoted, literal, folded };

struct MapEntry;

struct Node {
  NodeKind kind = NodeKind::scalar;
  int line = 0, col = 0;  // 1-based start of the node
  // Scalars only.
  std::string value;
  ScalarStyle style = ScalarStyle::plain;
  std::size_t byte_begin = 0, byte_end = 0;  // byte offsets in the file text
  // Mappings only, in file order; keys are scalar nodes.
  std::vector<MapEntry> entries;
  // Sequences only.
  std::vector<Node> items;

  bool is_scalar() const noexcept { return kind == NodeKind::scalar; }
  bool is_mapping() const noexcept { return kind == NodeKind::mapping; }
  bool is_sequence() const noexcept { return kind == NodeKind::sequence; }
  // The value of key in a mapping, or nullptr (also for non-mappings).
  const Node* find(std::string_view key) const noexcept;
  // A plain scalar whose text is empty or "~"/"null": YAML's null.
  bool is_null() const noexcept;
};

struct MapEntry {
  Node key;
  Node value;
};

inline constexpr int kMaxDepth = 64;

struct DomResult {
  std::unique_ptr<Node> root;  // nullptr for an empty stream or on a syntax error
  std::vector<ConfigError> errors;
};

// Parses text (UTF-8). name is the file name used in errors.
DomResult parse_yaml(std::string_view text, const std::string& name);

// Path look-up for tools that edit files: "joints[1].friction.sets[0].fc".
// Returns nullptr if any step does not exist.
const Node* find_path(const Node& root, std::string_view path) noexcept;

const char* to_string(NodeKind kind) noexcept;

}  // namespace ff::config
