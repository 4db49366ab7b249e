#include "drivers/bus_load.hpp"

#include <algorithm>
#include <cstdio>
#include <vector>

#include "drivers/can_timing.hpp"

namespace ff::drivers {
namespace {

struct CycleBits {
  unsigned bits = 0, rpdos = 0, tpdos = 0;
};

CycleBits cycle_bits(std::span<const DrivePdos> drives, std::uint8_t counter, bool with_counter) {
  CycleBits c;
  c.bits = worst_case_frame_bits(with_counter ? 1 : 0);  // SYNC
  for (const auto& d : drives) {
    for (const auto& r : d.rpdo) {
      if (!r.enabled) continue;
      c.bits += worst_case_frame_bits(r.mapping.dlc());
      ++c.rpdos;
    }
    for (const auto& t : d.tpdo) {
      if (!t.enabled || !canopen::tpdo_due(t.trans_type, t.sync_start, counter)) continue;
      c.bits += worst_case_frame_bits(t.mapping.dlc());
      ++c.tpdos;
    }
  }
  return c;
}

std::string rate_text(std::uint32_t bps) {
  char buf[32];
  if (bps % 1'000'000 == 0) std::snprintf(buf, sizeof buf, "%u Mbit/s", bps / 1'000'000);
  else if (bps % 1000 == 0) std::snprintf(buf, sizeof buf, "%u kbit/s", bps / 1000);
  else std::snprintf(buf, sizeof buf, "%u bit/s", bps);
  return buf;
}
std::string period_text(std::chrono::microseconds p) {
  char buf[32];
  if (p.count() % 1000 == 0) std::snprintf(buf, sizeof buf, "%lld ms", static_cast<long long>(p.count() / 1000));
  else std::snprintf(buf, sizeof buf, "%lld us", static_cast<long long>(p.count()));
  return buf;
}

}  // namespace

BusLoad compute_bus_load(std::span<const DrivePdos> drives, std::uint32_t bitrate_bps,
                         std::chrono::microseconds period, std::uint8_t sync_overflow) {
  BusLoad out;
  const bool with_counter = sync_overflow >= 2;
  const unsigned cycles = with_counter ? sync_overflow : 1U;
  const double bits_per_cycle = static_cast<double>(bitrate_bps) * static_cast<double>(period.count()) * 1e-6;
  double total = 0;
  for (unsigned k = 1; k <= cycles; ++k) {
    const auto c = cycle_bits(drives, static_cast<std::uint8_t>(with_counter ? k : 1U), with_counter);
    total += c.bits;
    if (c.bits > out.worst_bits) {
      out.worst_bits = c.bits;
      out.worst_counter = static_cast<std::uint8_t>(k);
      out.worst_rpdos = c.rpdos;
      out.worst_tpdos = c.tpdos;
    }
  }
  if (bits_per_cycle > 0) {
    out.average = total / cycles / bits_per_cycle;
    out.worst = out.worst_bits / bits_per_cycle;
  } else {
    out.average = out.worst = 1e9;
  }
  return out;
}

bool check_bus_load(std::string_view bus_name, const BusLoad& load, double limit, std::uint32_t bitrate_bps,
                    std::chrono::microseconds period, std::string& error) {
  if (load.worst <= limit) return true;
  char buf[256];
  std::snprintf(buf, sizeof buf, "bus %.*s: %.1f %% worst-cycle load > %.0f %% by %.1f points (SYNC + %u RPDO + %u TPDO at %s, %s)",
                static_cast<int>(bus_name.size()), bus_name.data(), 100.0 * load.worst, 100.0 * limit,
                100.0 * (load.worst - limit), load.worst_rpdos, load.worst_tpdos, rate_text(bitrate_bps).c_str(),
                period_text(period).c_str());
  error = buf;
  return false;
}

void stagger_sync_starts(std::span<DrivePdos> drives, std::uint8_t sync_overflow) {
  const unsigned cycles = sync_overflow >= 2 ? sync_overflow : 1U;
  struct Slow {
    PdoConfig* pdo;
    unsigned bits;
  };
  std::vector<Slow> slow;
  for (auto& d : drives) {
    for (auto& t : d.tpdo) {
      if (t.enabled && t.trans_type > 1) {
        slow.push_back({&t, worst_case_frame_bits(t.mapping.dlc())});
      }
    }
  }
  // Largest frames first, then the most frequent (smallest period).
  std::stable_sort(slow.begin(), slow.end(), [](const Slow& a, const Slow& b) {
    return a.bits != b.bits ? a.bits > b.bits : a.pdo->trans_type < b.pdo->trans_type;
  });
  std::vector<unsigned> load(cycles + 1, 0);
  for (auto& s : slow) {
    const unsigned n = s.pdo->trans_type;
    unsigned best_start = 1, best_worst = ~0U;
    for (unsigned start = 1; start <= n; ++start) {
      unsigned worst = 0;
      for (unsigned k = 1; k <= cycles; ++k) {
        if (canopen::tpdo_due(static_cast<std::uint8_t>(n), static_cast<std::uint8_t>(start), static_cast<std::uint8_t>(k))) {
          worst = std::max(worst, load[k] + s.bits);
        }
      }
      if (worst < best_worst) {
        best_worst = worst;
        best_start = start;
      }
    }
    s.pdo->sync_start = static_cast<std::uint8_t>(best_start);
    for (unsigned k = 1; k <= cycles; ++k) {
      if (canopen::tpdo_due(static_cast<std::uint8_t>(n), s.pdo->sync_start, static_cast<std::uint8_t>(k))) load[k] += s.bits;
    }
  }
}

}  // namespace ff::drivers
