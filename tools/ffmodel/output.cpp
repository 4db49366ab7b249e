#include "tools/ffmodel/output.hpp"

#include <chrono>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace ff::ffmodel {

namespace fs = std::filesystem;

void write_config(const std::string& config, const std::string& out, bool in_place, const std::string& text) {
  std::error_code ec;
  const bool same = fs::exists(out, ec) && fs::equivalent(config, out, ec);
  if ((same || fs::weakly_canonical(config, ec) == fs::weakly_canonical(out, ec)) && !in_place)
    throw CliError(kExitRefused, "refusing to overwrite the input config " + config +
                                     " (--out names the same file; pass --in-place to allow it)");
  const config::LoadResult check = config::load_robot_text(text, out);
  if (!check.robot)
    throw CliError(kExitRuntime, "internal error: the written config does not load:\n" + config::format_errors(check.errors));
  const std::string tmp = out + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) throw CliError(kExitRuntime, out + ": cannot write");
    f << text;
    if (!f) throw CliError(kExitRuntime, out + ": write failed");
  }
  fs::rename(tmp, out, ec);
  if (ec) throw CliError(kExitRuntime, out + ": " + ec.message());
}

std::string history_dir(const Args& a, const std::string& out) {
  if (a.has("history")) return a.get("history");
  fs::path p = fs::path(out).parent_path();
  return (p.empty() ? fs::path(".") : p).append("ffmodel-history").string();
}

std::string record_revision(const std::string& dir, const std::string& command, const std::string& config_in,
                            const std::string& config_out, const std::string& log, const std::string& effort_unit,
                            const std::vector<double>& rmse_before, const std::vector<double>& rmse_after,
                            const Json* fit_revisions) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw CliError(kExitRuntime, dir + ": " + ec.message());
  int rev = 1;
  while (fs::exists(fs::path(dir) / fmt("rev-%04d.json", rev))) ++rev;
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  char when[32];
  std::strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  Json j;
  j["revision"] = rev;
  j["command"] = command;
  j["time_utc"] = when;
  j["config_in"] = config_in;
  j["config_out"] = config_out;
  j["log"] = log;
  j["effort_unit"] = effort_unit;
  j["rmse_before"] = vec_json(rmse_before);
  j["rmse"] = vec_json(rmse_after);
  if (fit_revisions) j["fit"] = *fit_revisions;
  const std::string path = (fs::path(dir) / fmt("rev-%04d.json", rev)).string();
  std::ofstream f(path);
  f << j.dump(2) << "\n";
  if (!f) throw CliError(kExitRuntime, path + ": cannot write");
  return path;
}

std::vector<Json> read_history(const std::string& dir) {
  std::vector<Json> out;
  for (int rev = 1;; ++rev) {
    const fs::path p = fs::path(dir) / fmt("rev-%04d.json", rev);
    if (!fs::exists(p)) break;
    std::ifstream f(p);
    try {
      out.push_back(Json::parse(f));
    } catch (const std::exception& e) {
      throw CliError(kExitInvalid, p.string() + ": " + e.what());
    }
  }
  return out;
}

std::string command_line(int argc, char** argv) {
  std::string s = "ffmodel";
  for (int i = 1; i < argc; ++i) s += std::string(" ") + argv[i];
  return s;
}

}  // namespace ff::ffmodel
