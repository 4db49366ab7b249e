#include "tools/ffmodel/lab/differentiate.hpp"

#include <algorithm>
#include <stdexcept>

#include "log/log_v1.hpp"
#include "log/populate.hpp"
#include "tools/ffmodel/lab/parallel.hpp"

namespace ff::lab {

std::vector<double> central_difference(std::span<const double> t_s, std::span<const double> x,
                                       int half_window) {
  if (t_s.size() != x.size()) {
    throw std::invalid_argument("central_difference: t_s and x differ in size");
  }
  if (half_window < 1) throw std::invalid_argument("central_difference: half_window must be >= 1");
  const std::size_t len = x.size();
  std::vector<double> d = ff::log::populated_vector<double>(len);
  if (len < 2) return d;
  const auto big_n = static_cast<std::size_t>(half_window);
  const std::size_t last = len - 1;
  for (std::size_t i = 0; i < len; ++i) {
    std::size_t lo = 0;
    std::size_t hi = 0;
    const std::size_t n = std::min({big_n, i, last - i});
    if (n > 0) {
      lo = i - n;
      hi = i + n;
    } else if (i == 0) {
      lo = 0;
      hi = std::min(big_n, last);
    } else {
      lo = last - std::min(big_n, last);
      hi = last;
    }
    // Widen while the window spans no time (sample-and-hold time stamps).
    while (!(t_s[hi] > t_s[lo]) && (lo > 0 || hi < last)) {
      if (lo > 0) --lo;
      if (hi < last) ++hi;
    }
    const double dt = t_s[hi] - t_s[lo];
    d[i] = dt > 0.0 ? (x[hi] - x[lo]) / dt : 0.0;
  }
  return d;
}

bool ensure_ddq(Log& log, int half_window) {
  if (log.has_ddq()) return false;
  log.ddq_rad_s2.resize(log.dq_rad_s.size());
  parallel_for(log.dq_rad_s.size(), [&](std::size_t j) {
    log.ddq_rad_s2[j] = central_difference(log.t_s, log.dq_rad_s[j], half_window);
  });
  return true;
}

}  // namespace ff::lab
