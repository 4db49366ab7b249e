#include "config/yaml_dom.hpp"

#include <yaml.h>

#include <charconv>
#include <string>

namespace ff::config {
namespace {

// libyaml's yaml_mark_t.index counts characters; scalars are spliced by byte. Decoding
// the (already validated) UTF-8 once gives the byte offset of every character.
class ByteMap {
 public:
  ByteMap(std::string_view text, std::size_t base) : size_(text.size()), base_(base) {
    bool ascii = true;
    for (const char c : text) ascii = ascii && static_cast<unsigned char>(c) < 0x80;
    if (ascii) return;
    for (std::size_t i = 0; i < text.size(); ++i)
      if ((static_cast<unsigned char>(text[i]) & 0xC0) != 0x80) starts_.push_back(i);
  }
  std::size_t byte(std::size_t char_index) const noexcept {
    if (starts_.empty()) return base_ + (char_index < size_ ? char_index : size_);
    return base_ + (char_index < starts_.size() ? starts_[char_index] : size_);
  }

 private:
  std::size_t size_;
  std::size_t base_;  // bytes before the parsed text (a byte-order mark)
  std::vector<std::size_t> starts_;  // empty: pure ASCII, index == byte
};

ScalarStyle style_of(yaml_scalar_style_t s) noexcept {
  switch (s) {
    case YAML_SINGLE_QUOTED_SCALAR_STYLE: return ScalarStyle::single_quoted;
    case YAML_DOUBLE_QUOTED_SCALAR_STYLE: return ScalarStyle::double_quoted;
    case YAML_LITERAL_SCALAR_STYLE: return ScalarStyle::literal;
    case YAML_FOLDED_SCALAR_STYLE: return ScalarStyle::folded;
    default: return ScalarStyle::plain;
  }
}

// 1-based line and column of a byte offset (for reader errors, which report a byte offset).
void position_of(std::string_view text, std::size_t offset, int& line, int& col) {
  line = 1;
  col = 1;
  for (std::size_t i = 0; i < offset && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      col = 1;
    } else if ((static_cast<unsigned char>(text[i]) & 0xC0) != 0x80) {
      ++col;
    }
  }
}

class Builder {
 public:
  // A UTF-8 byte-order mark is skipped here: with the encoding set explicitly, libyaml
  // would take it for content. Byte offsets still count it.
  static constexpr std::string_view kBom = "\xEF\xBB\xBF";
  Builder(std::string_view text, const std::string& name)
      : bom_(text.substr(0, kBom.size()) == kBom ? kBom.size() : 0),
        text_(text.substr(bom_)),
        name_(name),
        bytes_(text_, bom_) {}

  DomResult run() {
    yaml_parser_t parser;
    if (!yaml_parser_initialize(&parser)) {
      error(0, 0, "cannot initialise the YAML parser (out of memory)");
      return std::move(result_);
    }
    // libyaml asserts a non-null input: an empty std::string_view{} has data() == nullptr
    // (found by fuzz/replay_test.cpp; it aborted load_robot_text(std::string_view{}, ...)).
    static constexpr unsigned char kEmpty[] = "";
    yaml_parser_set_input_string(
        &parser, text_.data() != nullptr ? reinterpret_cast<const unsigned char*>(text_.data()) : kEmpty,
        text_.size());
    yaml_parser_set_encoding(&parser, YAML_UTF8_ENCODING);
    bool done = false;
    while (!done) {
      yaml_event_t ev;
      if (!yaml_parser_parse(&parser, &ev)) {
        syntax_error(parser);
        break;
      }
      done = !handle(ev);
      yaml_event_delete(&ev);
    }
    yaml_parser_delete(&parser);
    if (!result_.errors.empty()) result_.root.reset();
    return std::move(result_);
  }

 private:
  struct Frame {
    Node* node;
    bool want_key;  // mappings: the next node is a key
  };

  void error(int line, int col, std::string message) {
    result_.errors.push_back({name_, line, col, std::move(message)});
  }
  void error_at(const yaml_mark_t& m, std::string message) {
    error(static_cast<int>(m.line) + 1, static_cast<int>(m.column) + 1, std::move(message));
  }

  void syntax_error(const yaml_parser_t& p) {
    std::string what = p.problem ? p.problem : "unknown error";
    if (p.error == YAML_READER_ERROR) {
      int line = 0, col = 0;
      position_of(text_, p.problem_offset, line, col);
      error(line, col, "invalid input: " + what + " (the file must be UTF-8 text)");
      return;
    }
    const std::size_t at = bytes_.byte(p.problem_mark.index) - bom_;
    if (at < text_.size() && text_[at] == '\t')
      what += " (a tab: YAML indentation must use spaces)";
    std::string message = "YAML syntax error";
    if (p.context != nullptr) message.append(" ").append(p.context);
    message.append(": ").append(what);
    error_at(p.problem_mark, std::move(message));
  }

