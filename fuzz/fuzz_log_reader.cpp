// libFuzzer target: the log format v1 reader (log/log_v1.hpp) from arbitrary bytes. The
// first byte picks the reader options (skip_bad_rows, expected_joints, optional groups).
// Contract checked: parse_log_v1 returns a consistent Log or throws LogError, nothing else;
// every column holds one value per row.
#include "log/log_v1.hpp"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string_view>

namespace {

void check_group(const std::vector<std::vector<double>>& g, const ff::log::Log& lg, bool finite) {
  if (!g.empty() && g.size() != static_cast<std::size_t>(lg.joints)) std::abort();
  for (const auto& c : g) {
    if (c.size() != lg.rows) std::abort();
    if (finite)
      for (const double x : c)
        if (!std::isfinite(x)) std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::uint8_t o = data[0];
  ff::log::ReadOptions opt;
  opt.skip_bad_rows = (o & 1U) != 0;
  opt.expected_joints = (o >> 1) & 3U;
  opt.load_ddq = opt.load_temp = (o & 8U) == 0;
  opt.load_tau_cmd = opt.load_tau_ext = (o & 16U) == 0;
  opt.load_mode = opt.load_seq = (o & 32U) == 0;
  opt.max_skip_reasons = 2;
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  try {
    const ff::log::Log lg = ff::log::parse_log_v1(text, "fuzz.csv", opt);
    if (lg.joints < 1 || lg.rows == 0 || lg.t_s.size() != lg.rows) std::abort();
    if (opt.expected_joints != 0 && lg.joints != opt.expected_joints) std::abort();
    for (std::size_t i = 1; i < lg.rows; ++i)
      if (!(lg.t_s[i] >= lg.t_s[i - 1])) std::abort();  // decreasing time stamps are an error
    for (const auto* g : {&lg.q_rad, &lg.dq_rad_s, &lg.effort, &lg.ddq_rad_s2, &lg.temp_C, &lg.tau_cmd_Nm,
                          &lg.tau_ext_Nm})
      check_group(*g, lg, true);
    if (lg.q_rad.empty() || lg.dq_rad_s.empty() || lg.effort.empty()) std::abort();
    if (lg.has_mode() && lg.mode.size() != lg.rows) std::abort();
    for (const std::uint16_t m : lg.mode)
      if (m >= lg.mode_names.size()) std::abort();
    if (lg.has_seq() && lg.seq.size() != lg.rows) std::abort();
    if (lg.skip_reasons.size() > opt.max_skip_reasons) std::abort();
  } catch (const ff::log::LogError& e) {
    if (e.message().empty()) std::abort();
  }
  return 0;
}
