// Protocol unit tests for drivers/cia402.hpp.
#include "drivers/cia402.hpp"

#include <gtest/gtest.h>

#include <numbers>

using namespace ff::drivers::cia402;

TEST(Cia402Statusword, decodes_every_state_from_its_standard_pattern) {
  struct Case { std::uint16_t word; State state; };
  const Case cases[] = {
      {0x0000, State::NotReadyToSwitchOn}, {0x0040, State::SwitchOnDisabled},
      {0x0021, State::ReadyToSwitchOn},    {0x0023, State::SwitchedOn},
      {0x0027, State::OperationEnabled},   {0x0007, State::QuickStopActive},
      {0x000F, State::FaultReactionActive},{0x0008, State::Fault},
  };
  for (const auto& c : cases) {
    EXPECT_EQ(decode_state(c.word), c.state) << std::hex << c.word;
    // Don't-care bits (voltage enabled, warning, remote, target reached, mode bits) do not matter.
    EXPECT_EQ(decode_state(static_cast<std::uint16_t>(c.word | 0xFF90U)), c.state) << std::hex << c.word;
  }
  EXPECT_EQ(decode_state(0x0001), State::Unknown);  // ready bit without quick-stop bit
}

TEST(Cia402Statusword, encode_decode_round_trip_for_every_state) {
  for (const auto& e : kStates) {
    EXPECT_EQ(decode_state(encode_statusword(e.state)), e.state) << e.name;
    EXPECT_NE(encode_statusword(e.state) & sw::kRemote, 0);
  }
  EXPECT_NE(encode_statusword(State::OperationEnabled) & sw::kVoltageEnabled, 0);
  EXPECT_EQ(encode_statusword(State::SwitchOnDisabled) & sw::kVoltageEnabled, 0);
}

TEST(Cia402Controlword, command_words_decode_to_their_commands) {
  EXPECT_EQ(decode_command(kCwShutdown), Command::Shutdown);
  EXPECT_EQ(decode_command(kCwSwitchOn), Command::SwitchOn);
  EXPECT_EQ(decode_command(kCwEnableOperation), Command::EnableOperation);
  EXPECT_EQ(decode_command(kCwDisableVoltage), Command::DisableVoltage);
  EXPECT_EQ(decode_command(kCwQuickStop), Command::QuickStop);
  EXPECT_EQ(decode_command(0x000E), Command::Shutdown);        // xxxx x110, bit 3 don't care
  EXPECT_EQ(decode_command(0x0005), Command::DisableVoltage);  // bit 1 = 0
  EXPECT_EQ(decode_command(0x0003), Command::QuickStop);
  EXPECT_EQ(decode_command(0x010F), Command::EnableOperation); // halt bit is not a command
  for (const auto& e : kCommands) EXPECT_FALSE(e.name.empty());
}

namespace {
DriveStep step(State s, std::uint16_t cw, std::uint16_t prev = 0, bool fault = false) {
  DriveInputs in;
  in.state = s;
  in.controlword = cw;
  in.previous_controlword = prev;
  in.fault_present = fault;
  return drive_step(in);
}
}  // namespace

TEST(Cia402StateMachine, every_transition_of_the_standard) {
  struct Case { State from; std::uint16_t cw; State to; int transition; };
  const Case cases[] = {
      {State::SwitchOnDisabled, kCwShutdown, State::ReadyToSwitchOn, 2},
      {State::ReadyToSwitchOn, kCwSwitchOn, State::SwitchedOn, 3},
      {State::ReadyToSwitchOn, kCwEnableOperation, State::SwitchedOn, 3},
      {State::SwitchedOn, kCwEnableOperation, State::OperationEnabled, 4},
      {State::OperationEnabled, kCwDisableOperation, State::SwitchedOn, 5},
      {State::SwitchedOn, kCwShutdown, State::ReadyToSwitchOn, 6},
      {State::ReadyToSwitchOn, kCwDisableVoltage, State::SwitchOnDisabled, 7},
      {State::ReadyToSwitchOn, kCwQuickStop, State::SwitchOnDisabled, 7},
      {State::OperationEnabled, kCwShutdown, State::ReadyToSwitchOn, 8},
      {State::OperationEnabled, kCwDisableVoltage, State::SwitchOnDisabled, 9},
      {State::SwitchedOn, kCwDisableVoltage, State::SwitchOnDisabled, 10},
      {State::SwitchedOn, kCwQuickStop, State::SwitchOnDisabled, 10},
      {State::OperationEnabled, kCwQuickStop, State::QuickStopActive, 11},
      {State::QuickStopActive, kCwDisableVoltage, State::SwitchOnDisabled, 12},
      {State::QuickStopActive, kCwEnableOperation, State::OperationEnabled, 16},
  };
  for (const auto& c : cases) {
    const auto r = step(c.from, c.cw);
    EXPECT_EQ(r.state, c.to) << state_name(c.from) << " cw=" << std::hex << c.cw;
    EXPECT_EQ(r.transition, c.transition) << state_name(c.from) << " cw=" << std::hex << c.cw;
  }
}