  // Returns false to stop parsing.
  bool handle(const yaml_event_t& ev) {
    switch (ev.type) {
      case YAML_STREAM_END_EVENT: return false;
      case YAML_DOCUMENT_START_EVENT:
        if (++documents_ > 1) {
          error_at(ev.start_mark, "only one YAML document per file is allowed");
          return false;
        }
        return true;
      case YAML_ALIAS_EVENT:
        error_at(ev.start_mark, "aliases (*name) are not supported: write the value out");
        return false;
      case YAML_SCALAR_EVENT: {
        if (!plain_node(ev, ev.data.scalar.anchor, ev.data.scalar.tag)) return false;
        Node n;
        n.kind = NodeKind::scalar;
        set_mark(n, ev.start_mark);
        n.value.assign(reinterpret_cast<const char*>(ev.data.scalar.value), ev.data.scalar.length);
        n.style = style_of(ev.data.scalar.style);
        n.byte_begin = bytes_.byte(ev.start_mark.index);
        n.byte_end = bytes_.byte(ev.end_mark.index);
        return attach(std::move(n)) != nullptr;
      }
      case YAML_SEQUENCE_START_EVENT:
      case YAML_MAPPING_START_EVENT: {
        const bool map = ev.type == YAML_MAPPING_START_EVENT;
        if (!plain_node(ev, map ? ev.data.mapping_start.anchor : ev.data.sequence_start.anchor,
                        map ? ev.data.mapping_start.tag : ev.data.sequence_start.tag))
          return false;
        if (stack_.size() >= static_cast<std::size_t>(kMaxDepth)) {
          error_at(ev.start_mark, "nesting deeper than " + std::to_string(kMaxDepth) + " levels");
          return false;
        }
        Node n;
        n.kind = map ? NodeKind::mapping : NodeKind::sequence;
        set_mark(n, ev.start_mark);
        Node* p = attach(std::move(n));
        if (p == nullptr) return false;
        stack_.push_back({p, true});
        return true;
      }
      case YAML_SEQUENCE_END_EVENT:
      case YAML_MAPPING_END_EVENT:
        if (!stack_.empty()) stack_.pop_back();
        return true;
      default: return true;  // stream start, document end, no event
    }
  }

  bool plain_node(const yaml_event_t& ev, const yaml_char_t* anchor, const yaml_char_t* tag) {
    if (anchor != nullptr) {
      error_at(ev.start_mark, "anchors (&name) are not supported: write the value out");
      return false;
    }
    if (tag != nullptr) {
      error_at(ev.start_mark, "explicit tags (!tag) are not supported");
      return false;
    }
    return true;
  }

  static void set_mark(Node& n, const yaml_mark_t& m) {
    n.line = static_cast<int>(m.line) + 1;
    n.col = static_cast<int>(m.column) + 1;
  }

  // Places n in the tree and returns its address (stable until its parent grows again,
  // which happens only after n is complete), or nullptr to stop.
  Node* attach(Node n) {
    if (stack_.empty()) {
      result_.root = std::make_unique<Node>(std::move(n));
      return result_.root.get();
    }
    Frame& f = stack_.back();
    if (f.node->is_sequence()) {
      f.node->items.push_back(std::move(n));
      return &f.node->items.back();
    }
    if (!f.want_key) {
      f.want_key = true;
      f.node->entries.back().value = std::move(n);
      return &f.node->entries.back().value;
    }
    if (!n.is_scalar()) {
      error(n.line, n.col, "mapping keys must be plain names, not a " +
                               std::string(to_string(n.kind)));
      return nullptr;
    }
    for (const MapEntry& e : f.node->entries) {
      if (e.key.value == n.value) {
        error(n.line, n.col, "duplicate key '" + n.value + "' (first at line " +
                                 std::to_string(e.key.line) + ")");
        break;  // keep parsing to find further errors; the tree is dropped at the end
      }
    }
    f.want_key = false;
    f.node->entries.push_back({std::move(n), Node{}});
    return &f.node->entries.back().key;
  }

  std::size_t bom_;
  std::string_view text_;  // without the byte-order mark
  const std::string& name_;
  ByteMap bytes_;
  DomResult result_;
  std::vector<Frame> stack_;
  int documents_ = 0;
};

}  // namespace

const Node* Node::find(std::string_view key) const noexcept {
  if (kind != NodeKind::mapping) return nullptr;
  for (const MapEntry& e : entries)
    if (e.key.value == key) return &e.value;
  return nullptr;
}

bool Node::is_null() const noexcept {
  return kind == NodeKind::scalar && style == ScalarStyle::plain &&
         (value.empty() || value == "~" || value == "null" || value == "Null" || value == "NULL");
}

DomResult parse_yaml(std::string_view text, const std::string& name) {
  try {
    return Builder(text, name).run();
  } catch (const std::exception& e) {  // bad_alloc: report, never throw out of the loader
    DomResult r;
    r.errors.push_back({name, 0, 0, std::string("cannot parse: ") + e.what()});
    return r;
  }
}

const Node* find_path(const Node& root, std::string_view path) noexcept {
  const Node* n = &root;
  std::size_t i = 0;
  while (n != nullptr && i < path.size()) {
    if (path[i] == '.') {
      ++i;
      continue;
    }
    if (path[i] == '[') {
      const std::size_t close = path.find(']', i);
      if (close == std::string_view::npos || !n->is_sequence()) return nullptr;
      std::size_t index = 0;
      const char* b = path.data() + i + 1;
      const char* e = path.data() + close;
      const auto [ptr, ec] = std::from_chars(b, e, index);
      if (ec != std::errc() || ptr != e || index >= n->items.size()) return nullptr;
      n = &n->items[index];
      i = close + 1;
      continue;
    }
    const std::size_t end = path.find_first_of(".[", i);
    const std::string_view key =
        path.substr(i, end == std::string_view::npos ? std::string_view::npos : end - i);
    n = n->find(key);
    i = end == std::string_view::npos ? path.size() : end;
  }
  return n;
}

const char* to_string(NodeKind kind) noexcept {
  switch (kind) {
    case NodeKind::scalar: return "scalar";
    case NodeKind::mapping: return "mapping";
    case NodeKind::sequence: return "list";
  }
  return "node";
}

}  // namespace ff::config
