// daemon/pendant_server.* over real Unix sockets against an in-process ControlCycle and the
// demo plant stepping at 1 kHz (pendant_test_rig.hpp): the grammar of pendant_protocol.hpp,
// bad input, many and stuck clients, peer-credential checks, the enabling keepalive,
// waypoints and playback, identification, recorder forwarding.
#include "pendant_test_rig.hpp"

#include <gtest/gtest.h>

#include <thread>
#include <grp.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <cmath>
#include <fstream>

namespace ff::daemon {
namespace {

using testing::LineClient;
using testing::ServerRig;
using testing::error_code;
using testing::json;
using namespace std::chrono_literals;

// The status the cycle publishes after everything sent before this call: the cycle takes a
// command at its next step, so the answer is the first status at least two cycles newer than
// the one current now (a slow rig, loaded or sanitized, publishes later, not wrongly).
json status_of(LineClient& c) {
  json s = c.cmd("status");
  EXPECT_EQ(s["ok"], true) << s.dump();
  const auto first = s.value("cycle", std::uint64_t{0});
  const auto end = std::chrono::steady_clock::now() + 10s;
  while (s.value("cycle", std::uint64_t{0}) < first + 2 && std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(1ms);
    s = c.cmd("status");
  }
  return s;
}

// timeout_ms is the time the mode change needs at 1 kHz; the wait allows 10 times that plus
// 5 s (a hang detector: a loaded machine or a sanitizer build steps the rig's cycle slower).
bool wait_mode(LineClient& c, const std::string& mode, int timeout_ms) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(10 * timeout_ms + 5000);
  while (std::chrono::steady_clock::now() < end) {
    // status_of: a status the cycle published after the request that changes the mode (an
    // older one can still show the mode being left).
    if (status_of(c)["mode"] == mode) return true;
    std::this_thread::sleep_for(5ms);
  }
  return false;
}

void enable_hold(LineClient& c) {
  const json r = c.cmd("mode", {{"mode", "hold"}});
  ASSERT_EQ(r["ok"], true) << r.dump();
  // The drives take a few cycles to reach Operation enabled, and teach waits for the gravity
  // check's verdict (daemon/gravity_check.hpp).
  const auto end = std::chrono::steady_clock::now() + 10s;
  for (bool ready = false; !ready && std::chrono::steady_clock::now() < end; std::this_thread::sleep_for(5ms)) {
    const json s = c.cmd("status");
    ready = s["mode"] == "hold" && s["gravity"]["verdict"] != "pending";
    for (const json& d : s["drives"]) ready = ready && d["enabled"] == true;
  }
}

// Asks for teach as ffctl teach does: with the enabling device held, again while the gravity
// check settles or probes (daemon/gravity_check.hpp: the probe moves the arm for 2 s on the
// first request after enable; the same hang allowance as wait_mode).
json teach(LineClient& c) {
  const auto end = std::chrono::steady_clock::now() + 25s;
  for (;;) {
    const json e = c.cmd("enable");
    if (e["ok"] != true) return e;
    const json r = c.cmd("mode", {{"mode", "teach"}});
    const std::string msg = r.contains("error") ? r["error"].value("message", "") : "";
    if (!teach_retry_reason(msg) || std::chrono::steady_clock::now() > end) return r;
    std::this_thread::sleep_for(20ms);
  }
}

TEST(PendantServer, status_has_the_documented_keys) {
  ServerRig rig;
  LineClient c(rig.pendant);
  const json s = status_of(c);
  for (const char* k : {"mode", "fault_causes", "fault_latched", "k", "speed_scale", "enabling", "trajectory", "gravity", "drives", "rt",
                        "recorder", "server", "cycle", "t_ns", "age_ms", "waypoints", "wrench", "contact"})
    EXPECT_TRUE(s.contains(k)) << k;
  // The flange wrench (issue 11): three-vectors with their band, and the condition number.
  for (const char* k : {"F_N", "M_Nm", "F_band_N", "M_band_Nm"}) {
    ASSERT_TRUE(s["wrench"][k].is_array()) << k;
    EXPECT_EQ(s["wrench"][k].size(), 3u) << k;
  }
  EXPECT_EQ(s["wrench"]["point"], "flange");
  EXPECT_TRUE(s["wrench"].contains("condition"));
  EXPECT_TRUE(s["contact"].is_null());  // no detection yet
  EXPECT_EQ(s["mode"], "disabled");
  ASSERT_EQ(s["drives"].size(), 6u);
  for (const char* k : {"joint", "name", "node", "state", "q_rad", "dq_rad_s", "current_A", "current_model_A", "temp_C",
                        "tau_cmd_Nm", "tau_ext_est_Nm", "tau_ext_band_Nm", "fresh", "locked", "enabled", "drive_fault", "flags", "static_friction", "limits"})
    EXPECT_TRUE(s["drives"][0].contains(k)) << k;
  EXPECT_EQ(s["drives"][0]["joint"], 1);
  EXPECT_EQ(s["drives"][0]["name"], "J1");
  EXPECT_NEAR(s["drives"][1]["q_rad"].get<double>(), 0.3, 0.01);
  EXPECT_TRUE(s["drives"][0]["limits"].contains("q_min_rad"));
  EXPECT_TRUE(s["rt"].contains("overruns"));
  EXPECT_EQ(s["recorder"]["recording"], false);
}

TEST(PendantServer, version_and_string_ids_are_echoed) {
  ServerRig rig;
  LineClient c(rig.status);
  const json r = c.request({{"id", "abc"}, {"cmd", "version"}});
  EXPECT_EQ(r["id"], "abc");
  EXPECT_EQ(r["ok"], true);
  EXPECT_EQ(r["protocol"], protocol::kVersion);
  EXPECT_EQ(r["joints"], 6);
}

TEST(PendantServer, bad_input_gets_an_error_and_the_connection_survives) {
  ServerRig rig;
  LineClient c(rig.pendant);
  c.send_raw("this is not json\n");
  json r = json::parse(*c.line());
  EXPECT_EQ(r["ok"], false);
  EXPECT_TRUE(r["id"].is_null());
  EXPECT_EQ(error_code(r), "parse_error");
  c.send_raw("[1,2,3]\n");
  EXPECT_EQ(error_code(json::parse(*c.line())), "parse_error");
  c.send_raw(R"({"cmd":"status"})" "\n");
  EXPECT_EQ(error_code(json::parse(*c.line())), "bad_argument");  // no id
  c.send_raw(R"({"id":[1],"cmd":"status"})" "\n");
  EXPECT_EQ(error_code(json::parse(*c.line())), "bad_argument");  // id of the wrong type
  EXPECT_EQ(error_code(c.cmd("frobnicate")), "unknown_command");
  EXPECT_EQ(error_code(c.request({{"id", 99}, {"cmd", 5}})), "bad_argument");
  EXPECT_EQ(error_code(c.cmd("mode", {{"mode", 3}})), "bad_argument");
  EXPECT_EQ(error_code(c.cmd("mode", {{"mode", "fly"}})), "bad_argument");
  EXPECT_EQ(error_code(c.cmd("mode")), "bad_argument");
  EXPECT_EQ(error_code(c.cmd("set", {{"k", "high"}})), "bad_argument");
  EXPECT_EQ(error_code(c.cmd("set", {{"k", 0.9}, {"speed_scale", 0.5}})), "bad_argument");
  EXPECT_EQ(error_code(c.cmd("set", {{"lock", {{"joint", 9}, {"locked", true}}}})), "bad_argument");
  EXPECT_EQ(error_code(c.cmd("status", {{"verbose", true}})), "bad_argument");  // unknown key
  EXPECT_EQ(error_code(c.cmd("subscribe", {{"rate_hz", 1000}})), "bad_argument");
  EXPECT_EQ(error_code(c.cmd("identify", {{"experiment", "steps"}, {"joints", {0}}})), "bad_argument");
  c.send_raw("{\"id\":1,\"cmd\":\"status\"\n");  // truncated object
  EXPECT_EQ(error_code(json::parse(*c.line())), "parse_error");
  c.send_raw(std::string("{\"id\":\"\xff\xfe\",\"cmd\":\"status\"}\n"));  // invalid UTF-8
  EXPECT_EQ(error_code(json::parse(*c.line())), "parse_error");
  EXPECT_EQ(status_of(c)["mode"], "disabled");
}

TEST(PendantServer, hostile_input_never_takes_the_server_down) {
  ServerRig rig;
  LineClient c(rig.pendant);
  std::string deep(2000, '[');
  deep += std::string(2000, ']');
  c.send_raw(deep + "\n");
  EXPECT_EQ(error_code(json::parse(*c.line())), "parse_error");
  const char with_nul[] = "{\"id\":1,\"cmd\":\"sta\0tus\"}\n";
  c.send_raw(std::string(with_nul, sizeof with_nul - 1));
  EXPECT_FALSE(json::parse(*c.line())["ok"].get<bool>());
  c.send_raw(R"({"id":1e999,"cmd":"set","k":1e999})" "\n");
  EXPECT_FALSE(json::parse(*c.line())["ok"].get<bool>());
  c.send_raw(R"({"id":2,"cmd":"set","static_friction":{"joint":"all","method":7}})" "\n");
  EXPECT_EQ(error_code(json::parse(*c.line())), "bad_argument");
  c.send_raw(R"({"id":3,"cmd":"identify","experiment":"chirp","joints":[1,1]})" "\n");
  EXPECT_EQ(error_code(json::parse(*c.line())), "bad_argument");
  c.send_raw(R"({"id":4,"cmd":"waypoint","action":"save","file":""})" "\n");
  EXPECT_EQ(error_code(json::parse(*c.line())), "bad_argument");
  // Many requests in one write, more than may be in flight through the cycle.
  std::string burst;
  for (int i = 0; i < 200; ++i) burst += json{{"id", 1000 + i}, {"cmd", i % 2 ? "version" : "reset"}}.dump() + "\n";
  c.send_raw(burst);
  int replies = 0;
  while (replies < 200) {
    auto l = c.line(2000);
    ASSERT_TRUE(l.has_value()) << replies;
    ++replies;
  }
  for (int i = 0; i < 100; ++i) c.send_raw("\n\r\n");  // empty lines are ignored
  EXPECT_EQ(c.cmd("version")["ok"], true);
  // Abrupt disconnects mid-line and mid-request.
  for (int i = 0; i < 20; ++i) {
    LineClient d(rig.pendant);
    d.send_raw(i % 2 ? R"({"id":1,"cmd":"mode","mode":"hold"})" "\n" : R"({"id":1,"cmd":)");
  }
  EXPECT_EQ(c.cmd("version")["ok"], true);
}

TEST(PendantServer, oversized_line_is_discarded_and_the_connection_kept) {
  ServerRig rig;
  LineClient c(rig.pendant);
  // 10 kB without a newline in several writes, then the rest of the line.
  const std::string big(5000, 'x');
  c.send_raw(R"({"id":1,"cmd":"status","pad":")" + big);
  c.send_raw(big);
  c.send_raw("\"}\n");
  json r = json::parse(*c.line());
  EXPECT_EQ(error_code(r), "line_too_long");
  EXPECT_FALSE(c.line(100).has_value()) << "exactly one reply per oversized line";
  // A line of exactly kMaxLineBytes is accepted.
  std::string ok = R"({"id":2,"cmd":"version","x":")";
  ok += std::string(protocol::kMaxLineBytes - ok.size() - 2, 'y') + "\"}";
  ASSERT_EQ(ok.size(), protocol::kMaxLineBytes);
  c.send_raw(ok + "\n");
  EXPECT_EQ(error_code(json::parse(*c.line())), "bad_argument");  // unknown key x, but parsed
  c.send_raw(ok + "\r\n");  // the '\r' does not count
  EXPECT_EQ(error_code(json::parse(*c.line())), "bad_argument");
  c.send_raw(ok + "z\n");  // one byte too many
  EXPECT_EQ(error_code(json::parse(*c.line())), "line_too_long");
  EXPECT_EQ(status_of(c)["ok"], true);
}

