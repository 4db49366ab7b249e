#pragma once
// Worst-case length of a classic CAN frame on the wire, bit stuffing included.
//
// Davis, Burns, Bril, Lukkien, "Controller Area Network (CAN) schedulability analysis: Refuted,
// revisited and revised", Real-Time Systems 35(3), 2007, eq. (2):
//   C = (g + 8 s + 13 + floor((g + 8 s - 1) / 4)) * tau_bit
// s = data bytes, g = 34 (11-bit id, CAN 2.0A) or 54 (29-bit id, CAN 2.0B). The 13 are the bits
// not subject to stuffing (CRC delimiter, ACK slot + delimiter, 7 EOF) plus the 3-bit
// intermission. For 2.0A this is the brief's 8 dlc + 44 + floor((34 + 8 dlc - 1)/4) + 3.
// Examples: dlc 0 -> 55 bits, dlc 1 -> 65, dlc 8 -> 135 (checked in tests).
#include <chrono>
#include <cstdint>

namespace ff::drivers {

[[nodiscard]] constexpr std::uint32_t worst_case_frame_bits(std::uint32_t dlc,
                                                            bool extended_id = false) noexcept {
  const std::uint32_t s = dlc > 8 ? 8 : dlc;
  const std::uint32_t g = extended_id ? 54U : 34U;
  return g + 8U * s + 13U + (g + 8U * s - 1U) / 4U;
}

[[nodiscard]] constexpr std::chrono::nanoseconds frame_time(std::uint32_t dlc, bool extended_id,
                                                            std::uint32_t bitrate_bps) noexcept {
  if (bitrate_bps == 0) return std::chrono::nanoseconds{0};
  const auto bits = static_cast<std::uint64_t>(worst_case_frame_bits(dlc, extended_id));
  return std::chrono::nanoseconds{static_cast<std::int64_t>((bits * 1'000'000'000ULL + bitrate_bps - 1) / bitrate_bps)};
}

static_assert(worst_case_frame_bits(0) == 55);
static_assert(worst_case_frame_bits(1) == 65);
static_assert(worst_case_frame_bits(8) == 135);

}  // namespace ff::drivers
