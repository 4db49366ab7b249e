// The candump log decoder and the bus checks of the vcan HIL scenarios (candump_log.hpp), on
// hand-written logs: each check must see what it is for.
#include "candump_log.hpp"

#include <gtest/gtest.h>

namespace ff::vmtest {
namespace {

// Two nodes on vcan0, period 20 ms, sync-last order: RPDO1s, SYNC, TPDO1 answers.
std::string cycle_lines(double t, int counter, bool node2_answers = true, int node1_rpdos = 1) {
  char buf[512];
  std::string s;
  for (int i = 0; i < node1_rpdos; ++i) {
    std::snprintf(buf, sizeof buf, "(%.6f) vcan0 201#0F000000\n", t);
    s += buf;
  }
  std::snprintf(buf, sizeof buf, "(%.6f) vcan0 202#0F000000\n(%.6f) vcan0 080#%02X\n(%.6f) vcan0 181#2706000000000000\n", t, t + 0.001,
                counter, t + 0.002);
  s += buf;
  if (node2_answers) {
    std::snprintf(buf, sizeof buf, "(%.6f) vcan0 182#2706000000000000\n", t + 0.003);
    s += buf;
  }
  return s;
}

TEST(CandumpLog, parses_frames_drop_counts_and_flags_bad_lines) {
  const CandumpLog l = parse_candump(
      "(1700000000.100000) vcan0 000#8001\n"
      "(1700000000.200000) vcan1 12345678#DEAD\n"
      "(1700000000.300000) vcan0 123#R\n"
      "DROPCOUNT: dropped 5 CAN frames on 'vcan0' socket (total drops 5)\n"
      "garbage\n");
  ASSERT_EQ(l.frames.size(), 3u);
  EXPECT_DOUBLE_EQ(l.frames[0].t_s, 1700000000.1);
  EXPECT_EQ(l.frames[0].iface, "vcan0");
  EXPECT_EQ(l.frames[0].frame.can_id, 0x000u);
  EXPECT_EQ(l.frames[0].frame.len, 2);
  EXPECT_EQ(l.frames[0].frame.data[0], 0x80);
  EXPECT_EQ(l.frames[1].frame.can_id, 0x12345678u | CAN_EFF_FLAG);
  EXPECT_EQ(l.frames[2].frame.can_id, 0x123u | CAN_RTR_FLAG);
  EXPECT_EQ(l.dropped, 5u);
  ASSERT_EQ(l.bad_lines.size(), 1u);
  EXPECT_EQ(l.bad_lines[0], "garbage");
}

TEST(CandumpLog, a_clean_cyclic_exchange_passes_every_check) {
  std::string text;
  for (int k = 0; k < 50; ++k) text += cycle_lines(100.0 + 0.02 * k, k % 240 + 1);
  const CandumpLog l = parse_candump(text);
  const SyncReport s = check_sync(l, "vcan0", {}, 240);
  EXPECT_EQ(s.syncs, 50u);
  EXPECT_EQ(s.counter_breaks, 0u);
  EXPECT_NEAR(s.max_gap_s, 0.02, 1e-6);
  const PdoReport p = check_pdos(l, "vcan0", {1, 2}, {});
  EXPECT_EQ(p.intervals, 49u);
  EXPECT_EQ(p.rpdo_bad_intervals, 0u);
  EXPECT_EQ(p.unanswered.at(1), 0u);
  EXPECT_EQ(p.unanswered.at(2), 0u);
  EXPECT_EQ(p.max_lag.at(2), 0u);
}

TEST(CandumpLog, a_lost_sync_a_gap_a_missing_answer_and_a_double_rpdo_are_each_found) {
  std::string text;
  for (int k = 0; k < 20; ++k) {
    if (k == 5) continue;  // cycle 5's frames lost: counter break and a 40 ms gap
    text += cycle_lines(100.0 + 0.02 * k, k + 1, /*node2_answers=*/k != 10, /*node1_rpdos=*/k == 15 ? 2 : 1);
  }
  const CandumpLog l = parse_candump(text);
  const SyncReport s = check_sync(l, "vcan0", {}, 240);
  EXPECT_EQ(s.counter_breaks, 1u);
  EXPECT_NE(s.first_break.find("SYNC counter 7 after 5"), std::string::npos) << s.first_break;
  EXPECT_NEAR(s.max_gap_s, 0.04, 1e-6);
  const PdoReport p = check_pdos(l, "vcan0", {1, 2}, {});
  EXPECT_EQ(p.rpdo_bad_intervals, 1u) << p.first_problem;
  EXPECT_EQ(p.unanswered.at(1), 0u);
  EXPECT_EQ(p.unanswered.at(2), 1u);
}

TEST(CandumpLog, late_answers_are_matched_in_order_and_their_lag_counted) {
  // Node 2 answers two SYNCs late (a stalled drive that catches up).
  std::string text;
  for (int k = 0; k < 10; ++k) text += cycle_lines(100.0 + 0.02 * k, k + 1, /*node2_answers=*/k < 3 || k >= 5);
  text += "(100.1950) vcan0 182#2706000000000000\n(100.1960) vcan0 182#2706000000000000\n";
  const PdoReport p = check_pdos(parse_candump(text), "vcan0", {1, 2}, {});
  EXPECT_EQ(p.unanswered.at(2), 0u);
  EXPECT_GE(p.max_lag.at(2), 2u);
}

TEST(CandumpLog, heartbeats_nmt_and_emcy_are_decoded) {
  const CandumpLog l = parse_candump(
      "(10.0) vcan0 701#00\n(10.1) vcan0 701#7F\n(10.2) vcan0 000#8001\n(10.3) vcan0 000#0101\n(10.4) vcan0 701#05\n"
      "(10.9) vcan0 701#05\n(11.0) vcan0 081#1023030000000000\n");
  const HeartbeatReport h = check_heartbeat(l, 1, {});
  EXPECT_EQ(h.count, 4u);
  EXPECT_EQ(h.states, (std::vector<std::uint8_t>{0x00, 0x7F, 0x05}));
  EXPECT_NEAR(h.max_gap_s, 0.5, 1e-9);
  const auto nmt = nmt_commands(l, {});
  ASSERT_EQ(nmt.size(), 2u);
  EXPECT_EQ(nmt[0].command, 0x80);
  EXPECT_EQ(nmt[1].command, 0x01);
  EXPECT_EQ(nmt[1].node, 1);
  const auto e = emcys(l, {});
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(e[0].node, 1);
  EXPECT_EQ(e[0].code, 0x2310);
  EXPECT_EQ(e[0].error_register, 0x03);
}

}  // namespace
}  // namespace ff::vmtest
