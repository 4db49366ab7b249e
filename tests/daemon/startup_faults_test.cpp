// daemon/startup_faults.hpp: which fault a restarted daemon clears at start-up (the
// communication / watchdog fault a killed master leaves) and which it keeps for the operator.
#include "daemon/startup_faults.hpp"

#include <gtest/gtest.h>

namespace ff::daemon {
namespace {

TEST(StartupFaults, the_previous_masters_communication_faults_are_reset_to_disabled) {
  // 0x8100 communication (ffsim's watchdog), 0x8110 CAN overrun, 0x8120 error passive,
  // 0x8130 life guard / heartbeat, 0x8140 bus-off recovered, 0x8250 RPDO timeout.
  for (unsigned code : {0x8100, 0x8110, 0x8120, 0x8130, 0x8140, 0x81FF, 0x8250})
    EXPECT_EQ(startup_fault_action(static_cast<std::uint16_t>(code), true), StartupFaultAction::reset_to_disabled) << std::hex << code;
}

TEST(StartupFaults, every_other_fault_stays_for_the_operator) {
  // over current, voltage, temperature, device hardware, software, encoder / following
  // error, the generic 0x1000 and 0x0000 (no code given), the rest of 0x82xx (protocol).
  for (unsigned code : {0x0000, 0x1000, 0x2310, 0x3210, 0x4310, 0x5000, 0x6000, 0x7305, 0x8200, 0x8210, 0x8220,
                             0x8611, 0x8000, 0x8300, 0x9000, 0xFF00})
    EXPECT_EQ(startup_fault_action(static_cast<std::uint16_t>(code), true), StartupFaultAction::keep_fault) << std::hex << code;
}

TEST(StartupFaults, an_unreadable_code_stays_a_fault) {
  EXPECT_EQ(startup_fault_action(0x8100, false), StartupFaultAction::keep_fault);
  EXPECT_EQ(startup_fault_action(0x0000, false), StartupFaultAction::keep_fault);
}

}  // namespace
}  // namespace ff::daemon
