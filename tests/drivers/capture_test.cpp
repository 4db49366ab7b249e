#include "drivers/capture.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <fstream>
#include <iterator>
#include <cctype>

using namespace ff::drivers;

namespace {
std::string tmp(const char* ext) {
  return std::string("/tmp/ff-capture-") + std::to_string(getpid()) + ext;
}
std::vector<std::uint8_t> slurp(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}
can_frame fr(canid_t id, std::initializer_list<std::uint8_t> d) {
  can_frame f{};
  f.can_id = id;
  f.len = static_cast<std::uint8_t>(d.size());
  std::size_t i = 0;
  for (auto b : d) f.data[i++] = b;
  return f;
}
}  // namespace

TEST(Capture, pcap_has_linktype_227_and_big_endian_can_id) {
  const auto path = tmp(".pcap");
  std::string err;
  auto cap = Capture::open(path, err);
  ASSERT_TRUE(cap) << err;
  const auto i = cap->add_interface("vcan0");
  EXPECT_TRUE(cap->tap(fr(0x123, {0xDE, 0xAD, 0xBE, 0xEF}), i, Direction::Rx));
  EXPECT_TRUE(cap->tap(fr(0x1ABCDEF0 | CAN_EFF_FLAG, {}), i, Direction::Tx));
  ASSERT_TRUE(cap->close(err)) << err;
  const auto b = slurp(path);
  ASSERT_EQ(b.size(), 24U + 2 * 32U);
  std::uint32_t magic = 0, link = 0;
  std::memcpy(&magic, b.data(), 4);
  std::memcpy(&link, b.data() + 20, 4);
  EXPECT_EQ(magic, 0xA1B2C3D4U);
  EXPECT_EQ(link, 227U);
  const std::uint8_t* r = b.data() + 24;
  std::uint32_t incl = 0;
  std::memcpy(&incl, r + 8, 4);
  EXPECT_EQ(incl, 16U);
  EXPECT_EQ(r[16], 0x00);  // 0x00000123 big-endian
  EXPECT_EQ(r[17], 0x00);
  EXPECT_EQ(r[18], 0x01);
  EXPECT_EQ(r[19], 0x23);
  EXPECT_EQ(r[20], 4);
  EXPECT_EQ(r[24], 0xDE);
  const std::uint8_t* r2 = r + 32;
  EXPECT_EQ(r2[16], 0x9A);  // EFF flag (bit 31) set, big-endian
  EXPECT_EQ(r2[19], 0xF0);
  std::remove(path.c_str());
}

TEST(Capture, candump_log_lines) {
  const auto path = tmp(".log");
  std::string err;
  auto cap = Capture::open(path, err);
  ASSERT_TRUE(cap) << err;
  const auto i = cap->add_interface("vcan0");
  (void)cap->tap(fr(0x123, {0xDE, 0xAD, 0xBE, 0xEF}), i, Direction::Rx);
  (void)cap->tap(fr(0x080, {}), i, Direction::Tx);
  (void)cap->tap(fr(0x12345678 | CAN_EFF_FLAG, {0x01}), i, Direction::Tx);
  can_frame rtr = fr(0x701 | CAN_RTR_FLAG, {});
  (void)cap->tap(rtr, i, Direction::Tx);
  ASSERT_TRUE(cap->close(err)) << err;
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  ASSERT_EQ(lines.size(), 4U);
  // "(SSSSSSSSSS.UUUUUU) vcan0 FRAME": 10 digits, '.', 6 digits (no std::regex: g++ 12
  // warns inside it under the sanitizers).
  const char* want[] = {"123#DEADBEEF", "080#", "12345678#01", "701#R"};
  for (std::size_t k = 0; k < 4; ++k) {
    const std::string& l = lines[k];
    ASSERT_GT(l.size(), 26U) << l;
    EXPECT_EQ(l[0], '(');
    EXPECT_EQ(l[11], '.');
    EXPECT_EQ(l[18], ')');
    for (std::size_t c : {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 13, 14, 15, 16, 17}) EXPECT_TRUE(std::isdigit(static_cast<unsigned char>(l[c]))) << l;
    EXPECT_EQ(l.substr(19), std::string(" vcan0 ") + want[k]);
  }
  std::remove(path.c_str());
}

TEST(Capture, capturing_bus_taps_both_directions) {
  const auto path = tmp("-bus.log");
  std::string err;
  auto cap = Capture::open(path, err);
  ASSERT_TRUE(cap) << err;
  const std::string name = "sim:cap-" + std::to_string(getpid());
  auto a = make_capturing_bus(open_bus(name, {}, err), *cap);
  auto b = open_bus(name, {}, err);
  ASSERT_TRUE(a && b) << err;
  ASSERT_EQ(b->send(fr(0x181, {1, 2})), SendStatus::Ok);
  can_frame f{};
  ASSERT_EQ(a->receive(f, Clock::now() + std::chrono::seconds(1)), RecvStatus::Ok);
  ASSERT_EQ(a->send(fr(0x201, {3})), SendStatus::Ok);
  ASSERT_TRUE(cap->close(err)) << err;
  EXPECT_EQ(cap->written(), 2U);
  std::ifstream in(path);
  std::string l1, l2;
  std::getline(in, l1);
  std::getline(in, l2);
  EXPECT_NE(l1.find(name + " 181#0102"), std::string::npos) << l1;
  EXPECT_NE(l2.find(name + " 201#03"), std::string::npos) << l2;
  (void)unlink_sim_bus(name, err);
  std::remove(path.c_str());
}

TEST(Capture, rejects_unknown_extensions) {
  std::string err;
  EXPECT_FALSE(Capture::open("/tmp/x.txt", err));
  EXPECT_NE(err.find(".pcap"), std::string::npos);
}
