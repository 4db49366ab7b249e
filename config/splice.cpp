#include "config/splice.hpp"

#include <algorithm>
#include <charconv>

namespace ff::config {

bool edits_valid(std::string_view text, const std::vector<ScalarEdit>& edits) {
  std::vector<const ScalarEdit*> sorted;
  for (const ScalarEdit& e : edits) {
    if (e.byte_begin > e.byte_end || e.byte_end > text.size()) return false;
    sorted.push_back(&e);
  }
  std::sort(sorted.begin(), sorted.end(),
            [](const ScalarEdit* a, const ScalarEdit* b) { return a->byte_begin < b->byte_begin; });
  for (std::size_t i = 1; i < sorted.size(); ++i)
    if (sorted[i]->byte_begin < sorted[i - 1]->byte_end) return false;
  return true;
}

std::string splice_scalars(const std::string& text, const std::vector<ScalarEdit>& edits) {
  if (!edits_valid(text, edits)) return text;
  std::vector<const ScalarEdit*> sorted;
  for (const ScalarEdit& e : edits) sorted.push_back(&e);
  std::sort(sorted.begin(), sorted.end(),
            [](const ScalarEdit* a, const ScalarEdit* b) { return a->byte_begin < b->byte_begin; });
  std::string out;
  out.reserve(text.size());
  std::size_t at = 0;
  for (const ScalarEdit* e : sorted) {
    out.append(text, at, e->byte_begin - at);
    out += e->new_text;
    at = e->byte_end;
  }
  out.append(text, at, std::string::npos);
  return out;
}

ScalarEdit number_edit(const Node& scalar, double value) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, value);
  return {scalar.byte_begin, scalar.byte_end, std::string(buf, r.ptr)};
}

std::optional<std::string> add_key(const std::string& text, const Node& root,
                                   std::string_view path, std::string_view key,
                                   std::string_view value_text) {
  const Node* map = path.empty() ? &root : find_path(root, path);
  if (map == nullptr || !map->is_mapping() || map->entries.empty() || map->find(key) != nullptr)
    return std::nullopt;
  const MapEntry& last = map->entries.back();
  // A block mapping's keys start their own lines: only blanks before the key on its line.
  const std::size_t line_start = text.rfind('\n', last.key.byte_begin == 0 ? 0 : last.key.byte_begin - 1);
  const std::size_t indent_begin = line_start == std::string::npos ? 0 : line_start + 1;
  if (last.key.byte_begin < indent_begin) return std::nullopt;
  const std::string_view indent(text.data() + indent_begin, last.key.byte_begin - indent_begin);
  if (indent.find_first_not_of(' ') != std::string_view::npos) return std::nullopt;  // flow mapping
  // The new line goes after the line where the last value ends.
  std::size_t value_end = 0;
  if (last.value.is_scalar()) {
    if (last.value.style == ScalarStyle::literal || last.value.style == ScalarStyle::folded)
      return std::nullopt;
    value_end = last.value.byte_end;
  } else {
    // Flow collections only: the collection ends on the key's line.
    const std::size_t eol = text.find('\n', last.key.byte_begin);
    const std::string_view rest(text.data() + last.key.byte_begin,
                                (eol == std::string::npos ? text.size() : eol) - last.key.byte_begin);
    const std::size_t colon = rest.find(':');
    if (colon == std::string_view::npos) return std::nullopt;
    const std::size_t first = rest.find_first_not_of(' ', colon + 1);
    if (first == std::string_view::npos || (rest[first] != '[' && rest[first] != '{'))
      return std::nullopt;
    int depth = 0;  // the collection must close on this line
    for (const char c : rest.substr(first)) depth += (c == '[' || c == '{') - (c == ']' || c == '}');
    if (depth != 0) return std::nullopt;
    value_end = last.key.byte_begin + first;
  }
  std::size_t eol = text.find('\n', value_end);
  std::string out = text;
  std::string line = std::string(indent) + std::string(key) + ": " + std::string(value_text) + "\n";
  if (eol == std::string::npos) {
    out += "\n" + line;
  } else {
    out.insert(eol + 1, line);
  }
  return out;
}

}  // namespace ff::config