TEST(PendantServer, fifty_clients_at_once) {
  ServerRig rig;
  std::vector<std::unique_ptr<LineClient>> cs;
  for (int i = 0; i < 50; ++i) cs.push_back(std::make_unique<LineClient>(i % 2 ? rig.pendant : rig.status));
  for (int i = 0; i < 50; ++i) cs[i]->send_raw(json{{"id", i}, {"cmd", "status"}}.dump() + "\n");
  for (int i = 0; i < 50; ++i) {
    const json r = cs[i]->reply_for(i);
    EXPECT_EQ(r["ok"], true) << i;
  }
  EXPECT_EQ(rig.server->counters().clients, 50u);
}

TEST(PendantServer, a_stuck_subscriber_delays_neither_other_clients_nor_the_cycle) {
  ServerRig rig;
  LineClient stuck(rig.status);
  stuck.send_raw(R"({"id":1,"cmd":"subscribe","rate_hz":100})" "\n");  // and never reads again
  LineClient other(rig.pendant);
  const std::uint64_t steps0 = rig.steps.load();
  std::vector<double> rtt_ms;
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < 3s) {
    const auto a = std::chrono::steady_clock::now();
    const json r = other.cmd("version");
    rtt_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count());
    ASSERT_EQ(r["ok"], true);
    std::this_thread::sleep_for(5ms);
  }
  // A server blocked on the stuck client would answer nothing more: every round trip of the
  // 3 s was answered (ASSERT above). The figures are printed, not asserted (a loaded or
  // sanitized build is slower, not wrong).
  std::sort(rtt_ms.begin(), rtt_ms.end());
  std::printf("%zu round trips, p99 %.1f ms, worst %.1f ms\n", rtt_ms.size(), rtt_ms[rtt_ms.size() * 99 / 100], rtt_ms.back());
  EXPECT_GE(rtt_ms.size(), 10u);
  // The cycle ran on and kept publishing: the server dropped the stuck client's telemetry lines
  // instead of blocking the cycle's publication (a blocked cycle would stop stepping).
  const std::uint64_t steps_during = rig.steps.load() - steps0;
  std::printf("%llu cycles in the 3 s\n", static_cast<unsigned long long>(steps_during));
  EXPECT_GT(steps_during, 100u);
  EXPECT_GT(rig.server->counters().telemetry_lines_dropped, 0u);
  // A round trip through the cycle still works too.
  EXPECT_EQ(other.cmd("set", {{"k", 0.8}})["ok"], true);
}

