#include "config/schema.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <system_error>

namespace ff::config {
namespace {

// Shortest text that reads back as the same double.
std::string fmt(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

enum class NumberStatus { ok, malformed, not_finite };

NumberStatus parse_double(std::string_view text, double& out) noexcept {
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  if (text.empty()) return NumberStatus::malformed;
  const char* b = text.data();
  const char* e = b + text.size();
  const auto [ptr, ec] = std::from_chars(b, e, out, std::chars_format::general);
  if (ec == std::errc::result_out_of_range && ptr == e) return NumberStatus::not_finite;
  if (ec != std::errc() || ptr != e) {
    // YAML spellings of the non-finite values.
    std::string lower;
    for (const char c : text)
      lower.push_back(static_cast<char>(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c));
    if (lower == ".nan" || lower == ".inf" || lower == "-.inf") return NumberStatus::not_finite;
    return NumberStatus::malformed;
  }
  return std::isfinite(out) ? NumberStatus::ok : NumberStatus::not_finite;
}

std::string got(const Node& n) {
  if (n.is_sequence()) return "a list of " + std::to_string(n.items.size());
  if (!n.is_scalar()) return std::string("a ") + to_string(n.kind);
  if (n.is_null() || n.value.empty()) return "an empty value";
  if (n.style != ScalarStyle::plain)
    return "the quoted string \"" + n.value + "\" (write numbers without quotes)";
  return "'" + n.value + "'";
}

std::string type_words(const Key& k) {
  switch (k.type) {
    case Type::number: return "a number";
    case Type::number_or_auto: return "auto or a number";
    case Type::integer: return "an integer";
    case Type::sign: return "-1 or +1";
    case Type::string: return "a string";
    case Type::choice: {
      std::string s = "one of ";
      for (std::size_t i = 0; i < k.choices.size(); ++i) {
        if (i) s += '|';
        s += k.choices[i];
      }
      return s;
    }
    case Type::vec3: return "a list of 3 numbers";
    case Type::mapping: return "a mapping";
    case Type::sequence: return "a list";
  }
  return "a value";
}

std::vector<std::string_view> key_names(const Section& s) {
  std::vector<std::string_view> names;
  for (const Key& k : s.keys) names.push_back(k.name);
  return names;
}

}  // namespace

void Diagnostics::error(int line, int col, std::string message) {
  errors_.push_back({file_, line, col, std::move(message)});
}

std::optional<double> parse_number(std::string_view text) noexcept {
  double v = 0.0;
  if (parse_double(text, v) != NumberStatus::ok) return std::nullopt;
  return v;
}

std::optional<long long> parse_integer(std::string_view text) noexcept {
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  long long v = 0;
  const char* b = text.data();
  const char* e = b + text.size();
  const auto [ptr, ec] = std::from_chars(b, e, v);
  if (text.empty() || ec != std::errc() || ptr != e) return std::nullopt;
  return v;
}

std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0u : 1u)});
      diag = up;
    }
  }
  return row[b.size()];
}

std::optional<std::string_view> did_you_mean(std::string_view typed,
                                             std::span<const std::string_view> candidates) {
  std::optional<std::string_view> best;
  std::size_t best_d = 0;
  for (const std::string_view c : candidates) {
    const std::size_t d = edit_distance(typed, c);
    if (!best || d < best_d) {
      best = c;
      best_d = d;
    }
  }
  // A typo, a missing or different unit suffix: up to half the longer name, at least 2.
  if (best && best_d <= std::max<std::size_t>(2, std::max(typed.size(), best->size()) / 2))
    return best;
  return std::nullopt;
}

std::string did_you_mean_suffix(std::string_view typed,
                                std::span<const std::string_view> candidates) {
  const auto m = did_you_mean(typed, candidates);
  return m ? " (did you mean '" + std::string(*m) + "'?)" : std::string();
}

std::string range_text(const Key& k) {
  const bool lo = std::isfinite(k.min), hi = std::isfinite(k.max);
  if (lo && hi)
    return std::string(k.min_open ? "(" : "[") + fmt(k.min) + ", " + fmt(k.max) +
           (k.max_open ? ")" : "]");
  if (lo) return std::string(k.min_open ? "> " : ">= ") + fmt(k.min);
  if (hi) return std::string(k.max_open ? "< " : "<= ") + fmt(k.max);
  return {};
}

std::string expectation(const Key& k) {
  std::string s = type_words(k);
  if (!k.unit.words.empty() && k.type != Type::mapping && k.type != Type::sequence)
    s += " in " + std::string(k.unit.words);
  return s;
}

