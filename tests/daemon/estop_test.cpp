// Issue 12 hole 6: estop through the pendant server has its own wait-free path into the
// cycle (ControlCycle::request_estop()): it is never answered `busy` when the command ring is
// full, and the next cycle faults.
#include "pendant_test_rig.hpp"

#include <gtest/gtest.h>

namespace ff::daemon::testing {
namespace {

using namespace std::chrono_literals;

bool wait_mode(LineClient& c, const std::string& mode, int ms) {
  for (int i = 0; i < ms; ++i) {
    const json s = c.cmd("status");
    if (s.value("mode", "") == mode) return true;
    std::this_thread::sleep_for(1ms);
  }
  return false;
}

TEST(Estop, is_answered_ok_with_the_command_ring_full_and_the_next_cycle_faults) {
  ServerRig rig;
  LineClient c(rig.pendant);
  ASSERT_EQ(c.cmd("mode", {{"mode", "hold"}})["ok"], true);
  rig.paused.store(true);  // a stalled cycle: the ring fills, nothing is answered
  std::this_thread::sleep_for(5ms);
  // Four connections with 16 requests in flight each fill the 64-slot command ring.
  std::vector<std::unique_ptr<LineClient>> flood;
  for (int k = 0; k < 4; ++k) {
    flood.push_back(std::make_unique<LineClient>(rig.pendant));
    for (int i = 0; i < 16; ++i) flood.back()->send_raw(json{{"id", 100 + i}, {"cmd", "set"}, {"k", 0.8}}.dump() + "\n");
  }
  std::this_thread::sleep_for(50ms);
  const json one_more = c.request({{"id", 200}, {"cmd", "set"}, {"k", 0.8}});
  ASSERT_EQ(error_code(one_more), "busy") << one_more.dump();  // the ring is really full
  const json r = c.request({{"id", 201}, {"cmd", "estop"}});
  EXPECT_EQ(r.value("ok", false), true) << r.dump();
  rig.paused.store(false);
  EXPECT_TRUE(wait_mode(c, "fault", 500));
  const json s = c.cmd("status");
  EXPECT_EQ(s["fault_latched"], json::array({"estop"}));
  EXPECT_EQ(c.cmd("reset")["ok"], true);
  EXPECT_TRUE(wait_mode(c, "disabled", 500));
}

}  // namespace
}  // namespace ff::daemon::testing