TEST(PendantServer, a_client_that_never_reads_its_replies_is_dropped_alone) {
  ServerRig rig;
  LineClient greedy(rig.pendant);
  std::string burst;
  for (int i = 0; i < 400; ++i) burst += json{{"id", i}, {"cmd", "status"}}.dump() + "\n";
  LineClient other(rig.status);
  // ~1 MB of status replies: beyond the socket buffer plus max_output_bytes.
  for (int k = 0; k < 3 && rig.server->counters().dropped_clients == 0; ++k) {
    try {
      greedy.send_raw(burst);
    } catch (const std::exception&) {
      break;  // already dropped
    }
    std::this_thread::sleep_for(50ms);
  }
  for (int i = 0; i < 500 && rig.server->counters().dropped_clients == 0; ++i) std::this_thread::sleep_for(10ms);
  EXPECT_EQ(rig.server->counters().dropped_clients, 1u);
  EXPECT_EQ(other.cmd("version")["ok"], true);
}

// A flood of requests (any local user may write to the status socket) must not starve the
// pendant: the server handles a bounded number of requests per client and round, so a
// request arriving after a flood is answered before most of the flood. Order is read from
// the replies' "served" (the server's count of handled requests).
TEST(PendantServer, a_flood_on_the_status_socket_does_not_starve_the_pendant) {
  ServerRig rig;
  constexpr int kFlooders = 8, kBurst = 80;  // 80 replies (~220 KB) stay below max_output_bytes
  std::vector<std::unique_ptr<LineClient>> flooders;
  for (int f = 0; f < kFlooders; ++f) flooders.push_back(std::make_unique<LineClient>(rig.status));
  LineClient pendant(rig.pendant);
  ASSERT_EQ(pendant.cmd("version")["ok"], true);  // connected and served once
  // Each flooder reads its replies as they come.
  std::vector<std::vector<std::uint64_t>> served(kFlooders);
  std::vector<std::thread> readers;
  for (int f = 0; f < kFlooders; ++f)
    readers.emplace_back([&, f] {
      for (int i = 0; i < kBurst; ++i) {
        const auto l = flooders[f]->line(10000);
        if (!l) return;
        const std::size_t at = l->find("\"served\":");
        if (at != std::string::npos && l->find("\"ok\":true") != std::string::npos)
          served[f].push_back(std::strtoull(l->c_str() + at + 9, nullptr, 10));
      }
    });
  std::string burst;
  for (int i = 0; i < kBurst; ++i) burst += json{{"id", i}, {"cmd", "status"}}.dump() + "\n";
  for (auto& f : flooders) f->send_raw(burst);
  const json mine = pendant.cmd("status");
  for (auto& t : readers) t.join();
  ASSERT_EQ(mine["ok"], true);
  const auto my_turn = mine["served"].get<std::uint64_t>();
  std::size_t later = 0, total = 0;
  for (const auto& v : served) {
    total += v.size();
    later += static_cast<std::size_t>(std::count_if(v.begin(), v.end(), [&](std::uint64_t s) { return s > my_turn; }));
  }
  std::printf("flood: %zu of %zu requests handled after the pendant's\n", later, total);
  EXPECT_EQ(total, static_cast<std::size_t>(kFlooders * kBurst));  // the flood is served too, nothing lost
  EXPECT_GT(later, total / 2);
}