TEST(Cia402StateMachine, commands_without_a_transition_keep_the_state) {
  EXPECT_EQ(step(State::SwitchOnDisabled, kCwEnableOperation).state, State::SwitchOnDisabled);
  EXPECT_EQ(step(State::SwitchOnDisabled, kCwSwitchOn).transition, 0);
  EXPECT_EQ(step(State::OperationEnabled, kCwEnableOperation).state, State::OperationEnabled);
  EXPECT_EQ(step(State::ReadyToSwitchOn, kCwShutdown).transition, 0);
}

TEST(Cia402StateMachine, start_up_transitions_are_automatic) {
  DriveInputs in;
  in.state = State::NotReadyToSwitchOn;
  in.initialised = false;
  EXPECT_EQ(drive_step(in).state, State::NotReadyToSwitchOn);
  in.initialised = true;
  EXPECT_EQ(drive_step(in).state, State::SwitchOnDisabled);
  EXPECT_EQ(drive_step(in).transition, 1);
}

TEST(Cia402StateMachine, fault_from_every_state_then_reaction_then_fault) {
  for (State s : {State::NotReadyToSwitchOn, State::SwitchOnDisabled, State::ReadyToSwitchOn, State::SwitchedOn,
                  State::OperationEnabled, State::QuickStopActive}) {
    const auto r = step(s, kCwEnableOperation, kCwEnableOperation, true);
    EXPECT_EQ(r.state, State::FaultReactionActive) << state_name(s);
    EXPECT_EQ(r.transition, 13);
  }
  DriveInputs in;
  in.state = State::FaultReactionActive;
  in.fault_present = true;
  in.fault_reaction_done = false;
  EXPECT_EQ(drive_step(in).state, State::FaultReactionActive);
  in.fault_reaction_done = true;
  EXPECT_EQ(drive_step(in).state, State::Fault);
  EXPECT_EQ(drive_step(in).transition, 14);
}

TEST(Cia402StateMachine, fault_reset_needs_a_rising_edge_and_a_cleared_fault) {
  // Level high without edge: stays in Fault.
  EXPECT_EQ(step(State::Fault, kCwFaultReset, kCwFaultReset).state, State::Fault);
  // Edge while the fault persists: stays.
  EXPECT_EQ(step(State::Fault, kCwFaultReset, 0, true).state, State::Fault);
  // Edge with the fault gone: 15.
  const auto r = step(State::Fault, kCwFaultReset, 0);
  EXPECT_EQ(r.state, State::SwitchOnDisabled);
  EXPECT_EQ(r.transition, 15);
  // Commands other than reset do nothing in Fault.
  EXPECT_EQ(step(State::Fault, kCwEnableOperation).state, State::Fault);
}

TEST(Cia402StateMachine, master_policy_reaches_operation_enabled_and_back) {
  // The master's controlword_towards() driven through the drive's drive_step(): both directions.
  State s = State::Fault;
  std::uint16_t prev = 0;
  for (int k = 0; k < 10 && s != State::OperationEnabled; ++k) {
    const auto cw = controlword_towards(s, true, (k & 1) != 0);
    DriveInputs in{s, cw, prev};
    s = drive_step(in).state;
    prev = cw;
  }
  EXPECT_EQ(s, State::OperationEnabled);
  for (int k = 0; k < 10 && s != State::SwitchOnDisabled; ++k) {
    const auto cw = controlword_towards(s, false, false);
    DriveInputs in{s, cw, prev};
    s = drive_step(in).state;
    prev = cw;
  }
  EXPECT_EQ(s, State::SwitchOnDisabled);
}

