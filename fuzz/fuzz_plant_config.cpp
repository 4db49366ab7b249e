// libFuzzer target: plant files (config/plant_loader.hpp) from arbitrary bytes. The text is
// named as if it lay in tests/fixtures/plants/, so a robot_file of the seeds resolves.
// Contract checked: no throw or crash; a plant XOR errors; a plant that loads builds both
// models (what ffsim --plant does next).
#include "config/plant_loader.hpp"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string name = std::string(FF_SOURCE_DIR) + "/tests/fixtures/plants/fuzz.yaml";
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const ff::config::PlantLoadResult r = ff::config::load_plant_text(text, name);
  if (r.plant.has_value() == !r.errors.empty()) std::abort();
  for (const auto& e : r.errors)
    if (e.message.empty()) std::abort();
  if (r.plant) {
    std::optional<ff::model::Model> model, truth;
    std::string error;
    if (!ff::config::build_plant(*r.plant, model, truth, &error)) {
      std::fprintf(stderr, "loaded but does not build: %s\n", error.c_str());
      std::abort();
    }
  }
  return 0;
}
