// Protocol unit tests for drivers/canopen.hpp (CiA 301).
#include "drivers/canopen.hpp"

#include <gtest/gtest.h>

#include <set>

using namespace ff::drivers::canopen;

TEST(CanopenCobId, predefined_connection_set_matches_cia301) {
  EXPECT_EQ(emcy_id(5), 0x085U);
  EXPECT_EQ(tpdo_id(0, 5), 0x185U);
  EXPECT_EQ(tpdo_id(1, 5), 0x285U);
  EXPECT_EQ(tpdo_id(2, 5), 0x385U);
  EXPECT_EQ(tpdo_id(3, 5), 0x485U);
  EXPECT_EQ(rpdo_id(0, 5), 0x205U);
  EXPECT_EQ(rpdo_id(3, 5), 0x505U);
  EXPECT_EQ(sdo_tx_id(5), 0x585U);
  EXPECT_EQ(sdo_rx_id(5), 0x605U);
  EXPECT_EQ(heartbeat_id(127), 0x77FU);
}

TEST(CanopenCobId, classify_round_trips_every_function_and_node) {
  for (std::uint8_t node = 1; node <= 127; ++node) {
    EXPECT_EQ(classify(emcy_id(node)).kind, CobKind::Emcy);
    EXPECT_EQ(classify(heartbeat_id(node)).kind, CobKind::Heartbeat);
    EXPECT_EQ(classify(sdo_tx_id(node)).kind, CobKind::SdoTx);
    EXPECT_EQ(classify(sdo_rx_id(node)).kind, CobKind::SdoRx);
    for (unsigned n = 0; n < 4; ++n) {
      const auto t = classify(tpdo_id(n, node));
      EXPECT_EQ(t.kind, CobKind::Tpdo);
      EXPECT_EQ(t.pdo, n);
      EXPECT_EQ(t.node, node);
      EXPECT_EQ(classify(rpdo_id(n, node)).kind, CobKind::Rpdo);
    }
  }
  EXPECT_EQ(classify(0x000).kind, CobKind::Nmt);
  EXPECT_EQ(classify(0x080).kind, CobKind::Sync);
  EXPECT_EQ(classify(0x7E5).kind, CobKind::Unknown);            // LSS
  EXPECT_EQ(classify(0x185 | CAN_EFF_FLAG).kind, CobKind::Unknown);
  EXPECT_EQ(classify(0x185 | CAN_RTR_FLAG).kind, CobKind::Unknown);
  EXPECT_EQ(classify(0x100).kind, CobKind::Unknown);            // TIME / no node
}

TEST(CanopenNmt, commands_encode_specifier_and_node) {
  const auto f = nmt_frame(NmtCommand::Start, 3);
  EXPECT_EQ(f.can_id, 0U);
  EXPECT_EQ(f.len, 2);
  EXPECT_EQ(f.data[0], 0x01);
  EXPECT_EQ(f.data[1], 3);
  EXPECT_EQ(nmt_frame(NmtCommand::Stop, 0).data[0], 0x02);
  EXPECT_EQ(nmt_frame(NmtCommand::EnterPreOperational, 0).data[0], 0x80);
  EXPECT_EQ(nmt_frame(NmtCommand::ResetNode, 0).data[0], 0x81);
  EXPECT_EQ(nmt_frame(NmtCommand::ResetCommunication, 0).data[0], 0x82);
}

TEST(CanopenSync, counter_is_optional_byte) {
  EXPECT_EQ(sync_frame(0).len, 0);
  const auto f = sync_frame(17);
  EXPECT_EQ(f.can_id, 0x080U);
  EXPECT_EQ(f.len, 1);
  EXPECT_EQ(f.data[0], 17);
}

TEST(CanopenHeartbeat, decodes_states_and_rejects_garbage) {
  EXPECT_EQ(decode_heartbeat(heartbeat_frame(1, NmtState::BootUp)), NmtState::BootUp);
  EXPECT_EQ(decode_heartbeat(heartbeat_frame(1, NmtState::Stopped)), NmtState::Stopped);
  EXPECT_EQ(decode_heartbeat(heartbeat_frame(1, NmtState::Operational)), NmtState::Operational);
  EXPECT_EQ(decode_heartbeat(heartbeat_frame(1, NmtState::PreOperational)), NmtState::PreOperational);
  auto f = heartbeat_frame(1, NmtState::Operational);
  f.data[0] |= 0x80;  // toggle bit ignored
  EXPECT_EQ(decode_heartbeat(f), NmtState::Operational);
  f.data[0] = 0x33;
  EXPECT_FALSE(decode_heartbeat(f));
  f.len = 2;
  EXPECT_FALSE(decode_heartbeat(f));
}