TEST(PendantServer, clients_beyond_the_limit_are_turned_away_with_busy) {
  PendantConfig cfg;
  cfg.max_status_clients = 3;
  ServerRig rig(cfg);
  LineClient a(rig.status), b(rig.status), c(rig.status);
  EXPECT_EQ(a.cmd("version")["ok"], true);
  LineClient d(rig.status);
  auto l = d.line(1000);
  ASSERT_TRUE(l.has_value());
  EXPECT_EQ(error_code(json::parse(*l)), "busy");
  EXPECT_FALSE(d.line(200).has_value());  // closed
  EXPECT_EQ(c.cmd("version")["ok"], true);
}

// Review hole 9: a full status.sock must not lock the operator out of estop. Each socket
// has its own limit; the pendant's refusal names the socket and the limit.
TEST(PendantServer, a_full_status_socket_leaves_estop_and_mode_changes_on_the_pendant_socket) {
  PendantConfig cfg;
  cfg.max_status_clients = 6;
  ServerRig rig(cfg);
  std::vector<std::unique_ptr<LineClient>> idle;
  for (int i = 0; i < 10; ++i) idle.push_back(std::make_unique<LineClient>(rig.status));  // 4 beyond the limit
  // The ones beyond the limit were turned away with a reason.
  LineClient late(rig.status);
  const auto refusal = late.line(2000);
  ASSERT_TRUE(refusal.has_value());
  const json r = json::parse(*refusal);
  EXPECT_EQ(error_code(r), "busy");
  EXPECT_NE(r["error"]["message"].get<std::string>().find("too many clients on " + rig.status), std::string::npos) << r.dump();
  // The pendant socket is not affected: mode change, estop, reset all answered ok.
  LineClient pendant(rig.pendant);
  EXPECT_EQ(pendant.cmd("mode", {{"mode", "hold"}})["ok"], true);
  EXPECT_EQ(pendant.cmd("estop")["ok"], true);
  EXPECT_TRUE(wait_mode(pendant, "fault", 2000));
  EXPECT_EQ(pendant.cmd("reset")["ok"], true);
  const json st = status_of(pendant);
  EXPECT_EQ(st["server"]["status_clients"], 6) << st["server"].dump();
  EXPECT_GE(st["server"]["refused_connections"].get<int>(), 5) << st["server"].dump();
}

// Review hole 9: an idle read-only client gives its slot back; a subscriber is not idle.
TEST(PendantServer, idle_read_only_clients_are_dropped_and_subscribers_kept) {
  PendantConfig cfg;
  cfg.idle_timeout = std::chrono::milliseconds(300);
  cfg.max_status_clients = 2;
  ServerRig rig(cfg);
  LineClient idle(rig.status), sub(rig.status);
  ASSERT_EQ(sub.cmd("subscribe", {{"rate_hz", 5}})["ok"], true);
  // The idle one is closed by the server (EOF), the subscriber keeps getting telemetry.
  bool closed = false;
  for (int i = 0; i < 50 && !closed; ++i) {
    pollfd p{idle.fd(), POLLIN, 0};
    if (poll(&p, 1, 100) > 0) {
      char b[256];
      closed = ::recv(idle.fd(), b, sizeof b, MSG_DONTWAIT) == 0;
    }
  }
  EXPECT_TRUE(closed);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(sub.line(2000).has_value());
  // Its slot is free again: a new client gets in (the limit is 2).
  LineClient again(rig.status);
  EXPECT_EQ(again.cmd("version")["ok"], true);
  EXPECT_GE(rig.server->counters().idle_timeouts, 1u);
}

