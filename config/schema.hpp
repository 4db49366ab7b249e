// Config as a declarative schema (STYLE.md): one constexpr table per section says, per key,
// its type, unit, whether it is required or its default, its range and a description. The
// same table drives validation (Fields) and the documentation dump (describe_section), so
// they cannot disagree. Reused by every loader (robot files, plant files).
// Not RT: configure time only.
#pragma once

#include "config/config_error.hpp"
#include "config/yaml_dom.hpp"

#include <Eigen/Core>

#include <array>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace ff::config {

enum class Type {
  number,    // finite double, from_chars, written in the key's unit
  number_or_auto,  // a number as above, or the word auto (Key::default_text "auto": the default)
  integer,   // whole number (from_chars into long long)
  sign,      // -1 or +1 (a direction; read with integer())
  string,    // any scalar
  choice,    // one of Key::choices
  vec3,      // list of three numbers in the key's unit
  mapping,   // a nested section (Key::section names it, for the docs)
  sequence,  // a list (Key::section names the item section, for the docs)
};

// A unit as keys carry it in their suffix: the words used in messages and the factor that
// converts a value written in it to SI.
struct Unit {
  std::string_view words;  // "degrees", "metres", ... ("" = no unit)
  double to_si;
};

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr Unit kNoUnit{"", 1.0};
inline constexpr Unit kDeg{"degrees", kPi / 180.0};
inline constexpr Unit kDegPerS{"deg/s", kPi / 180.0};
inline constexpr Unit kRadPerS{"rad/s", 1.0};
inline constexpr Unit kMetre{"metres", 1.0};
inline constexpr Unit kKg{"kg", 1.0};
inline constexpr Unit kKgM2{"kg m^2", 1.0};
inline constexpr Unit kMs{"ms", 1e-3};  // converted to s
inline constexpr Unit kMmPerS{"mm/s", 1e-3};
inline constexpr Unit kCelsius{"degC", 1.0};
inline constexpr Unit kAmpere{"A", 1.0};
inline constexpr Unit kNmPerA{"Nm/A", 1.0};
inline constexpr Unit kMPerS2{"m/s^2", 1.0};
inline constexpr Unit kSPerRad{"s/rad", 1.0};
inline constexpr Unit kNmSPerRad{"Nm s/rad", 1.0};
inline constexpr Unit kNSPerM{"N s/m", 1.0};
inline constexpr Unit kNmPerS{"Nm/s", 1.0};
inline constexpr Unit kHz{"Hz", 1.0};
inline constexpr Unit kTableUnit{"the table's units", 1.0};
inline constexpr Unit kRad{"rad", 1.0};
inline constexpr Unit kNm{"Nm", 1.0};
inline constexpr Unit kOhm{"ohm", 1.0};
inline constexpr Unit kJPerK{"J/K", 1.0};
inline constexpr Unit kKPerW{"K/W", 1.0};

inline constexpr double kUnbounded = std::numeric_limits<double>::infinity();

struct Key {
  std::string_view name;
  Type type = Type::number;
  Unit unit = kNoUnit;
  bool required = false;
  double default_number = 0.0;           // numbers, integers
  std::array<double, 3> default_vec = {0.0, 0.0, 0.0};  // vec3
  std::string_view default_text = {};    // strings, choices
  double min = -kUnbounded, max = kUnbounded;  // in the key's unit (numbers, integers)
  bool min_open = false, max_open = false;     // exclusive bounds
  std::span<const std::string_view> choices = {};
  std::string_view section = {};  // mapping/sequence: the section that describes the content
  std::string_view description = {};
};

inline constexpr std::string_view kTopLevel = "top level";  // Section::name of a file's top

struct Section {
  std::string_view name;  // as used in messages and docs: "dh", "limits", ...
  std::span<const Key> keys;
  std::string_view description;
};

// Collects errors of one file.
class Diagnostics {
 public:
  explicit Diagnostics(std::string file) : file_(std::move(file)) {}
  void error(int line, int col, std::string message);
  void error(const Node& at, std::string message) { error(at.line, at.col, std::move(message)); }
  const std::string& file() const noexcept { return file_; }
  std::vector<ConfigError>& errors() noexcept { return errors_; }
  bool ok() const noexcept { return errors_.empty(); }

 private:
  std::string file_;
  std::vector<ConfigError> errors_;
};

// Locale-independent number parsing: std::from_chars over the whole text, finite only
// ("nan", ".inf", "1e999" rejected). A leading '+' is accepted.
std::optional<double> parse_number(std::string_view text) noexcept;
std::optional<long long> parse_integer(std::string_view text) noexcept;

// Levenshtein distance, and the closest candidate if it is close enough to be a typo.
std::size_t edit_distance(std::string_view a, std::string_view b);
std::optional<std::string_view> did_you_mean(std::string_view typed,
                                             std::span<const std::string_view> candidates);
std::string did_you_mean_suffix(std::string_view typed,
                                std::span<const std::string_view> candidates);  // " (did you mean 'x'?)" or ""

// "a number in degrees", "an integer", "one of drive|external|none", ...
std::string expectation(const Key& key);
// "[-720, 720]", "(0, 1]", "> 0", ... ("" when unbounded)
std::string range_text(const Key& key);

// The validated content of one mapping against one Section. Construction checks that node
// is a mapping, rejects unknown keys (did-you-mean), reports missing required keys and
// every type or range violation. Accessors then return values in SI (the key's unit
// converted), the default when the key is absent, or a harmless default after an error
// (the error is already recorded, so the load fails).
class Fields {
 public:
  // other_keys: keys another reader handles (e.g. a plant file's truth: next to the robot
  // keys); they are neither rejected nor read here, but offered as did-you-mean candidates.
  Fields(const Node* node, const Section& section, Diagnostics& diag, const Node* parent = nullptr,
         std::span<const std::string_view> other_keys = {});

  bool has(std::string_view key) const;          // present in the file and valid
  // number_or_auto keys: auto written, or absent with default_text "auto".
  bool is_auto(std::string_view key) const;
  double number(std::string_view key) const;     // SI
  double raw_number(std::string_view key) const; // in the key's own unit
  long long integer(std::string_view key) const;
  std::string text(std::string_view key) const;  // string or choice
  std::size_t choice(std::string_view key) const;  // index into Key::choices
  Eigen::Vector3d vec3(std::string_view key) const;  // SI
  const Node* node(std::string_view key) const;  // the value node (nullptr if absent)
  // Position for semantic errors about key: its value, else the mapping, else the parent.
  const Node& where(std::string_view key) const;
  const Node* mapping() const noexcept { return node_; }
  // No error was found in this mapping (its own keys; nested sections are separate).
  bool clean() const noexcept { return clean_; }

 private:
  struct Value {
    bool valid = false;
    bool is_auto = false;
    double number = 0.0;
    long long integer = 0;
    std::string text;
    std::size_t choice = 0;
    Eigen::Vector3d vec = Eigen::Vector3d::Zero();
    const Node* node = nullptr;
  };
  const Key* key_of(std::string_view key, std::size_t& index) const;
  void read(const Key& key, const Node& value, Value& out);

  const Node* node_;
  const Node* parent_;
  const Section& section_;
  Diagnostics& diag_;
  std::vector<Value> values_;
  bool clean_ = true;
  Node fallback_;  // position 0:0 when there is no node at all
};

// Markdown-like documentation of a section's keys, from the same table.
std::string describe_section(const Section& section);

}  // namespace ff::config