TEST(Cia402Scaling, rejects_nonsense_configuration) {
  std::string err;
  EXPECT_FALSE(Scaling::make({0, 100, 1, 10, 5}, err));
  EXPECT_FALSE(Scaling::make({4096, 100, 2, 10, 5}, err));
  EXPECT_NE(err.find("polarity"), std::string::npos);
  EXPECT_FALSE(Scaling::make({4096, 100, 1, -1, 5}, err));
  EXPECT_FALSE(Scaling::make({4096, 100, 1, 10, std::nan("")}, err));
}

TEST(Cia402Scaling, hand_computed_values) {
  std::string err;
  // 4096 counts/motor rev, gear 100: one joint rev = 409600 counts.
  const auto s = Scaling::make({4096, 100, 1, 76.0, 8.0}, err);
  ASSERT_TRUE(s) << err;
  EXPECT_NEAR(s->q_rad(409600), 2 * std::numbers::pi, 1e-12);
  EXPECT_EQ(s->pos_counts(std::numbers::pi), 204800);
  EXPECT_NEAR(s->dq_rad_s(409600), 2 * std::numbers::pi, 1e-12);
  EXPECT_NEAR(s->i_A(500), 4.0, 1e-12);                 // 500 permille of 8 A
  EXPECT_EQ(s->current_permille(8.0), 1000);
  EXPECT_NEAR(s->rated_joint_torque_Nm(), 608.0, 1e-12);  // 76 Nm/A * 8 A
  EXPECT_EQ(s->torque_permille(60.8), 100);               // 1000 * 60.8 / 608
  EXPECT_NEAR(s->tau_Nm(-100), -60.8, 1e-12);
  EXPECT_NEAR(Scaling::temp_C(453), 45.3, 1e-12);
  EXPECT_EQ(Scaling::temp_decidegC(-12.34), -123);
}

TEST(Cia402Scaling, polarity_flips_every_quantity) {
  std::string err;
  const auto p = Scaling::make({4096, 100, 1, 76.0, 8.0}, err);
  const auto n = Scaling::make({4096, 100, -1, 76.0, 8.0}, err);
  ASSERT_TRUE(p && n);
  EXPECT_DOUBLE_EQ(p->q_rad(1234), -n->q_rad(1234));
  EXPECT_DOUBLE_EQ(p->dq_rad_s(1234), -n->dq_rad_s(1234));
  EXPECT_DOUBLE_EQ(p->i_A(123), -n->i_A(123));
  EXPECT_DOUBLE_EQ(p->tau_Nm(123), -n->tau_Nm(123));
  EXPECT_EQ(p->torque_permille(10), -n->torque_permille(10));
}

TEST(Cia402Scaling, round_trips_counts_to_si_to_counts) {
  std::string err;
  for (int pol : {1, -1}) {
    const auto s = Scaling::make({131072, 121, pol, 20.0, 2.5}, err);
    ASSERT_TRUE(s) << err;
    for (std::int32_t c : {0, 1, -1, 4095, -65536, 123456789, -2000000000, 2147483647}) {
      EXPECT_EQ(s->pos_counts(s->q_rad(c)), c);
      EXPECT_EQ(s->vel_counts_s(s->dq_rad_s(c)), c);
    }
    for (int pm = -32768; pm <= 32767; pm += 97) {
      const auto v = static_cast<std::int16_t>(pm);
      EXPECT_EQ(s->current_permille(s->i_A(v)), v);
      EXPECT_EQ(s->torque_permille(s->tau_Nm(v)), v);
    }
  }
}

TEST(Cia402Scaling, saturates_instead_of_overflowing) {
  std::string err;
  const auto s = Scaling::make({4096, 100, 1, 1.0, 1.0}, err);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->torque_permille(1e9), 32767);
  EXPECT_EQ(s->torque_permille(-1e9), -32768);
  EXPECT_EQ(s->torque_permille(std::nan("")), 0);
  EXPECT_EQ(s->pos_counts(1e300), 2147483647);
}
