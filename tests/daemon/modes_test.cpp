// daemon/modes.hpp: every allowed transition and every refusal reason.
#include "daemon/modes.hpp"

#include <gtest/gtest.h>

namespace ff::daemon {
namespace {

TransitionConditions all_ok() {
  TransitionConditions c;
  c.drives_ready = c.rt_ok = c.enabling_held = c.has_path = c.fault_cause_gone = true;
  return c;
}

TEST(Modes, names_round_trip) {
  for (Mode m : {Mode::disabled, Mode::hold, Mode::teach, Mode::playback, Mode::identify, Mode::fault}) {
    Mode back = Mode::fault;
    ASSERT_TRUE(parse_mode(mode_name(m), back));
    EXPECT_EQ(back, m);
  }
  Mode x;
  EXPECT_FALSE(parse_mode("tech", x));
}

TEST(Modes, allowed_paths_with_every_condition_met) {
  const auto c = all_ok();
  EXPECT_TRUE(check_transition(Mode::disabled, Mode::hold, c).allowed);
  for (Mode m : {Mode::teach, Mode::playback, Mode::identify}) {
    EXPECT_TRUE(check_transition(Mode::hold, m, c).allowed);
    EXPECT_TRUE(check_transition(m, Mode::hold, c).allowed);
    EXPECT_TRUE(check_transition(m, Mode::disabled, c).allowed);
  }
  for (Mode m : {Mode::disabled, Mode::hold, Mode::teach, Mode::playback, Mode::identify})
    EXPECT_TRUE(check_transition(m, Mode::fault, c).allowed);
  EXPECT_TRUE(check_transition(Mode::fault, Mode::disabled, c).allowed);
}

TEST(Modes, refusals_say_why) {
  auto c = all_ok();
  EXPECT_EQ(check_transition(Mode::disabled, Mode::teach, c).reason.find("enable first") != std::string_view::npos, true);
  EXPECT_FALSE(check_transition(Mode::teach, Mode::playback, c).allowed);
  EXPECT_FALSE(check_transition(Mode::fault, Mode::hold, c).allowed);
  c.enabling_held = false;
  const auto t = check_transition(Mode::hold, Mode::teach, c);
  EXPECT_FALSE(t.allowed);
  EXPECT_NE(t.reason.find("enabling device"), std::string_view::npos);
  c.has_path = false;
  EXPECT_FALSE(check_transition(Mode::hold, Mode::playback, c).allowed);
  c.drives_ready = false;
  EXPECT_FALSE(check_transition(Mode::disabled, Mode::hold, c).allowed);
  c = all_ok();
  c.rt_ok = false;
  EXPECT_NE(check_transition(Mode::disabled, Mode::hold, c).reason.find("--no-rt"), std::string_view::npos);
  c = all_ok();
  c.fault_cause_gone = false;
  EXPECT_NE(check_transition(Mode::fault, Mode::disabled, c).reason.find("still present"), std::string_view::npos);
}

TEST(Modes, state_machine_is_usable_at_compile_time) {
  constexpr TransitionConditions none{};
  static_assert(!check_transition(Mode::disabled, Mode::hold, none).allowed);
  static_assert(check_transition(Mode::teach, Mode::hold, none).allowed);  // leaving teach always works
}

}  // namespace
}  // namespace ff::daemon
