// ffmodel: the model lab (docs/design.md). ffmodel COMMAND [options]; ffmodel COMMAND --help.
#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"
#include "forcefree/version.hpp"

#include <cstring>
#include <exception>
#include <iostream>
#include <string_view>

namespace {

struct Command {
  const char* name;
  int (*run)(int, char**, int);
  const char* summary;
};

constexpr Command kCommands[] = {
    {"model", ff::ffmodel::cmd_model, "print the loaded model in canonical SI form"},
    {"dynamics", ff::ffmodel::cmd_dynamics, "gravity, inverse dynamics, friction, teaching command at one state"},
    {"compare", ff::ffmodel::cmd_compare, "error of the model on a log (rmse, noise, whiteness, bins, worst)"},
    {"diagnose", ff::ffmodel::cmd_diagnose, "rank the effects the model lacks by held-out explained variance"},
    {"add", ff::ffmodel::cmd_add, "add one effect, fit it with the joint's friction, write a new config"},
    {"fit", ff::ffmodel::cmd_fit, "the loop: diagnose, add, validate, until the noise floor; writes a new config"},
    {"identify", ff::ffmodel::cmd_identify, "paper 000 II.D friction identification per temperature bin"},
    {"report", ff::ffmodel::cmd_report, "self-contained HTML report (inline SVG)"},
};

void usage(std::ostream& out) {
  out << "usage: ffmodel COMMAND [options]   (ffmodel COMMAND --help for each)\n"
      << "       ffmodel --help | --version\n";
  for (const auto& c : kCommands) out << "  " << c.name << std::string(10 - std::strlen(c.name), ' ') << c.summary << "\n";
  out << "exit codes: 0 ok, 1 runtime failure, 2 invalid input (FILE:LINE:COL: message), 3 refused\n";
}

bool starts_with_position(const std::string& m) {
  // "FILE:LINE:COL: " or "FILE: " (a path: no blank, a '.' or '/') is printed as is.
  const auto sep = m.find(": ");
  if (sep == std::string::npos || sep == 0) return false;
  const std::string head = m.substr(0, sep);
  return head.find(' ') == std::string::npos && head.find_first_of("./") != std::string::npos;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    usage(std::cerr);
    return ff::ffmodel::kExitInvalid;
  }
  const std::string_view cmd = argv[1];
  if (cmd == "--help" || cmd == "-h" || cmd == "help") {
    usage(std::cout);
    return ff::ffmodel::kExitOk;
  }
  if (cmd == "--version") {
    std::cout << "ffmodel " << ff::kVersionText << "\n";
    return ff::ffmodel::kExitOk;
  }
  for (const auto& c : kCommands) {
    if (cmd != c.name) continue;
    try {
      return c.run(argc, argv, 2);
    } catch (const ff::ffmodel::CliError& e) {
      const std::string m = e.what();
      if (starts_with_position(m)) std::cerr << m << "\n";
      else std::cerr << "ffmodel " << cmd << ": " << m << "\n";
      return e.code();
    } catch (const std::exception& e) {
      std::cerr << "ffmodel " << cmd << ": " << e.what() << "\n";
      return ff::ffmodel::kExitRuntime;
    }
  }
  std::cerr << "ffmodel: unknown command '" << cmd << "'\n";
  usage(std::cerr);
  return ff::ffmodel::kExitInvalid;
}
