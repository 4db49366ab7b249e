// Rewriting values in a YAML file without disturbing it: the model lab writes identified
// parameters back into a robot file this way, so comments, order and layout stay.
// Positions come from the DOM (Node::byte_begin/byte_end). Not RT.
#pragma once

#include "config/yaml_dom.hpp"

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace ff::config {

struct ScalarEdit {
  std::size_t byte_begin = 0, byte_end = 0;  // the scalar as written (quotes included)
  std::string new_text;                      // written verbatim (quote it yourself if needed)
};

// True when every edit lies within text and no two edits overlap (any order).
bool edits_valid(std::string_view text, const std::vector<ScalarEdit>& edits);

// Replaces each edit's byte range by its new_text. Precondition: edits_valid(); when it
// does not hold, text is returned unchanged.
std::string splice_scalars(const std::string& text, const std::vector<ScalarEdit>& edits);

// The edit that sets a plain scalar node to a number (shortest round-trip text).
ScalarEdit number_edit(const Node& scalar, double value);

// Adds "key: value" to the block mapping at path ("" = top level, "joints[0].link") after
// its last entry, with that entry's indentation. Only for block mappings whose last entry
// is a single-line scalar or a flow collection; returns nullopt otherwise (or when the key
// exists already).
std::optional<std::string> add_key(const std::string& text, const Node& root,
                                   std::string_view path, std::string_view key,
                                   std::string_view value_text);

}  // namespace ff::config