TEST(CanopenSdo, expedited_download_encodes_size_in_command_specifier) {
  const std::pair<std::uint8_t, std::uint8_t> cases[] = {{1, 0x2F}, {2, 0x2B}, {3, 0x27}, {4, 0x23}};
  for (const auto& [size, cs] : cases) {
    const auto f = sdo_download_request(9, {0x6060, 0, 0x0A0B0C0D, size});
    EXPECT_EQ(f.can_id, 0x609U);
    EXPECT_EQ(f.len, 8);
    EXPECT_EQ(f.data[0], cs);
    EXPECT_EQ(f.data[1], 0x60);
    EXPECT_EQ(f.data[2], 0x60);
    EXPECT_EQ(f.data[3], 0);
    const auto m = decode_sdo(f, false);
    EXPECT_EQ(m.kind, SdoKind::DownloadRequest);
    EXPECT_EQ(m.obj.size, size);
    EXPECT_EQ(m.obj.value, 0x0A0B0C0DU & (size == 4 ? 0xFFFFFFFFU : ((1U << (8 * size)) - 1U)));
  }
}

TEST(CanopenSdo, upload_request_and_expedited_response_round_trip) {
  const auto req = sdo_upload_request(2, 0x6061, 0);
  EXPECT_EQ(req.data[0], 0x40);
  const auto mreq = decode_sdo(req, false);
  EXPECT_EQ(mreq.kind, SdoKind::UploadRequest);
  EXPECT_EQ(mreq.obj.index, 0x6061);
  const auto rsp = sdo_upload_response(2, {0x6061, 0, 10, 1});
  EXPECT_EQ(rsp.can_id, 0x582U);
  EXPECT_EQ(rsp.data[0], 0x4F);
  const auto m = decode_sdo(rsp, true);
  EXPECT_EQ(m.kind, SdoKind::UploadResponse);
  EXPECT_EQ(m.obj.value, 10U);
  EXPECT_EQ(m.obj.size, 1);
  EXPECT_EQ(decode_sdo(sdo_upload_response(2, {0x1000, 0, 0x00020192, 4}), true).obj.value, 0x00020192U);
  EXPECT_EQ(decode_sdo(sdo_download_response(2, 0x6060, 0), true).kind, SdoKind::DownloadResponse);
}

TEST(CanopenSdo, abort_round_trips_and_every_code_has_text) {
  const auto f = sdo_abort(sdo_tx_id(4), 0x6060, 0, 0x06090030);
  const auto m = decode_sdo(f, true);
  EXPECT_EQ(m.kind, SdoKind::Abort);
  EXPECT_EQ(m.abort_code, 0x06090030U);
  EXPECT_EQ(m.obj.index, 0x6060);
  EXPECT_EQ(sdo_abort_text(0x06020000), "Object does not exist in the object dictionary");
  EXPECT_EQ(sdo_abort_text(0x12345678), "Unknown SDO abort code");
  std::set<std::uint32_t> seen;
  std::set<std::string_view> names;
  for (const auto& e : kSdoAborts) {
    EXPECT_TRUE(seen.insert(e.value).second) << std::hex << e.value;
    EXPECT_TRUE(names.insert(e.name).second) << e.name;
    EXPECT_FALSE(e.text.empty());
    EXPECT_EQ(decode_sdo(sdo_abort(0x580, 1, 2, e.value), true).abort_code, e.value);
  }
}

TEST(CanopenSdo, malformed_and_segmented_frames_are_not_taken_for_expedited) {
  can_frame f = sdo_download_request(1, {0x6060, 0, 1, 1});
  f.len = 7;
  EXPECT_EQ(decode_sdo(f, false).kind, SdoKind::Malformed);
  f.len = 8;
  f.data[0] = 0x21;  // segmented download initiate
  EXPECT_EQ(decode_sdo(f, false).kind, SdoKind::Unsupported);
  f.data[0] = 0x41;  // segmented upload response
  EXPECT_EQ(decode_sdo(f, true).kind, SdoKind::Unsupported);
}

