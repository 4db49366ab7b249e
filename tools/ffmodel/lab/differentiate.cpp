#include "tools/ffmodel/lab/differentiate.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <stdexcept>

#include "log/log_v1.hpp"
#include "log/populate.hpp"
#include "tools/ffmodel/lab/parallel.hpp"
#include "tools/ffmodel/lab/stats.hpp"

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

namespace {

struct Biquad {
  double b0, b1, b2, a1, a2;
};

// 2nd-order Butterworth low-pass, bilinear transform with pre-warping (Q = 1/sqrt(2)).
Biquad butterworth2(double cutoff_Hz, double fs_Hz) {
  const double k = std::tan(std::numbers::pi * cutoff_Hz / fs_Hz);
  const double q = std::numbers::sqrt2 / 2.0;
  const double norm = 1.0 / (1.0 + k / q + k * k);
  const double b0 = k * k * norm;
  return {b0, 2.0 * b0, b0, 2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm};
}

// In place, direct form II transposed, starting in the steady state of y[0] = x[0].
void run(const Biquad& c, std::vector<double>& x, bool backwards) {
  if (x.empty()) return;
  const std::size_t n = x.size();
  const double x0 = backwards ? x[n - 1] : x[0];
  double z2 = (c.b2 - c.a2) * x0;
  double z1 = (c.b1 - c.a1) * x0 + z2;
  for (std::size_t k = 0; k < n; ++k) {
    double& v = x[backwards ? n - 1 - k : k];
    const double in = v;
    const double out = c.b0 * in + z1;
    z1 = c.b1 * in - c.a1 * out + z2;
    z2 = c.b2 * in - c.a2 * out;
    v = out;
  }
}

double mean_rate_Hz(std::span<const double> t_s) {
  if (t_s.size() < 2) return 0.0;
  const double span = t_s.back() - t_s.front();
  return span > 0.0 ? static_cast<double>(t_s.size() - 1) / span : 0.0;
}

}  // namespace

std::vector<double> zero_phase_lowpass(std::span<const double> t_s, std::span<const double> x, double cutoff_Hz) {
  if (t_s.size() != x.size()) throw std::invalid_argument("zero_phase_lowpass: t_s and x differ in size");
  if (!(cutoff_Hz > 0.0)) throw std::invalid_argument("zero_phase_lowpass: cutoff_Hz must be > 0");
  std::vector<double> y(x.begin(), x.end());
  const double fs = mean_rate_Hz(t_s);
  const std::size_t len = x.size();
  if (len < 3 || !(fs > 0.0) || cutoff_Hz >= 0.45 * fs) return y;
  const auto pad = static_cast<std::size_t>(std::min(static_cast<double>(len - 1), std::ceil(3.0 * fs / cutoff_Hz)));
  std::vector<double> e;
  e.reserve(len + 2 * pad);
  for (std::size_t k = pad; k >= 1; --k) e.push_back(2.0 * x[0] - x[k]);
  e.insert(e.end(), x.begin(), x.end());
  for (std::size_t k = 1; k <= pad; ++k) e.push_back(2.0 * x[len - 1] - x[len - 1 - k]);
  const Biquad c = butterworth2(cutoff_Hz, fs);
  run(c, e, false);
  run(c, e, true);
  std::copy(e.begin() + static_cast<std::ptrdiff_t>(pad), e.begin() + static_cast<std::ptrdiff_t>(pad + len), y.begin());
  return y;
}

