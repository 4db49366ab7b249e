// Shared pieces of the ffmodel commands: argument parsing, exit codes, loading a robot file
// into a model, JSON output helpers. Not RT.
//
// Exit codes (docs/design.md "Contracts"): 0 success, 1 runtime failure, 2 invalid input (config,
// arguments, log: config and log errors print as FILE:LINE:COL: message), 3 refused (e.g.
// add --out equal to --config without --in-place).
#pragma once

#include "config/robot_loader.hpp"
#include "model/robot_model.hpp"

#include <nlohmann/json.hpp>

#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace ff::ffmodel {

inline constexpr int kExitOk = 0, kExitRuntime = 1, kExitInvalid = 2, kExitRefused = 3;

using Json = nlohmann::ordered_json;

// Thrown by the commands; main() prints "ffmodel CMD: message" (or the message alone when it
// already starts with FILE:LINE:COL) and exits with code.
class CliError : public std::runtime_error {
 public:
  CliError(int code, const std::string& message) : std::runtime_error(message), code_(code) {}
  int code() const noexcept { return code_; }

 private:
  int code_;
};

// A command's options: "--name value" pairs and "--flag" switches, checked against the
// command's lists (unknown ones, a missing value, a repeated option are errors, exit 2).
struct Args {
  std::map<std::string, std::string> values;
  std::map<std::string, bool> flags;
  bool help = false;

  bool has(const std::string& name) const { return values.count(name) != 0; }
  bool flag(const std::string& name) const { return flags.count(name) != 0; }
  const std::string& get(const std::string& name) const;  // throws CliError(2) if absent
  std::string get_or(const std::string& name, const std::string& fallback) const;
  int get_int(const std::string& name, int fallback, int min_value, int max_value) const;
};
Args parse_args(int argc, char** argv, int first, const std::vector<std::string_view>& value_options,
                const std::vector<std::string_view>& flag_options);

// Comma-separated numbers ("0.1,-2,3e-1"); throws CliError(2) naming the option.
std::vector<double> parse_number_list(const std::string& option, const std::string& text);

// Loads and builds a robot model; config errors -> CliError(2) with FILE:LINE:COL lines.
struct LoadedRobot {
  model::RobotDescription description;
  model::Model model;
  std::string text;  // the file as written (for splicing)
};
LoadedRobot load_robot(const std::string& path);

// JSON numbers: non-finite values become null (JSON has no inf/nan).
Json num(double v);
Json vec_json(const model::VecJ& v);
Json vec_json(const std::vector<double>& v);
Json matrix_json(const Eigen::Matrix3d& m);
Json vector3_json(const Eigen::Vector3d& v);

// printf-style formatting into a std::string.
std::string fmt(const char* format, ...) __attribute__((format(printf, 1, 2)));

// Prints JSON (indent 2) to stdout.
void print_json(const Json& j);

// stderr is a terminal (progress lines go there only then).
bool stderr_is_tty();

}  // namespace ff::ffmodel
