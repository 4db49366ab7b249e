// forcefreed: for now only configuration checking (DESIGN.md "Contracts"):
//   forcefreed --config FILE --check   0 valid (one-line summary), 2 invalid (FILE:LINE:COL: ...)
//   forcefreed --help | --help-config  usage | the robot-file schema
// Without --check it exits 1: the control cycle is not built yet.
#include "config/robot_loader.hpp"

#include <cstdio>
#include <iostream>
#include <string>
#include <string_view>

namespace {

constexpr int kExitOk = 0, kExitRuntime = 1, kExitInvalid = 2;

void usage(std::FILE* to) {
  std::fputs(
      "usage: forcefreed --config FILE [--check] [--bus BUS] [--socket PATH] [--no-rt]\n"
      "       forcefreed --help | --help-config\n"
      "  --config FILE   robot file (config/robots/*.yaml)\n"
      "  --check         validate FILE and exit: 0 valid, 2 invalid (FILE:LINE:COL: message)\n"
      "  --bus BUS       socketcan:IFACE[,IFACE...] or sim:NAME (not used yet)\n"
      "  --socket PATH   teach-pendant socket (not used yet)\n"
      "  --no-rt         development: run without real-time scheduling (not used yet)\n"
      "  --help-config   print the robot-file schema\n",
      to);
}

}  // namespace

int main(int argc, char** argv) {
  std::string config;
  bool check = false;
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    const bool has_value = i + 1 < argc;
    if (arg == "--help" || arg == "-h") {
      usage(stdout);
      return kExitOk;
    } else if (arg == "--help-config") {
      std::cout << ff::config::robot_schema_doc();
      return kExitOk;
    } else if (arg == "--check") {
      check = true;
    } else if (arg == "--no-rt") {
    } else if ((arg == "--config" || arg == "--bus" || arg == "--socket") && has_value) {
      if (arg == "--config") config = argv[i + 1];
      ++i;
    } else {
      std::cerr << "forcefreed: "
                << (arg == "--config" || arg == "--bus" || arg == "--socket"
                        ? std::string(arg) + " needs a value"
                        : "unknown argument '" + std::string(arg) + "'")
                << "\n";
      usage(stderr);
      return kExitInvalid;
    }
  }
  if (config.empty()) {
    std::cerr << "forcefreed: --config FILE is required\n";
    usage(stderr);
    return kExitInvalid;
  }
  const ff::config::LoadResult r = ff::config::load_robot_file(config);
  if (!r.robot) {
    std::cerr << ff::config::format_errors(r.errors);
    return kExitInvalid;
  }
  if (check) {
    double mass_kg = 0.0;
    for (const auto& j : r.robot->joints) mass_kg += j.mass_kg;
    char mass[32];
    std::snprintf(mass, sizeof mass, "%.1f", mass_kg);
    std::cout << r.robot->name << ": " << r.robot->joints.size() << " joints, total mass " << mass
              << " kg";
    if (r.robot->payload.mass_kg > 0.0) std::cout << " + payload " << r.robot->payload.mass_kg << " kg";
    std::cout << ", OK\n";
    return kExitOk;
  }
  std::cerr << "forcefreed: " << r.robot->name
            << ": configuration valid, but the control cycle is not built yet\n";
  return kExitRuntime;
}