TEST(CanopenEmcy, decodes_code_register_and_looks_up_text) {
  const Emcy e{0x2310, 0x03, {1, 2, 3, 4, 5}};
  const auto f = emcy_frame(6, e);
  EXPECT_EQ(f.can_id, 0x086U);
  EXPECT_EQ(f.data[0], 0x10);
  EXPECT_EQ(f.data[1], 0x23);
  const auto d = decode_emcy(f);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->code, 0x2310);
  EXPECT_EQ(d->error_register, 0x03);
  EXPECT_EQ(d->vendor[4], 5);
  EXPECT_EQ(emcy_entry(0x2310).name, "overcurrent");
  EXPECT_EQ(emcy_entry(0x0000).name, "reset");
  EXPECT_EQ(emcy_entry(0x3210).name, "dc_overvoltage");
  EXPECT_EQ(emcy_entry(0x4310).name, "drive_temperature");
  EXPECT_EQ(emcy_entry(0x8130).name, "heartbeat");
  EXPECT_EQ(emcy_entry(0x8140).name, "bus_off_recovered");
  EXPECT_EQ(emcy_entry(0x8611).name, "following_error");
  EXPECT_EQ(emcy_entry(0x8100).name, "communication");
  EXPECT_EQ(emcy_entry(0x2399).name, "current_output");  // falls back to its class
  EXPECT_EQ(emcy_entry(0x4999).name, "temperature");     // then to its group
  can_frame short_frame = f;
  short_frame.len = 4;
  EXPECT_FALSE(decode_emcy(short_frame));
  std::set<std::uint32_t> seen;
  for (const auto& x : kEmcyCodes) EXPECT_TRUE(seen.insert(x.value).second) << std::hex << x.value;
}

TEST(CanopenPdo, packs_and_unpacks_mapped_objects_little_endian_with_sign) {
  const PdoMapping m{{0x6041, 0, 16, false}, {0x6064, 0, 32, true}, {0x6078, 0, 16, true}};
  EXPECT_TRUE(m.valid());
  EXPECT_EQ(m.dlc(), 8);
  EXPECT_EQ(m.objects[1].entry(), 0x60640020U);
  const std::int64_t in[] = {0x0637, -123456, -250};
  can_frame f{};
  f.len = pack_pdo(m, in, f.data);
  EXPECT_EQ(f.len, 8);
  EXPECT_EQ(f.data[0], 0x37);
  EXPECT_EQ(f.data[1], 0x06);
  std::int64_t out[3] = {};
  ASSERT_TRUE(unpack_pdo(m, f, out));
  EXPECT_EQ(out[0], 0x0637);
  EXPECT_EQ(out[1], -123456);
  EXPECT_EQ(out[2], -250);
  f.len = 7;
  EXPECT_FALSE(unpack_pdo(m, f, out));  // too short: not processed
  const PdoMapping too_long{{0x6064, 0, 32, true}, {0x6064, 0, 32, true}, {0x6041, 0, 16, false}};
  EXPECT_FALSE(too_long.valid());
  const PdoMapping odd{{0x6041, 0, 12, false}};
  EXPECT_FALSE(odd.valid());
}

TEST(CanopenPdo, unsigned_objects_are_not_sign_extended) {
  const PdoMapping m{{0x6041, 0, 16, false}, {0x6061, 0, 8, true}};
  const std::int64_t in[] = {0xFFFF, -1};
  can_frame f{};
  f.len = pack_pdo(m, in, f.data);
  std::int64_t out[2] = {};
  ASSERT_TRUE(unpack_pdo(m, f, out));
  EXPECT_EQ(out[0], 0xFFFF);
  EXPECT_EQ(out[1], -1);
}

TEST(CanopenPdo, transmission_type_and_sync_start_select_cycles) {
  // Every SYNC.
  for (std::uint8_t c = 1; c <= 240; ++c) EXPECT_TRUE(tpdo_due(1, 0, c));
  // Every 4th SYNC starting at counter 3: 3, 7, 11, ...
  std::vector<int> due;
  for (std::uint8_t c = 1; c <= 12; ++c) if (tpdo_due(4, 3, c)) due.push_back(c);
  EXPECT_EQ(due, (std::vector<int>{3, 7, 11}));
  // No sync start: multiples of n.
  due.clear();
  for (std::uint8_t c = 1; c <= 12; ++c) if (tpdo_due(4, 0, c)) due.push_back(c);
  EXPECT_EQ(due, (std::vector<int>{4, 8, 12}));
  EXPECT_FALSE(tpdo_due(0, 0, 1));    // acyclic
  EXPECT_FALSE(tpdo_due(254, 0, 1));  // event driven
}
