#pragma once
// Per-drive PDO configuration and forcefree's default mapping table.
//
// Default mapping (CiA 301 pre-defined COB-IDs; configurable per drive in DriveConfig):
// | PDO   | COB-ID     | objects (bits)                                       | bytes | trans. type        |
// |-------|------------|------------------------------------------------------|-------|--------------------|
// | RPDO1 | 0x200+id   | controlword 0x6040 (16), target torque 0x6071 (16)   | 4     | 1 (sync)           |
// | RPDO2 | 0x300+id   | target position 0x607A (32), torque offset 0x60B2(16) | 6     | 1, CSP mode only   |
// | TPDO1 | 0x180+id   | statusword 0x6041 (16), position actual 0x6064 (32), | 8     | 1 (every SYNC)     |
// |       |            | current actual 0x6078 (16)                           |       |                    |
// | TPDO2 | 0x280+id   | velocity actual 0x606C (32), torque actual 0x6077(16) | 6     | 4 (every 4th SYNC) |
// | TPDO3 | 0x380+id   | drive temperature 0x2100 (16, 0.1 degC)              | 2     | 40                 |
// TPDO2/TPDO3 sync start values (0x1800+n sub 6) are staggered per bus by stagger_sync_starts()
// so that no two slow PDOs share a cycle while avoidable (bus_load.hpp).
// Synchronous RPDOs (type 1..240) take effect at the NEXT SYNC (CiA 301 §7.4.8): a target sent
// in cycle k acts from SYNC k+1 on.
#include <array>
#include <cstdint>

#include "drivers/canopen.hpp"
#include "drivers/cia402.hpp"

namespace ff::drivers {

struct PdoConfig {
  bool enabled = false;
  canopen::PdoMapping mapping{};
  std::uint8_t trans_type = 1;  // 1..240: every n-th SYNC
  std::uint8_t sync_start = 0;  // TPDO: 0x1800+n sub 6 (0 = none)
};
struct DrivePdos {
  std::array<PdoConfig, 4> rpdo{};
  std::array<PdoConfig, 4> tpdo{};
};

inline constexpr std::uint8_t kDefaultVelocityEvery = 4;
inline constexpr std::uint8_t kDefaultTemperatureEvery = 40;
inline constexpr std::uint8_t kDefaultSyncOverflow = 240;  // 0x1019; multiple of 1, 4, 40

[[nodiscard]] constexpr DrivePdos default_pdos(cia402::Mode mode) noexcept {
  namespace m = cia402::mapped;
  DrivePdos p;
  p.rpdo[0] = {true, {m::kControlword, m::kTargetTorque}, 1, 0};
  if (mode == cia402::Mode::CyclicSyncPosition) p.rpdo[1] = {true, {m::kTargetPosition, m::kTorqueOffset}, 1, 0};
  p.tpdo[0] = {true, {m::kStatusword, m::kPositionActual, m::kCurrentActual}, 1, 0};
  p.tpdo[1] = {true, {m::kVelocityActual, m::kTorqueActual}, kDefaultVelocityEvery, 1};
  p.tpdo[2] = {true, {m::kDriveTemperature}, kDefaultTemperatureEvery, 1};
  return p;
}

}  // namespace ff::drivers
