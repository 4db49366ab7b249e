#pragma once
// Bus-load budget of the cyclic exchange (not RT: run at configuration).
// Per cycle on one bus: one SYNC (1-byte counter), every enabled RPDO of every drive (the master
// sends them every cycle), and each TPDO whose transmission type / sync start make it due at
// that SYNC counter value (canopen::tpdo_due). Frame lengths: worst-case bit stuffing
// (can_timing.hpp, Davis et al. 2007). Evaluated over one full SYNC counter period
// (1..overflow), giving the average and the worst cycle.
#include <chrono>
#include <cstdint>
#include <span>
#include <string>

#include "drivers/pdo_config.hpp"

namespace ff::drivers {

struct BusLoad {
  double average = 0;         // fraction of bus time, mean over the counter period
  double worst = 0;           // fraction of bus time in the worst cycle
  std::uint8_t worst_counter = 1;  // SYNC counter value of the worst cycle
  unsigned worst_bits = 0;
  unsigned worst_rpdos = 0;
  unsigned worst_tpdos = 0;
};

[[nodiscard]] BusLoad compute_bus_load(std::span<const DrivePdos> drives, std::uint32_t bitrate_bps,
                                       std::chrono::microseconds period, std::uint8_t sync_overflow);

// false + error "bus can0: 83.4 % worst-cycle load > 70 % by 13.4 points (SYNC + 4 RPDO + 4 TPDO
// at 1 Mbit/s, 1 ms)" when the worst cycle exceeds `limit` (0.70 by default in the master).
[[nodiscard]] bool check_bus_load(std::string_view bus_name, const BusLoad& load, double limit,
                                  std::uint32_t bitrate_bps, std::chrono::microseconds period,
                                  std::string& error);

// Assign sync start values (1..n) to the TPDOs with transmission type > 1 of the drives on one
// bus, greedily (largest frame first) minimising the worst cycle. Changes only sync_start.
void stagger_sync_starts(std::span<DrivePdos> drives, std::uint8_t sync_overflow);

}  // namespace ff::drivers
