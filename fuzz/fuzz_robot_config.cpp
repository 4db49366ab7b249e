// libFuzzer target: robot files (config/robot_loader.hpp) from arbitrary bytes.
// Contract checked: load_robot_text never throws or crashes; it returns a robot XOR errors,
// every error has a message; a robot that loads (what --check accepts) builds a model.
#include "config/robot_loader.hpp"
#include "model/robot_model.hpp"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const ff::config::LoadResult r = ff::config::load_robot_text(text, "fuzz.yaml");
  if (r.robot.has_value() == !r.errors.empty()) std::abort();
  for (const auto& e : r.errors)
    if (e.message.empty() || e.line < 0 || e.col < 0) std::abort();
  if (r.robot) {
    std::string error;
    if (!ff::model::Model::build(*r.robot, &error)) {
      std::fprintf(stderr, "loaded but does not build a model: %s\n", error.c_str());
      std::abort();
    }
  }
  return 0;
}