TEST(PendantServer, the_status_socket_serves_read_only_commands_only) {
  ServerRig rig;
  LineClient c(rig.status);
  EXPECT_EQ(c.cmd("waypoint", {{"action", "list"}})["ok"], true);
  EXPECT_EQ(c.cmd("events")["ok"], true);
  for (const char* cmd : {"enable", "release", "reset", "estop", "play"})
    EXPECT_EQ(error_code(c.cmd(cmd)), "permission_denied") << cmd;
  EXPECT_EQ(error_code(c.cmd("waypoint", {{"action", "add"}})), "permission_denied");
}

TEST(PendantServer, subscription_pushes_telemetry_at_the_requested_rate) {
  ServerRig rig;
  LineClient c(rig.status);
  ASSERT_EQ(c.cmd("subscribe", {{"rate_hz", 50}})["ok"], true);
  int lines = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < 1s) {
    auto l = c.line(100);
    if (!l) continue;
    const json j = json::parse(*l);
    if (j.value("event", "") == "telemetry") {
      ++lines;
      EXPECT_TRUE(j.contains("drives"));
    }
  }
  EXPECT_GE(lines, 40);
  EXPECT_LE(lines, 60);
  EXPECT_EQ(c.cmd("unsubscribe")["ok"], true);
}

// Runs `body` in a child as uid/gid 65534 (nobody) with the given supplementary groups and
// returns its exit status. The child uses only raw syscalls (we are multi-threaded).
int as_nobody(const std::vector<gid_t>& groups, int (*body)(const char*, const char*), const ServerRig& rig) {
  const pid_t pid = fork();
  if (pid == 0) {
    if (setgroups(groups.size(), groups.data()) != 0 || setresgid(65534, 65534, 65534) != 0 ||
        setresuid(65534, 65534, 65534) != 0)
      _exit(100);
    _exit(body(rig.pendant.c_str(), rig.status.c_str()));
  }
  int st = 0;
  waitpid(pid, &st, 0);
  return WIFEXITED(st) ? WEXITSTATUS(st) : 200;
}

int raw_connect(const char* path) {
  const int fd = socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::strncpy(a.sun_path, path, sizeof a.sun_path - 1);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    const int e = errno;
    close(fd);
    errno = e;
    return -1;
  }
  return fd;
}

// Sends one line and checks the reply contains `expect`.
bool raw_ask(int fd, const char* req, const char* expect) {
  if (write(fd, req, strlen(req)) < 0) return false;
  static char buf[65536];
  std::size_t n = 0;
  while (n < sizeof buf - 1) {
    const ssize_t r = read(fd, buf + n, sizeof buf - 1 - n);
    if (r <= 0) return false;
    n += static_cast<size_t>(r);
    buf[n] = 0;
    if (memchr(buf, '\n', n)) break;
  }
  return strstr(buf, expect) != nullptr;
}

int nobody_body(const char* pendant, const char* status) {
  if (raw_connect(pendant) >= 0 || errno != EACCES) return 1;  // 0660 root:4242
  const int fd = raw_connect(status);
  if (fd < 0) return 2;
  if (!raw_ask(fd, "{\"id\":1,\"cmd\":\"status\"}\n", "\"ok\":true")) return 3;
  if (!raw_ask(fd, "{\"id\":2,\"cmd\":\"mode\",\"mode\":\"hold\"}\n", "permission_denied")) return 4;
  if (!raw_ask(fd, "{\"id\":3,\"cmd\":\"estop\"}\n", "permission_denied")) return 5;  // not on the status socket
  return 0;
}

// The pendant socket made world-writable by mistake: the peer check still holds.
int nobody_on_pendant_body(const char* pendant, const char*) {
  const int fd = raw_connect(pendant);
  if (fd < 0) return 1;
  if (!raw_ask(fd, "{\"id\":1,\"cmd\":\"mode\",\"mode\":\"hold\"}\n", "permission_denied")) return 2;
  if (!raw_ask(fd, "{\"id\":2,\"cmd\":\"waypoint\",\"action\":\"list\"}\n", "\"ok\":true")) return 3;
  if (!raw_ask(fd, "{\"id\":3,\"cmd\":\"estop\"}\n", "\"ok\":true")) return 4;  // a stop is always allowed
  return 0;
}

int member_body(const char* pendant, const char*) {
  const int fd = raw_connect(pendant);
  if (fd < 0) return 1;
  if (!raw_ask(fd, "{\"id\":1,\"cmd\":\"set\",\"k\":0.85}\n", "\"ok\":true")) return 2;
  return 0;
}

TEST(PendantServer, non_members_may_read_but_not_control) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root to switch uid";
  ServerRig rig;
  EXPECT_EQ(as_nobody({}, nobody_body, rig), 0);
  EXPECT_GE(rig.server->counters().permission_refusals, 2u);
  LineClient c(rig.pendant);
  EXPECT_EQ(status_of(c)["mode"], "disabled");  // nobody's mode request had no effect
  ASSERT_EQ(chmod(rig.pendant.c_str(), 0666), 0);
  EXPECT_EQ(as_nobody({}, nobody_on_pendant_body, rig), 0);
  EXPECT_TRUE(wait_mode(c, "fault", 500));  // nobody's estop did stop
}

