// Writing a new config (refusing to overwrite the input unless --in-place) and recording a
// revision in the history directory. Not RT.
#pragma once

#include "tools/ffmodel/cli.hpp"

#include <string>
#include <vector>

namespace ff::ffmodel {

// Refuses (CliError 3) when out names the same file as config and in_place is false.
// Checks that text loads as a robot file, then writes it (temp file + rename).
void write_config(const std::string& config, const std::string& out, bool in_place, const std::string& text);

// history: the directory (created if needed); default "<dir of out>/ffmodel-history".
std::string history_dir(const Args& a, const std::string& out);
// Writes DIR/rev-NNNN.json: {"revision", "command", "time_utc", "config_in", "config_out", "log",
// "effort_unit", "rmse": [per joint, rest excluded], "rmse_before": [...]} and returns its path.
// fit adds "fit": its revision table (lab/fit.hpp fit_revisions_json), which report shows.
std::string record_revision(const std::string& dir, const std::string& command, const std::string& config_in,
                            const std::string& config_out, const std::string& log, const std::string& effort_unit,
                            const std::vector<double>& rmse_before, const std::vector<double>& rmse_after,
                            const Json* fit_revisions = nullptr);
// Every revision in DIR, in order.
std::vector<Json> read_history(const std::string& dir);

std::string command_line(int argc, char** argv);

}  // namespace ff::ffmodel
