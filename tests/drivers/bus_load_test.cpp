#include "drivers/bus_load.hpp"

#include <gtest/gtest.h>

#include <vector>

#include "drivers/can_timing.hpp"

using namespace ff::drivers;
using namespace std::chrono_literals;

TEST(CanTiming, worst_case_stuffed_frame_lengths) {
  // 8 s + 47 + floor((34 + 8 s - 1) / 4), Davis et al. 2007 eq. (2).
  const unsigned expect[9] = {55, 65, 75, 85, 95, 105, 115, 125, 135};
  for (unsigned s = 0; s <= 8; ++s) EXPECT_EQ(worst_case_frame_bits(s), expect[s]) << s;
  EXPECT_EQ(worst_case_frame_bits(8, true), 160U);  // 54 + 64 + 13 + floor(117/4) = 160
  EXPECT_EQ(frame_time(8, false, 1'000'000), 135us);
}

TEST(BusLoad, six_drives_on_one_1mbit_bus_at_1khz_are_refused) {
  std::vector<DrivePdos> d(6, default_pdos(cia402::Mode::CyclicSyncTorque));
  stagger_sync_starts(d, kDefaultSyncOverflow);
  const auto load = compute_bus_load(d, 1'000'000, 1000us, kDefaultSyncOverflow);
  // SYNC 65 + 6 x RPDO1 (4 B) 95 + 6 x TPDO1 (8 B) 135 = 1445 bits before any slow PDO.
  EXPECT_GE(load.worst_bits, 1445U);
  EXPECT_GT(load.worst, 1.4);
  std::string err;
  EXPECT_FALSE(check_bus_load("can0", load, 0.70, 1'000'000, 1000us, err));
  EXPECT_NE(err.find("bus can0: "), std::string::npos) << err;
  EXPECT_NE(err.find("worst-cycle load > 70 %"), std::string::npos) << err;
  EXPECT_NE(err.find("SYNC + 6 RPDO + "), std::string::npos) << err;
  EXPECT_NE(err.find("at 1 Mbit/s, 1 ms)"), std::string::npos) << err;
}

TEST(BusLoad, three_buses_of_two_drives_are_accepted_when_staggered) {
  std::vector<DrivePdos> d(2, default_pdos(cia402::Mode::CyclicSyncTorque));
  // Unstaggered, both TPDO2 land in the same cycle: 65 + 2*95 + 2*135 + 2*115 = 755 bits > 70 %.
  auto same = d;
  for (auto& p : same) p.tpdo[1].sync_start = 1, p.tpdo[2].sync_start = 1;
  const auto bad = compute_bus_load(same, 1'000'000, 1000us, kDefaultSyncOverflow);
  EXPECT_EQ(bad.worst_bits, 65U + 2 * 95 + 2 * 135 + 2 * 115 + 2 * 75);
  std::string err;
  EXPECT_FALSE(check_bus_load("can1", bad, 0.70, 1'000'000, 1000us, err));
  stagger_sync_starts(d, kDefaultSyncOverflow);
  const auto good = compute_bus_load(d, 1'000'000, 1000us, kDefaultSyncOverflow);
  EXPECT_EQ(good.worst_bits, 65U + 2 * 95 + 2 * 135 + 115);  // one slow PDO per cycle at most
  EXPECT_NEAR(good.worst, 0.640, 1e-9);
  EXPECT_LT(good.average, good.worst);
  EXPECT_TRUE(check_bus_load("can1", good, 0.70, 1'000'000, 1000us, err)) << err;
}

TEST(BusLoad, message_names_bus_rate_and_period) {
  std::vector<DrivePdos> d(4, default_pdos(cia402::Mode::CyclicSyncTorque));
  for (auto& p : d) p.tpdo[1].enabled = p.tpdo[2].enabled = false;
  const auto load = compute_bus_load(d, 500'000, 2000us, kDefaultSyncOverflow);
  std::string err;
  // 65 + 4*95 + 4*135 = 985 bits of 1000 per 2 ms cycle at 500 kbit/s = 98.5 %.
  EXPECT_FALSE(check_bus_load("can2", load, 0.70, 500'000, 2000us, err));
  EXPECT_EQ(err, "bus can2: 98.5 % worst-cycle load > 70 % by 28.5 points (SYNC + 4 RPDO + 4 TPDO at 500 kbit/s, 2 ms)");
}
