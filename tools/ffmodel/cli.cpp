#include "tools/ffmodel/cli.hpp"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <iostream>

namespace ff::ffmodel {

const std::string& Args::get(const std::string& name) const {
  const auto it = values.find(name);
  if (it == values.end()) throw CliError(kExitInvalid, "--" + name + " is required");
  return it->second;
}

std::string Args::get_or(const std::string& name, const std::string& fallback) const {
  const auto it = values.find(name);
  return it == values.end() ? fallback : it->second;
}

int Args::get_int(const std::string& name, int fallback, int min_value, int max_value) const {
  const auto it = values.find(name);
  if (it == values.end()) return fallback;
  int v = 0;
  const char* b = it->second.data();
  const char* e = b + it->second.size();
  const auto r = std::from_chars(b, e, v);
  if (r.ec != std::errc() || r.ptr != e || v < min_value || v > max_value)
    throw CliError(kExitInvalid, "--" + name + " expects an integer in [" + std::to_string(min_value) +
                                     ", " + std::to_string(max_value) + "], got '" + it->second + "'");
  return v;
}

Args parse_args(int argc, char** argv, int first, const std::vector<std::string_view>& value_options,
                const std::vector<std::string_view>& flag_options) {
  Args a;
  for (int i = first; i < argc; ++i) {
    const std::string_view arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      a.help = true;
      continue;
    }
    if (arg.substr(0, 2) != "--") throw CliError(kExitInvalid, "unexpected argument '" + std::string(arg) + "'");
    const std::string name(arg.substr(2));
    if (std::find(value_options.begin(), value_options.end(), name) != value_options.end()) {
      if (i + 1 >= argc) throw CliError(kExitInvalid, "--" + name + " needs a value");
      if (a.values.count(name)) throw CliError(kExitInvalid, "--" + name + " given twice");
      a.values[name] = argv[++i];
    } else if (std::find(flag_options.begin(), flag_options.end(), name) != flag_options.end()) {
      a.flags[name] = true;
    } else {
      throw CliError(kExitInvalid, "unknown argument '" + std::string(arg) + "'");
    }
  }
  return a;
}

std::vector<double> parse_number_list(const std::string& option, const std::string& text) {
  std::vector<double> out;
  std::size_t pos = 0;
  int index = 1;
  while (true) {
    const std::size_t comma = text.find(',', pos);
    std::string field = text.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    const auto b = field.find_first_not_of(" \t");
    const auto e = field.find_last_not_of(" \t");
    field = b == std::string::npos ? std::string() : field.substr(b, e - b + 1);
    double v = 0.0;
    const char* fb = field.data();
    const char* fe = fb + field.size();
    if (!field.empty() && *fb == '+') ++fb;
    const auto r = std::from_chars(fb, fe, v);
    if (field.empty() || r.ec != std::errc() || r.ptr != fe || !std::isfinite(v))
      throw CliError(kExitInvalid, "--" + option + ": value " + std::to_string(index) + " ('" + field +
                                       "') is not a finite number");
    out.push_back(v);
    if (comma == std::string::npos) break;
    pos = comma + 1;
    ++index;
  }
  return out;
}

LoadedRobot load_robot(const std::string& path) {
  std::string text, error;
  if (!config::read_config_file(path, text, error)) throw CliError(kExitInvalid, path + ": " + error);
  const config::LoadResult r = config::load_robot_text(text, path);
  if (!r.robot) {
    std::string msg = config::format_errors(r.errors);
    while (!msg.empty() && msg.back() == '\n') msg.pop_back();
    throw CliError(kExitInvalid, msg);
  }
  std::string build_error;
  auto m = model::Model::build(*r.robot, &build_error);
  if (!m) throw CliError(kExitInvalid, path + ": " + build_error);
  return LoadedRobot{*r.robot, std::move(*m), std::move(text)};
}

Json num(double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); }

Json vec_json(const model::VecJ& v) {
  Json a = Json::array();
  for (int i = 0; i < v.size(); ++i) a.push_back(num(v[i]));
  return a;
}
Json vec_json(const std::vector<double>& v) {
  Json a = Json::array();
  for (double x : v) a.push_back(num(x));
  return a;
}
Json matrix_json(const Eigen::Matrix3d& m) {
  Json a = Json::array();
  for (int r = 0; r < 3; ++r) a.push_back(Json::array({num(m(r, 0)), num(m(r, 1)), num(m(r, 2))}));
  return a;
}
Json vector3_json(const Eigen::Vector3d& v) { return Json::array({num(v[0]), num(v[1]), num(v[2])}); }

std::string fmt(const char* format, ...) {
  va_list ap;
  va_start(ap, format);
  char buf[512];
  const int n = std::vsnprintf(buf, sizeof buf, format, ap);
  va_end(ap);
  if (n < 0) return {};
  if (static_cast<std::size_t>(n) < sizeof buf) return std::string(buf, static_cast<std::size_t>(n));
  std::string s(static_cast<std::size_t>(n) + 1, '\0');
  va_start(ap, format);
  std::vsnprintf(s.data(), s.size(), format, ap);
  va_end(ap);
  s.resize(static_cast<std::size_t>(n));
  return s;
}

void print_json(const Json& j) { std::cout << j.dump(2) << "\n"; }

bool stderr_is_tty() { return ::isatty(2) == 1; }

}  // namespace ff::ffmodel
