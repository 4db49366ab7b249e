#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/commands.hpp"

namespace ff::ffmodel {
int cmd_add(int, char**, int) { throw CliError(kExitRuntime, "not implemented yet"); }
}  // namespace ff::ffmodel