TEST(PendantServer, sockets_have_the_documented_owner_and_mode) {
  ServerRig rig;
  struct stat p {}, s {};
  ASSERT_EQ(stat(rig.pendant.c_str(), &p), 0);
  ASSERT_EQ(stat(rig.status.c_str(), &s), 0);
  EXPECT_TRUE(S_ISSOCK(p.st_mode));
  EXPECT_EQ(p.st_mode & 07777, 0660u);
  EXPECT_EQ(p.st_gid, ServerRig::kControlGid);
  EXPECT_EQ(s.st_mode & 07777, 0666u);
}

TEST(PendantServer, members_of_the_control_group_may_control) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root to switch uid";
  ServerRig rig;
  EXPECT_EQ(as_nobody({ServerRig::kControlGid}, member_body, rig), 0);
  LineClient c(rig.pendant);
  EXPECT_NEAR(status_of(c)["k"].get<double>(), 0.85, 1e-12);
}

TEST(PendantServer, a_stalled_cycle_gets_busy_and_never_executes_the_command_late) {
  ServerRig rig;
  LineClient c(rig.pendant);
  rig.paused = true;
  const auto t0 = std::chrono::steady_clock::now();
  const json r = c.cmd("mode", {{"mode", "hold"}});
  const auto waited = std::chrono::steady_clock::now() - t0;
  EXPECT_EQ(error_code(r), "busy") << r.dump();
  EXPECT_GE(waited, 200ms);
  EXPECT_LT(waited, 1s);
  EXPECT_EQ(c.cmd("version")["ok"], true);  // the server itself stays responsive
  rig.paused = false;
  std::this_thread::sleep_for(50ms);
  EXPECT_EQ(c.cmd("status")["mode"], "disabled");
  EXPECT_EQ(c.cmd("mode", {{"mode", "hold"}})["ok"], true);
}

TEST(PendantServer, estop_then_reset_through_the_socket) {
  ServerRig rig;
  LineClient c(rig.pendant);
  enable_hold(c);
  EXPECT_EQ(c.cmd("estop")["ok"], true);
  ASSERT_TRUE(wait_mode(c, "fault", 500));
  json s = status_of(c);
  EXPECT_EQ(s["fault_latched"], json::array({"estop"}));
  const json refused = c.cmd("mode", {{"mode", "hold"}});
  EXPECT_EQ(error_code(refused), "refused");
  EXPECT_FALSE(refused["error"]["message"].get<std::string>().empty());
  EXPECT_EQ(c.cmd("reset")["ok"], true);
  EXPECT_EQ(status_of(c)["mode"], "disabled");
  const json ev = c.cmd("events", {{"n", 20}});
  bool saw_fault = false;
  for (const json& e : ev["events"]) saw_fault |= e["kind"] == "fault";
  EXPECT_TRUE(saw_fault) << ev.dump();
}

TEST(PendantServer, enabling_keepalive_holds_teach_and_its_loss_falls_back_to_hold) {
  ServerRig rig;
  LineClient c(rig.pendant);
  enable_hold(c);
  EXPECT_EQ(error_code(c.cmd("mode", {{"mode", "teach"}})), "refused");  // no keepalive yet
  ASSERT_EQ(teach(c)["ok"], true);
  // 500 ms of keepalives at 50 Hz. The 200 ms timeout is wall-clock time by design, and a
  // starved test thread can miss it for real; the test asserts what must follow from the gaps
  // that actually happened (and says so when the machine made a gap too long to tell).
  // A keepalive arrives between its send and its reply, so two arrivals are at most (this
  // reply - the previous send) apart.
  auto sent = std::chrono::steady_clock::now();
  auto longest_gap = sent - sent;
  for (int i = 0; i < 25; ++i) {
    std::this_thread::sleep_for(20ms);
    const auto previous = sent;
    sent = std::chrono::steady_clock::now();
    ASSERT_EQ(c.cmd("enable")["ok"], true);
    longest_gap = std::max(longest_gap, std::chrono::steady_clock::now() - previous);
  }
  const bool gaps_short = longest_gap < 190ms;
  std::printf("longest keepalive gap %.1f ms\n", std::chrono::duration<double, std::milli>(longest_gap).count());
  // Keepalives stop: teach for the 200 ms timeout, then hold.
  const json s = status_of(c);
  if (gaps_short && std::chrono::steady_clock::now() - sent < 190ms) {
    EXPECT_EQ(s["mode"], "teach");
    EXPECT_EQ(s["enabling"]["held"], true);
  }
  std::this_thread::sleep_for(120ms);
  const json s120 = status_of(c);
  if (gaps_short && std::chrono::steady_clock::now() - sent < 190ms) {
    EXPECT_EQ(s120["mode"], "teach");
  }
  ASSERT_TRUE(wait_mode(c, "hold", 500));
  // Never early: the last keepalive reached the server after `sent`, and the timeout runs from
  // its arrival (less one 1 ms cycle of quantisation).
  EXPECT_GE(std::chrono::steady_clock::now() - sent, 199ms);

  // A second pendant cannot take the device while the first holds it.
  ASSERT_EQ(c.cmd("enable")["ok"], true);
  LineClient other(rig.pendant);
  EXPECT_EQ(error_code(other.cmd("enable")), "refused");
  // Explicit release works.
  EXPECT_EQ(c.cmd("release")["ok"], true);
  EXPECT_EQ(other.cmd("enable")["ok"], true);
}