Fields::Fields(const Node* node, const Section& section, Diagnostics& diag, const Node* parent,
               std::span<const std::string_view> other_keys)
    : node_(node), parent_(parent), section_(section), diag_(diag), values_(section.keys.size()) {
  if (node_ == nullptr) return;  // absent section: defaults (the parent reported if required)
  const std::size_t errors_before = diag_.errors().size();
  if (!node_->is_mapping()) {
    diag_.error(*node_, "expected a mapping for '" + std::string(section_.name) + "', got " +
                            got(*node_));
    node_ = nullptr;
    clean_ = false;
    return;
  }
  std::vector<std::string_view> names = key_names(section_);
  names.insert(names.end(), other_keys.begin(), other_keys.end());
  std::vector<std::string_view> suggested;  // a typo explains the missing key: report it once
  for (const MapEntry& e : node_->entries) {
    std::size_t index = 0;
    if (key_of(e.key.value, index) != nullptr ||
        std::find(other_keys.begin(), other_keys.end(), e.key.value) != other_keys.end())
      continue;
    const auto m = did_you_mean(e.key.value, names);
    if (m) suggested.push_back(*m);
    diag_.error(e.key, (section_.name == kTopLevel ? "unknown top-level key '" + e.key.value + "'"
                                                   : "unknown key '" + e.key.value + "' in '" +
                                                         std::string(section_.name) + "'") +
                           (m ? " (did you mean '" + std::string(*m) + "'?)" : std::string()));
  }
  for (std::size_t i = 0; i < section_.keys.size(); ++i) {
    const Key& k = section_.keys[i];
    const Node* v = node_->find(k.name);
    if (v == nullptr) {
      if (k.required && std::find(suggested.begin(), suggested.end(), k.name) == suggested.end())
        diag_.error(*node_, "missing required key '" + std::string(k.name) + "' (" +
                                expectation(k) + ") in '" + std::string(section_.name) + "'");
      continue;
    }
    read(k, *v, values_[i]);
  }
  clean_ = diag_.errors().size() == errors_before;
}

void Fields::read(const Key& k, const Node& v, Value& out) {
  const std::string name(k.name);
  const auto expected = [&](const Node& at, const std::string& suffix = {}) {
    diag_.error(at, "expected " + expectation(k) + " for '" + name + "', got " + got(at) + suffix);
  };
  const auto in_range = [&](double x) {
    return (k.min_open ? x > k.min : x >= k.min) && (k.max_open ? x < k.max : x <= k.max);
  };
  const auto number_of = [&](const Node& at, double& x) {
    if (!at.is_scalar() || at.style != ScalarStyle::plain) {
      expected(at);
      return false;
    }
    const NumberStatus st = parse_double(at.value, x);
    if (st == NumberStatus::not_finite) {
      diag_.error(at, "expected a finite number" +
                          (k.unit.words.empty() ? std::string() : " in " + std::string(k.unit.words)) +
                          " for '" + name + "', got '" + at.value + "'");
      return false;
    }
    if (st != NumberStatus::ok) {
      expected(at);
      return false;
    }
    return true;
  };
  const auto check_range = [&](const Node& at, double x) {
    if (in_range(x)) return true;
    // Appends, not "literal" + string temporaries: GCC 12 false -Wrestrict (PR 105329).
    const std::string r = range_text(k);
    std::string m = "expected '";
    m.append(name).append("'").append(r[0] == '[' || r[0] == '(' ? " in " : " ").append(r);
    if (!k.unit.words.empty()) m.append(" ").append(k.unit.words);
    if (k.type == Type::integer) m.append(" (an integer)");
    m.append(", got ").append(at.value);
    diag_.error(at, std::move(m));
    return false;
  };

  switch (k.type) {
    case Type::number_or_auto:
      if (v.is_scalar() && v.style == ScalarStyle::plain && v.value == "auto") {
        out.is_auto = true;
        out.text = v.value;
        break;
      }
      [[fallthrough]];
    case Type::number: {
      double x = 0.0;
      if (!number_of(v, x) || !check_range(v, x)) return;
      out.number = x;
      break;
    }
    case Type::integer: {
      if (!v.is_scalar() || v.style != ScalarStyle::plain) return expected(v);
      const auto x = parse_integer(v.value);
      if (!x) return expected(v);
      if (!check_range(v, static_cast<double>(*x))) return;
      out.integer = *x;
      out.number = static_cast<double>(*x);
      break;
    }
    case Type::sign: {
      const auto x = v.is_scalar() && v.style == ScalarStyle::plain ? parse_integer(v.value)
                                                                    : std::nullopt;
      if (!x || (*x != 1 && *x != -1)) return expected(v);
      out.integer = *x;
      out.number = static_cast<double>(*x);
      break;
    }
    case Type::string:
      if (!v.is_scalar() || v.is_null() || v.value.empty()) return expected(v);
      out.text = v.value;
      break;
    case Type::choice: {
      if (!v.is_scalar() || v.is_null()) return expected(v);
      const auto it = std::find(k.choices.begin(), k.choices.end(), v.value);
      if (it == k.choices.end())
        return expected(v, did_you_mean_suffix(v.value, k.choices));
      out.choice = static_cast<std::size_t>(it - k.choices.begin());
      out.text = v.value;
      break;
    }
    case Type::vec3: {
      if (!v.is_sequence() || v.items.size() != 3) return expected(v);
      bool ok = true;
      for (int i = 0; i < 3; ++i) {
        double x = 0.0;
        if (number_of(v.items[static_cast<std::size_t>(i)], x) &&
            check_range(v.items[static_cast<std::size_t>(i)], x))
          out.vec[i] = x * k.unit.to_si;
        else
          ok = false;
      }
      if (!ok) return;
      break;
    }
    case Type::mapping:
      if (!v.is_mapping()) return expected(v);
      break;
    case Type::sequence:
      if (!v.is_sequence()) return expected(v);
      break;
  }
  out.valid = true;
  out.node = &v;
}