double signal_bandwidth_Hz(std::span<const double> t_s, std::span<const double> x) {
  if (t_s.size() != x.size()) throw std::invalid_argument("signal_bandwidth_Hz: t_s and x differ in size");
  const double fs = mean_rate_Hz(t_s);
  if (x.size() < 3 || !(fs > 0.0)) return 0.0;
  double mean = 0.0;
  for (double v : x) mean += v;
  mean /= static_cast<double>(x.size());
  double var = 0.0;
  for (double v : x) var += (v - mean) * (v - mean);
  var /= static_cast<double>(x.size());
  // The white noise's power (stats.hpp estimate_noise): what a low-pass removes of it is
  // allowed on top of the signal's 0.1 %.
  const double noise = estimate_noise(x).sigma;
  const double signal = var - noise * noise;
  if (!(signal > noise * noise)) return 0.0;  // mostly noise: no band to speak of
  const double allowed = kBandResidual * signal + noise * noise;
  auto inside = [&](double f) {
    const std::vector<double> y = zero_phase_lowpass(t_s, x, f);
    double r = 0.0;
    for (std::size_t i = 0; i < x.size(); ++i) r += (x[i] - y[i]) * (x[i] - y[i]);
    return r / static_cast<double>(x.size()) <= allowed;
  };
  double lo = kBandMinHz, hi = fs / 10.0;
  if (!(hi > lo) || !inside(hi)) return 0.0;
  if (inside(lo)) return lo;
  while (hi / lo > 1.01) {
    const double mid = std::sqrt(lo * hi);
    (inside(mid) ? hi : lo) = mid;
  }
  return hi;
}

double ddq_cutoff_Hz(std::span<const double> t_s, std::span<const double> dq, const DdqFilter& f) {
  switch (f.mode) {
    case DdqFilter::Mode::off: return 0.0;
    case DdqFilter::Mode::fixed: return f.cutoff_Hz;
    case DdqFilter::Mode::automatic: break;
  }
  return kCutoffPerBand * signal_bandwidth_Hz(t_s, dq);
}

std::string ddq_description(const Log& log) {
  const auto it = log.meta.find(kDdqMetaKey);
  return it == log.meta.end() ? "the log's ddq column" : it->second;
}

bool ddq_derived_unfiltered(const Log& log, int joint) {
  const auto it = log.meta.find(kDdqCutoffMetaKey);
  if (it == log.meta.end()) return false;
  std::size_t pos = 0;
  for (int j = 0; j < joint && pos != std::string::npos; ++j) {
    pos = it->second.find(',', pos);
    if (pos != std::string::npos) ++pos;
  }
  return pos != std::string::npos && !(std::strtod(it->second.c_str() + pos, nullptr) > 0.0);
}

bool ensure_ddq(Log& log, const DdqFilter& f) {
  if (log.has_ddq()) return false;
  const std::size_t n = log.dq_rad_s.size();
  log.ddq_rad_s2.resize(n);
  std::vector<double> cutoff(n, 0.0);
  parallel_for(n, [&](std::size_t j) {
    cutoff[j] = ddq_cutoff_Hz(log.t_s, log.dq_rad_s[j], f);
    if (!(cutoff[j] > 0.0)) {
      log.ddq_rad_s2[j] = central_difference(log.t_s, log.dq_rad_s[j], f.half_window);
    } else {
      const std::vector<double> dq_f = zero_phase_lowpass(log.t_s, log.dq_rad_s[j], cutoff[j]);
      log.ddq_rad_s2[j] = central_difference(log.t_s, dq_f, f.half_window);
    }
  });
  std::string d = "central difference over +-" + std::to_string(f.half_window) + " samples of dq";
  bool any = false;
  for (double c : cutoff) any |= c > 0.0;
  if (any) {
    d += " low-passed zero-phase at";
    char buf[32];
    for (std::size_t j = 0; j < n; ++j) {
      std::snprintf(buf, sizeof buf, "%s %.3g", j ? "," : "", cutoff[j]);
      d += cutoff[j] > 0.0 ? std::string(buf) : std::string(j ? ", -" : " -");
    }
    d += " Hz";
    d += f.mode == DdqFilter::Mode::automatic ? " (5 x each joint's motion bandwidth)" : " (--ddq-filter)";
  }
  log.meta[kDdqMetaKey] = d;
  std::string list;
  for (std::size_t j = 0; j < n; ++j) list += (j ? "," : "") + std::to_string(cutoff[j]);
  log.meta[kDdqCutoffMetaKey] = list;
  return true;
}

}  // namespace ff::lab
