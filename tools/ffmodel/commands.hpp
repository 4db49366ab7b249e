// The ffmodel commands: each parses its own options (argv[first..]) and returns an exit code
// or throws CliError. One file per command (cmd_*.cpp).
#pragma once

namespace ff::ffmodel {

int cmd_model(int argc, char** argv, int first);
int cmd_dynamics(int argc, char** argv, int first);
int cmd_compare(int argc, char** argv, int first);
int cmd_diagnose(int argc, char** argv, int first);
int cmd_add(int argc, char** argv, int first);
int cmd_identify(int argc, char** argv, int first);
int cmd_report(int argc, char** argv, int first);
int cmd_fit(int argc, char** argv, int first);

}  // namespace ff::ffmodel
