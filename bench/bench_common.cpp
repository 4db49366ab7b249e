#include "bench_common.hpp"

#include "config/robot_loader.hpp"

#include <cstdio>
#include <cstdlib>

namespace ff::bench {

model::Model paper_robot() {
  const std::string path = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";
  const config::LoadResult r = config::load_robot_file(path);
  std::string err;
  std::optional<model::Model> m;
  if (r.robot) m = model::Model::build(*r.robot, &err);
  if (!m) {
    std::fprintf(stderr, "cannot load %s: %s%s\n", path.c_str(), config::format_errors(r.errors).c_str(), err.c_str());
    std::exit(1);
  }
  return *m;
}

}  // namespace ff::bench