TEST(PendantServer, a_disconnecting_pendant_releases_the_enabling_device_at_once) {
  ServerRig rig;
  LineClient obs(rig.status);
  {
    LineClient c(rig.pendant);
    enable_hold(c);
    ASSERT_EQ(teach(c)["ok"], true);
    ASSERT_EQ(c.cmd("enable")["ok"], true);
    c.close();
  }
  ASSERT_TRUE(wait_mode(obs, "hold", 500));
  // Released because the socket closed, not by the 200 ms keepalive timeout: the cycle's
  // keepalive_lost event never came (the reason, not the time, tells the two apart).
  // The server drains the cycle's events on its own schedule: wait for the transition's event.
  json ev;
  bool released = false, timed_out = false;
  for (const auto end = std::chrono::steady_clock::now() + 10s; !released && std::chrono::steady_clock::now() < end;) {
    ev = obs.cmd("events", {{"n", 50}});
    ASSERT_EQ(ev["ok"], true) << ev.dump();
    for (const json& e : ev["events"]) {
      timed_out |= e["kind"] == "keepalive_lost";
      released |= e["kind"] == "mode_changed" && e.value("reason", "").find("enabling device released") != std::string::npos;
    }
    if (!released) std::this_thread::sleep_for(5ms);
  }
  EXPECT_FALSE(timed_out) << ev.dump();
  EXPECT_TRUE(released) << ev.dump();
}

TEST(PendantServer, waypoint_add_list_save_load_and_play_reach_the_end_pose) {
  ServerRig rig;
  LineClient c(rig.pendant);
  EXPECT_EQ(error_code(c.cmd("play")), "refused");  // no waypoints
  enable_hold(c);
  json a = c.cmd("waypoint", {{"action", "add"}});
  ASSERT_EQ(a["ok"], true) << a.dump();
  EXPECT_EQ(a["index"], 1);
  const json l = c.cmd("waypoint", {{"action", "list"}});
  ASSERT_EQ(l["waypoints"].size(), 1u);
  std::vector<double> q0 = l["waypoints"][0]["q_rad"].get<std::vector<double>>();
  ASSERT_EQ(q0.size(), 6u);
  EXPECT_NEAR(q0[1], 0.3, 0.01);
  // Save, and the name is confined to the waypoint directory.
  EXPECT_EQ(c.cmd("waypoint", {{"action", "save"}, {"file", "home"}})["ok"], true);
  EXPECT_TRUE(std::filesystem::exists(rig.waypoints + "/home.json"));
  EXPECT_EQ(error_code(c.cmd("waypoint", {{"action", "save"}, {"file", "../escape"}})), "bad_argument");
  EXPECT_EQ(error_code(c.cmd("waypoint", {{"action", "load"}, {"file", "/etc/passwd"}})), "bad_argument");
  EXPECT_EQ(error_code(c.cmd("waypoint", {{"action", "load"}, {"file", "missing"}})), "refused");
  // A path through a second pose, written as a file (nobody moves the arm by hand here).
  std::vector<double> q1 = q0;
  q1[0] += 0.2;
  q1[3] -= 0.3;
  {
    std::ofstream f(rig.waypoints + "/two.json");
    f << json{{"waypoints", {q1, q0, q1}}}.dump();
  }
  ASSERT_EQ(c.cmd("waypoint", {{"action", "load"}, {"file", "two"}})["ok"], true);
  EXPECT_EQ(c.cmd("waypoint", {{"action", "list"}})["waypoints"].size(), 3u);
  const json p = c.cmd("play", {{"speed_scale", 1.0}});
  ASSERT_EQ(p["ok"], true) << p.dump();
  const double T = p["duration_s"].get<double>();
  EXPECT_GT(T, 0.5);
  EXPECT_LT(T, 10.0);
  EXPECT_EQ(status_of(c)["mode"], "playback");
  ASSERT_TRUE(wait_mode(c, "hold", static_cast<int>(T * 1000) + 1000));
  std::this_thread::sleep_for(300ms);
  const json s = status_of(c);
  for (int j = 0; j < 6; ++j) EXPECT_NEAR(s["drives"][j]["q_rad"].get<double>(), q1[j], 0.01) << "joint " << j + 1;
  // The previous trajectory comes back retired when the next play replaces it (no leak
  // visible here, but the path must be replayable).
  ASSERT_EQ(c.cmd("waypoint", {{"action", "load"}, {"file", "home"}})["ok"], true);
  ASSERT_EQ(c.cmd("play", {{"speed_scale", 0.5}})["ok"], true);
  ASSERT_TRUE(wait_mode(c, "hold", 10000));
  EXPECT_EQ(c.cmd("waypoint", {{"action", "clear"}})["count"], 0);
}

