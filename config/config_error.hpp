// Errors of every config loader: where (file, 1-based line and column) and what was expected.
#pragma once

#include <string>
#include <vector>

namespace ff::config {

struct ConfigError {
  std::string file;
  int line = 0, col = 0;  // 1-based; 0 when the error has no position (e.g. unreadable file)
  std::string message;
};

// "FILE:LINE:COL: message" (compiler style, so editors can jump to it); "FILE: message"
// when the error has no position.
std::string format_error(const ConfigError& e);
std::string format_errors(const std::vector<ConfigError>& errors);  // one per line

}  // namespace ff::config