const Key* Fields::key_of(std::string_view key, std::size_t& index) const {
  for (std::size_t i = 0; i < section_.keys.size(); ++i)
    if (section_.keys[i].name == key) {
      index = i;
      return &section_.keys[i];
    }
  return nullptr;
}

bool Fields::has(std::string_view key) const {
  std::size_t i = 0;
  return key_of(key, i) != nullptr && values_[i].valid;
}

bool Fields::is_auto(std::string_view key) const {
  std::size_t i = 0;
  const Key* k = key_of(key, i);
  if (k == nullptr || k->type != Type::number_or_auto) return false;
  return values_[i].valid ? values_[i].is_auto : k->default_text == "auto";
}

double Fields::raw_number(std::string_view key) const {
  std::size_t i = 0;
  const Key* k = key_of(key, i);
  if (k == nullptr) return 0.0;
  return values_[i].valid ? values_[i].number : k->default_number;
}

double Fields::number(std::string_view key) const {
  std::size_t i = 0;
  const Key* k = key_of(key, i);
  return k == nullptr ? 0.0 : raw_number(key) * k->unit.to_si;
}

long long Fields::integer(std::string_view key) const {
  std::size_t i = 0;
  const Key* k = key_of(key, i);
  if (k == nullptr) return 0;
  return values_[i].valid ? values_[i].integer : static_cast<long long>(k->default_number);
}

std::string Fields::text(std::string_view key) const {
  std::size_t i = 0;
  const Key* k = key_of(key, i);
  if (k == nullptr) return {};
  return values_[i].valid ? values_[i].text : std::string(k->default_text);
}

std::size_t Fields::choice(std::string_view key) const {
  std::size_t i = 0;
  const Key* k = key_of(key, i);
  if (k == nullptr) return 0;
  if (values_[i].valid) return values_[i].choice;
  const auto it = std::find(k->choices.begin(), k->choices.end(), k->default_text);
  return it == k->choices.end() ? 0 : static_cast<std::size_t>(it - k->choices.begin());
}

Eigen::Vector3d Fields::vec3(std::string_view key) const {
  std::size_t i = 0;
  const Key* k = key_of(key, i);
  if (k == nullptr) return Eigen::Vector3d::Zero();
  return values_[i].valid ? values_[i].vec
                          : Eigen::Vector3d(k->default_vec[0], k->default_vec[1],
                                            k->default_vec[2]) * k->unit.to_si;
}

const Node* Fields::node(std::string_view key) const {
  std::size_t i = 0;
  return key_of(key, i) != nullptr && values_[i].valid ? values_[i].node : nullptr;
}

const Node& Fields::where(std::string_view key) const {
  if (const Node* n = node(key)) return *n;
  if (node_ != nullptr) return *node_;
  if (parent_ != nullptr) return *parent_;
  return fallback_;
}

std::string describe_section(const Section& s) {
  std::string out = "## " + std::string(s.name) + "\n" + std::string(s.description) + "\n";
  for (const Key& k : s.keys) {
    out += "  " + std::string(k.name) + ": " + expectation(k);
    if (!k.section.empty()) out += " (see " + std::string(k.section) + ")";
    const std::string r = range_text(k);
    if (!r.empty() && (k.type == Type::number || k.type == Type::integer || k.type == Type::vec3 ||
                       k.type == Type::number_or_auto))
      out += ", range " + r;
    if (k.required) {
      out += ", required";
    } else if (k.type == Type::number_or_auto && !k.default_text.empty()) {
      out += ", default " + std::string(k.default_text);
    } else if (k.type == Type::number || k.type == Type::integer) {
      out += ", default " + fmt(k.default_number);
    } else if (k.type == Type::vec3) {
      out += ", default [" + fmt(k.default_vec[0]) + ", " + fmt(k.default_vec[1]) + ", " +
             fmt(k.default_vec[2]) + "]";
    } else if (!k.default_text.empty()) {
      out += ", default " + std::string(k.default_text);
    } else {
      out += ", optional";
    }
    out += ". " + std::string(k.description) + "\n";
  }
  return out;
}

}  // namespace ff::config