TEST(PendantServer, identify_runs_an_experiment_inside_the_limits_and_returns_to_hold) {
  ServerRig rig;
  LineClient c(rig.pendant);
  EXPECT_EQ(error_code(c.cmd("identify", {{"experiment", "steps"}, {"joints", {1}}})), "refused");  // not in hold
  enable_hold(c);
  EXPECT_EQ(error_code(c.cmd("identify", {{"experiment", "steps"}, {"joints", {1}}, {"speeds_rad_s", {100.0}}})),
            "bad_argument");
  EXPECT_EQ(error_code(c.cmd("identify", {{"experiment", "wobble"}, {"joints", {1}}})), "bad_argument");
  const json r = c.cmd("identify", {{"experiment", "steps"}, {"joints", {1, 4}}, {"range_rad", 0.1}, {"speeds_rad_s", {0.2}},
                                    {"accel_rad_s2", 2.0}});
  ASSERT_EQ(r["ok"], true) << r.dump();
  EXPECT_EQ(status_of(c)["mode"], "identify");
  ASSERT_TRUE(wait_mode(c, "hold", static_cast<int>(r["duration_s"].get<double>() * 1000) + 2000));
  const json s = status_of(c);
  EXPECT_NEAR(s["drives"][0]["q_rad"].get<double>(), 0.0, 0.02);  // steps end where they started
  EXPECT_NEAR(s["drives"][1]["q_rad"].get<double>(), 0.3, 0.02);  // others held
  const json sine = c.cmd("identify", {{"experiment", "sine"}, {"joints", {6}}, {"amplitude_rad", 0.1},
                                       {"omega_rad_s", 3.0}, {"duration_s", 0.5}});
  ASSERT_EQ(sine["ok"], true) << sine.dump();
  ASSERT_TRUE(wait_mode(c, "hold", 3000));
  const json chirp = c.cmd("identify", {{"experiment", "chirp"}, {"joints", {5}}, {"amplitude_rad", 0.05},
                                        {"duration_s", 0.5}});
  ASSERT_EQ(chirp["ok"], true) << chirp.dump();
  ASSERT_TRUE(wait_mode(c, "hold", 3000));
}

TEST(PendantServer, set_parameters_reach_the_cycle) {
  ServerRig rig;
  LineClient c(rig.pendant);
  EXPECT_EQ(c.cmd("set", {{"k", 0.7}})["ok"], true);
  EXPECT_EQ(c.cmd("set", {{"speed_scale", 0.5}})["ok"], true);
  EXPECT_EQ(c.cmd("set", {{"static_friction", {{"joint", 2}, {"method", "dither"}}}})["ok"], true);
  EXPECT_EQ(c.cmd("set", {{"static_friction", {{"joint", "all"}, {"method", "sign"}}}})["ok"], true);
  EXPECT_EQ(c.cmd("set", {{"lock", {{"joint", 3}, {"locked", true}}}})["ok"], true);
  EXPECT_EQ(error_code(c.cmd("set", {{"k", 1.5}})), "refused");  // the cycle's range check
  std::this_thread::sleep_for(10ms);
  const json s = status_of(c);
  EXPECT_NEAR(s["k"].get<double>(), 0.7, 1e-12);
  EXPECT_NEAR(s["speed_scale"].get<double>(), 0.5, 1e-12);
  EXPECT_EQ(s["drives"][1]["static_friction"], "sign");
  EXPECT_EQ(s["drives"][2]["locked"], true);
}

TEST(PendantServer, record_is_forwarded_to_the_recorder) {
  ServerRig rig;
  LineClient c(rig.pendant);
  const json r = c.cmd("record", {{"action", "start"}});
  ASSERT_EQ(r["ok"], true);
  EXPECT_EQ(r["path"], "/tmp/fake-1.csv");
  EXPECT_EQ(error_code(c.cmd("record", {{"action", "start"}})), "refused");
  EXPECT_EQ(status_of(c)["recorder"]["recording"], true);
  EXPECT_EQ(c.cmd("record", {{"action", "stop"}})["ok"], true);
  EXPECT_EQ(error_code(c.cmd("record", {{"action", "pause"}})), "bad_argument");
}

TEST(PendantServer, refuses_to_start_where_a_daemon_listens_and_replaces_stale_sockets) {
  ServerRig rig;
  PendantConfig cfg;
  cfg.pendant_socket = rig.pendant;
  cfg.status_socket = rig.dir + "/other-status.sock";
  PendantServer second(*rig.cycle, *rig.model, nullptr, cfg);
  std::string err;
  EXPECT_FALSE(second.start(&err));
  EXPECT_NE(err.find("another daemon is listening"), std::string::npos) << err;
  // A stale socket file (nobody listening) is replaced.
  const std::string stale = rig.dir + "/stale.sock";
  {
    const int fd = socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, stale.c_str(), sizeof a.sun_path - 1);
    ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    close(fd);
  }
  rig.server->stop();  // one producer of commands at a time
  PendantConfig cfg2;
  cfg2.pendant_socket = stale;
  cfg2.status_socket = rig.dir + "/s2.sock";
  PendantServer third(*rig.cycle, *rig.model, nullptr, cfg2);
  ASSERT_TRUE(third.start(&err)) << err;
  LineClient c(stale);
  EXPECT_EQ(c.cmd("version")["ok"], true);
  third.stop();
  EXPECT_FALSE(std::filesystem::exists(stale));
}

}  // namespace
}  // namespace ff::daemon
