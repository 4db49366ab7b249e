// EmulatedDrive (ffsim's drive side) in-process, without a bus: the SDO server's abort codes,
// the mapping procedure, RPDO timing (synchronous: next SYNC; asynchronous: at once), TPDO
// transmission types, the state machine and the command it gives the plant.
#include "drivers/ffsim/emulated_drive.hpp"

#include <gtest/gtest.h>

#include <vector>

using namespace ff;
using namespace ff::ffsim;
namespace co = drivers::canopen;
namespace ob = drivers::cia402::obj;
using drivers::cia402::State;

namespace {

struct Sink final : FrameSink {
  std::vector<can_frame> frames;
  void send(const can_frame& f) noexcept override { frames.push_back(f); }
  std::vector<can_frame> take() { return std::exchange(frames, {}); }
};

struct Dut {
  Sink tx;
  EmulatedDrive d;
  Clock::time_point now = Clock::now();
  static EmulatedDrive make() {
    DriveSpec s;
    s.name = "J1";
    s.node_id = 5;
    s.scaling = {4096, 100, -1, 76.0, 3.0};
    s.heartbeat_period_ms = 100;
    std::string e;
    auto d = EmulatedDrive::make(s, e);
    EXPECT_TRUE(d) << e;
    return *d;
  }
  Dut() : d(make()) { d.boot(tx, now); }
  // SDO round trip; returns the abort code (0 = ok) and the read value.
  std::uint32_t write(std::uint16_t i, std::uint8_t s, std::uint32_t v, std::uint8_t size) {
    d.on_frame(co::sdo_download_request(5, {i, s, v, size}), tx, now);
    return last_abort();
  }
  std::uint32_t read(std::uint16_t i, std::uint8_t s, std::uint32_t& v) {
    d.on_frame(co::sdo_upload_request(5, i, s), tx, now);
    auto f = tx.take();
    if (f.size() != 1) return 0xFFFFFFFF;
    const auto m = co::decode_sdo(f[0], true);
    if (m.kind == co::SdoKind::Abort) return m.abort_code;
    v = m.obj.value;
    return 0;
  }
  std::uint32_t last_abort() {
    auto f = tx.take();
    if (f.size() != 1 || f[0].can_id != co::sdo_tx_id(5)) return 0xFFFFFFFF;
    const auto m = co::decode_sdo(f[0], true);
    return m.kind == co::SdoKind::Abort ? m.abort_code : 0;
  }
  void sync(std::uint8_t counter = 1, DriveMeasurement m = {}) { d.on_sync(counter, true, m, tx, now); }
  void nmt(co::NmtCommand c) { d.on_frame(co::nmt_frame(c, 5), tx, now); }
  void rpdo1(std::uint16_t cw, std::int16_t torque) {
    can_frame f{};
    f.can_id = co::rpdo_id(0, 5);
    f.len = 4;
    co::put_le(f.data, cw, 2);
    co::put_le(f.data + 2, static_cast<std::uint16_t>(torque), 2);
    d.on_frame(f, tx, now);
  }
};

TEST(EmulatedDrive, boots_with_a_boot_up_heartbeat_into_pre_operational) {
  Dut t;
  auto f = t.tx.take();
  ASSERT_EQ(f.size(), 1U);
  EXPECT_EQ(f[0].can_id, co::heartbeat_id(5));
  EXPECT_EQ(f[0].data[0], 0x00);
  EXPECT_EQ(t.d.nmt(), co::NmtState::PreOperational);
  EXPECT_EQ(t.d.state(), State::SwitchOnDisabled);
  EXPECT_TRUE(t.d.command().brake);
}

TEST(EmulatedDrive, sdo_abort_codes_follow_the_table) {
  Dut t;
  (void)t.tx.take();
  std::uint32_t v = 0;
  EXPECT_EQ(t.read(0x1234, 0, v), 0x06020000U);
  EXPECT_EQ(t.read(ob::kStatusword, 3, v), 0x06090011U);
  EXPECT_EQ(t.write(ob::kStatusword, 0, 0, 2), 0x06010002U);
  EXPECT_EQ(t.write(ob::kTargetTorque, 0, 0, 4), 0x06070012U);
  EXPECT_EQ(t.write(ob::kTargetPosition, 0, 0, 2), 0x06070013U);
  EXPECT_EQ(t.write(ob::kModesOfOperation, 0, 9, 1), 0x06090030U);  // CSV not emulated
  EXPECT_EQ(t.write(ob::kPositionFactor, 2, 0, 4), 0x06090030U);   // divisor 0
  EXPECT_EQ(t.write(0x1600, 1, 0x60400010, 4), 0x08000022U);       // RPDO1 valid: no remapping
  EXPECT_EQ(t.write(0x1400, 1, 0x20000205, 4), 0x06090030U);       // 29-bit COB-ID
  // Segmented download initiate (e = 0) is not supported.
  can_frame seg = co::sdo_download_request(5, {0x1008, 0, 0, 4});
  seg.data[0] = 0x21;
  t.d.on_frame(seg, t.tx, t.now);
  EXPECT_EQ(t.last_abort(), 0x05040001U);
  ASSERT_EQ(t.read(ob::kMotorRatedCurrent, 0, v), 0U);
  EXPECT_EQ(v, 3000U);
  ASSERT_EQ(t.read(ob::kMotorRatedTorque, 0, v), 0U);
  EXPECT_EQ(v, 228000U);
  ASSERT_EQ(t.read(0x1000, 0, v), 0U);
  EXPECT_EQ(v, 0x00020192U);
}

TEST(EmulatedDrive, mapping_procedure_checks_objects_and_length) {
  Dut t;
  (void)t.tx.take();
  EXPECT_EQ(t.write(0x1A01, 1, co::kCobIdInvalid | 0x285, 4), 0x08000022U);  // a mapping entry, TPDO2 valid
  ASSERT_EQ(t.write(0x1801, 1, co::kCobIdInvalid | 0x285, 4), 0U);
  ASSERT_EQ(t.write(0x1A01, 0, 0, 1), 0U);
  EXPECT_EQ(t.write(0x1A01, 1, 0x12340010, 4), 0x06040041U);  // unknown object
  EXPECT_EQ(t.write(0x1A01, 1, 0x60640010, 4), 0x06040041U);  // 0x6064 is 32 bits
  EXPECT_EQ(t.write(0x1A01, 1, 0x60400010, 4), 0U);           // controlword is mappable in a TPDO here
  for (std::uint8_t s = 1; s <= 3; ++s) ASSERT_EQ(t.write(0x1A01, s, 0x60640020, 4), 0U);
  EXPECT_EQ(t.write(0x1A01, 0, 3, 1), 0x06040042U);  // 96 bits
  ASSERT_EQ(t.write(0x1A01, 0, 2, 1), 0U);
  EXPECT_EQ(t.write(0x1A01, 1, 0x60410010, 4), 0x08000022U);  // sub 0 != 0
  ASSERT_EQ(t.write(0x1801, 2, 254, 1), 0U);                  // event-driven
  ASSERT_EQ(t.write(0x1801, 1, 0x285, 4), 0U);
  std::uint32_t v = 0;
  ASSERT_EQ(t.read(0x1A01, 0, v), 0U);
  EXPECT_EQ(v, 2U);
  EXPECT_EQ(t.write(0x1801, 1, 0x295, 4), 0x06090030U);  // other id while valid
  // Event-driven TPDO2: sent on change only.
  t.nmt(co::NmtCommand::Start);
  (void)t.tx.take();
  DriveMeasurement m;
  m.q_rad = 0.1;
  t.sync(1, m);
  auto count = [&](canid_t id) {
    int n = 0;
    for (const auto& f : t.tx.take()) n += f.can_id == id ? 1 : 0;
    return n;
  };
  EXPECT_EQ(count(0x285), 1);
  t.sync(2, m);
  t.d.tick(m, t.tx, t.now);
  EXPECT_EQ(count(0x285), 0);
  m.q_rad = 0.2;
  t.sync(3, m);
  EXPECT_EQ(count(0x285), 1);
}

TEST(EmulatedDrive, synchronous_rpdo_acts_at_the_next_sync_and_drives_the_current) {
  Dut t;
  (void)t.tx.take();
  ASSERT_EQ(t.write(ob::kModesOfOperation, 0, 10, 1), 0U);  // CST (mode 0 = no mode: no current)
  t.nmt(co::NmtCommand::Start);
  const std::uint16_t walk[] = {0x06, 0x07, 0x0F};
  for (auto cw : walk) {
    t.rpdo1(cw, 0);
    t.sync();
  }
  ASSERT_EQ(t.d.state(), State::OperationEnabled);
  EXPECT_FALSE(t.d.command().brake);
  t.rpdo1(0x0F, 500);  // 50 % of rated torque
  EXPECT_EQ(t.d.command().current_A, 0.0) << "a synchronous RPDO must wait for the SYNC";
  t.sync();
  // Polarity -1: +500 per-mille on the bus is -1.5 A in joint (q) coordinates.
  EXPECT_NEAR(t.d.command().current_A, -1.5, 1e-12);
  // Disable operation at the next SYNC: brake, no current.
  t.rpdo1(0x07, 500);
  t.sync();
  EXPECT_EQ(t.d.state(), State::SwitchedOn);
  EXPECT_TRUE(t.d.command().brake);
  EXPECT_EQ(t.d.command().current_A, 0.0);
}

TEST(EmulatedDrive, watchdog_faults_in_operation_enabled_and_reset_recovers) {
  Dut t;
  t.nmt(co::NmtCommand::Start);
  for (auto cw : {0x06, 0x07, 0x0F}) {
    t.rpdo1(static_cast<std::uint16_t>(cw), 0);
    t.sync();
  }
  ASSERT_EQ(t.d.state(), State::OperationEnabled);
  (void)t.tx.take();
  t.now += std::chrono::milliseconds(5);
  t.d.tick({}, t.tx, t.now);
  EXPECT_EQ(t.d.state(), State::OperationEnabled);
  t.now += std::chrono::milliseconds(6);  // 11 ms since the last SYNC and RPDO
  t.d.tick({}, t.tx, t.now);
  EXPECT_EQ(t.d.state(), State::Fault);
  EXPECT_TRUE(t.d.command().brake);
  bool emcy = false;
  for (const auto& f : t.tx.take()) {
    if (f.can_id == co::emcy_id(5)) {
      const auto e = co::decode_emcy(f);
      emcy = e && e->code == 0x8100 && e->vendor[0] == 1 && (e->error_register & 0x11) == 0x11;
    }
  }
  EXPECT_TRUE(emcy);
  t.rpdo1(0x00, 0);
  t.sync();
  t.rpdo1(0x80, 0);  // fault reset edge
  t.sync();
  EXPECT_EQ(t.d.state(), State::SwitchOnDisabled);
}

TEST(EmulatedDrive, stopped_node_answers_nothing_but_nmt) {
  Dut t;
  t.nmt(co::NmtCommand::Stop);
  (void)t.tx.take();
  std::uint32_t v = 0;
  EXPECT_EQ(t.read(0x1000, 0, v), 0xFFFFFFFFU);  // no answer at all
  t.nmt(co::NmtCommand::EnterPreOperational);
  EXPECT_EQ(t.read(0x1000, 0, v), 0U);
  t.d.set_sdo_mute(true);
  EXPECT_EQ(t.read(0x1000, 0, v), 0xFFFFFFFFU);
}

}  // namespace
