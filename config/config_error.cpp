#include "config/config_error.hpp"

namespace ff::config {

std::string format_error(const ConfigError& e) {
  if (e.line <= 0) return e.file + ": " + e.message;  // no position (unreadable file)
  return e.file + ":" + std::to_string(e.line) + ":" + std::to_string(e.col) + ": " + e.message;
}

std::string format_errors(const std::vector<ConfigError>& errors) {
  std::string out;
  for (const ConfigError& e : errors) out += format_error(e) + "\n";
  return out;
}

}  // namespace ff::config
