// Process-level tests: ffsim (the demo plant) + forcefreed on a sim: bus, driven through
// ffctl and ffsim ctl exactly as an operator and a test bench would. Mode transitions
// (allowed and refused), the enabling keepalive, fault entry and reset, drive EMCYs in the
// event stream, the socket
// protocol (invalid input, many clients, permission refusals), recorder completeness, and
// hand guiding at process level.
//
// The fault budgets are relaxed (--max-missed 200, --overrun-budget 1000) because CTest runs
// these next to other tests on shared machines without PREEMPT_RT; the data-lost fault is
// still provoked and checked.
#include "log/log_v1.hpp"
#include "process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <memory>
#include <thread>

namespace ff::hil {
namespace {

using namespace std::chrono_literals;
using json = nlohmann::json;

const std::string kSrc = FF_SOURCE_DIR;

class Rig {
 public:
  Rig() {
    ::chmod(dir.path().c_str(), 0755);  // the permission test connects as another user
    bus = "sim:hil" + std::to_string(::getpid()) + "-" + std::to_string(counter()++);
    std::vector<std::string> sim = {FFSIM_EXE, "--plant", kSrc + "/config/plants/demo.yaml", "--bus", bus, "--ctl", dir.path() + "/ffsim.sock"};
    if (::geteuid() == 0) sim.insert(sim.begin(), {"/usr/bin/chrt", "-f", "70"});
    ffsim = std::make_unique<Process>(sim);
    if (!ffsim->wait_for("ffsim: ready")) throw std::runtime_error("ffsim did not start: " + ffsim->output());
    daemon = std::make_unique<Process>(std::vector<std::string>{
        FORCEFREED_EXE, "--config", kSrc + "/config/robots/industrial-6kg-1400mm.yaml", "--bus", bus, "--socket",
        dir.path() + "/pendant.sock", "--log-dir", dir.path() + "/logs", "--no-rt", "--max-missed", "200",
        "--overrun-budget", "1000"});
    if (!daemon->wait_for("forcefreed: ready")) throw std::runtime_error("forcefreed did not start: " + daemon->output());
  }
  ~Rig() {
    daemon->stop();
    ffsim->stop();
  }
  RunResult ffctl(std::vector<std::string> args) {
    args.insert(args.begin(), {FFCTL_EXE, "--socket", dir.path() + "/pendant.sock"});
    return run(args);
  }
  json status() {
    const RunResult r = ffctl({"--json", "status"});
    return json::parse(r.out, nullptr, false);
  }
  RunResult sim(std::vector<std::string> args) {
    args.insert(args.begin(), {FFSIM_EXE, "ctl", "--ctl", dir.path() + "/ffsim.sock"});
    return run(args);
  }
  bool wait_mode(const std::string& mode, std::chrono::milliseconds timeout = 5s) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      const json s = status();
      if (s.is_object() && s.value("mode", "") == mode) return true;
      std::this_thread::sleep_for(20ms);
    }
    return false;
  }
  // The cycle's events other than overruns (for failure messages).
  std::string events() {
    const json e = json::parse(ffctl({"--json", "events", "256"}).out, nullptr, false);
    std::string out;
    if (e.is_object() && e.contains("events"))
      for (const auto& x : e["events"])
        if (x.value("kind", "") != "overrun") out += x.dump() + "\n";
    return out;
  }
  double q_deg(int joint) {
    const json s = status();
    return s["drives"][joint - 1]["q_rad"].get<double>() * 180.0 / M_PI;
  }

  TempDir dir;
  std::string bus;
  std::unique_ptr<Process> ffsim, daemon;

 private:
  static int& counter() {
    static int c = 0;
    return c;
  }
};

// A raw client: one request line, one reply line.
std::string raw_request(const std::string& socket, const std::string& line) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::snprintf(a.sun_path, sizeof a.sun_path, "%s", socket.c_str());
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return "connect failed";
  }
  const std::string msg = line + "\n";
  if (::write(fd, msg.data(), msg.size()) != static_cast<ssize_t>(msg.size())) {
    ::close(fd);
    return "write failed";
  }
  std::string reply;
  char c = 0;
  timeval tv{3, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  while (::read(fd, &c, 1) == 1 && c != '\n') reply += c;
  ::close(fd);
  return reply;
}

TEST(Hil, starts_disabled_refuses_teach_and_enters_hold_on_request) {
  Rig rig;
  EXPECT_EQ(rig.status().value("mode", ""), "disabled");
  const RunResult teach = rig.ffctl({"mode", "teach"});
  EXPECT_EQ(teach.rc, 3) << teach.out << teach.err;
  EXPECT_NE((teach.out + teach.err).find("enable first"), std::string::npos);
  const RunResult hold = rig.ffctl({"mode", "hold"});
  EXPECT_EQ(hold.rc, 0) << hold.out << hold.err;
  EXPECT_TRUE(rig.wait_mode("hold"));
  // Every drive enabled and the arm where it was.
  std::this_thread::sleep_for(500ms);
  const json s = rig.status();
  for (const auto& d : s["drives"]) EXPECT_TRUE(d["enabled"].get<bool>()) << d.dump();
  EXPECT_NEAR(rig.q_deg(2), 0.0, 0.5);
  // Teach without the enabling device is refused, with a reason.
  const RunResult t2 = rig.ffctl({"mode", "teach"});
  EXPECT_EQ(t2.rc, 3);
  EXPECT_NE((t2.out + t2.err).find("enabling"), std::string::npos) << t2.out << t2.err;
  EXPECT_EQ(rig.ffctl({"mode", "disabled"}).rc, 0);
  EXPECT_TRUE(rig.wait_mode("disabled"));
}

TEST(Hil, teach_lasts_while_the_enabling_keepalive_does_and_falls_back_to_hold) {
  Rig rig;
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  std::this_thread::sleep_for(300ms);
  // ffctl teach holds the keepalive at 50 Hz; SIGINT releases it.
  Process teach({FFCTL_EXE, "--socket", rig.dir.path() + "/pendant.sock", "teach"});
  ASSERT_TRUE(rig.wait_mode("teach")) << teach.output();
  std::this_thread::sleep_for(1s);
  EXPECT_EQ(rig.status().value("mode", ""), "teach") << rig.events();
  // A vanished pendant (SIGKILL: no release message) ends teach within the 200 ms timeout.
  ::kill(teach.pid(), SIGKILL);
  EXPECT_TRUE(rig.wait_mode("hold", 2s));
}

TEST(Hil, a_silent_drive_faults_and_reset_waits_until_it_is_back) {
  Rig rig;
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  ASSERT_EQ(rig.sim({"silent", "3", "on"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("fault"));
  const json s = rig.status();
  EXPECT_NE(s.dump().find("data_lost"), std::string::npos) << s.dump();
  EXPECT_EQ(rig.ffctl({"reset"}).rc, 3);  // the cause is still there
  ASSERT_EQ(rig.sim({"silent", "3", "off"}).rc, 0);
  std::this_thread::sleep_for(300ms);
  RunResult reset = rig.ffctl({"reset"});
  EXPECT_EQ(reset.rc, 0) << reset.out << reset.err;
  EXPECT_TRUE(rig.wait_mode("disabled"));  // never back to torque by itself
}

// ffsim's drive sends the EMCY and goes to Fault; the daemon must show the code and its
// meaning, not only "drive".
TEST(Hil, an_injected_emcy_faults_and_events_show_its_code_text_and_node) {
  Rig rig;
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  std::this_thread::sleep_for(300ms);
  const RunResult inject = rig.sim({"emcy", "3", "0x2310"});
  ASSERT_EQ(inject.rc, 0) << inject.out << inject.err;
  ASSERT_TRUE(rig.wait_mode("fault")) << rig.events();
  std::this_thread::sleep_for(100ms);  // the server drains the cycle's events every <= 20 ms
  const RunResult r = rig.ffctl({"--json", "events", "256"});
  ASSERT_EQ(r.rc, 0) << r.err;
  const json ev = json::parse(r.out, nullptr, false);
  ASSERT_TRUE(ev.is_object() && ev.contains("events")) << r.out;
  const json* emcy = nullptr;
  const json* fault = nullptr;
  for (const json& e : ev["events"]) {
    if (e.value("kind", "") == "drive_event" && e.contains("drive") && e["drive"].value("event", "") == "emcy" &&
        e["drive"].value("code", 0) == 0x2310 && !emcy)
      emcy = &e;
    if (e.value("kind", "") == "fault" && !fault) fault = &e;
  }
  ASSERT_NE(emcy, nullptr) << rig.events();
  const json& d = (*emcy)["drive"];
  EXPECT_EQ(d.value("code_hex", ""), "0x2310");
  EXPECT_EQ(d.value("text", ""), "Continuous over current");
  EXPECT_EQ(d.value("node", 0), 3);
  EXPECT_EQ(d["joint"], 3);
  EXPECT_EQ(d.value("error_register", 0) & 0x03, 0x03);  // generic + current
  EXPECT_EQ((*emcy)["joint"], 3);
  EXPECT_GT(emcy->value("t_ns", 0ll), 0);
  EXPECT_NE(emcy->value("reason", "").find("0x2310 Continuous over current"), std::string::npos) << emcy->dump();
  // ffsim sends the EMCY before the Fault statusword, so the fault entry carries it.
  ASSERT_NE(fault, nullptr) << rig.events();
  ASSERT_TRUE(fault->contains("drive")) << fault->dump();
  EXPECT_EQ((*fault)["drive"].value("code", 0), 0x2310);
  EXPECT_NE(fault->value("reason", "").find("EMCY: 0x2310"), std::string::npos) << fault->dump();
  // The fault record in status keeps the EMCY after the events have scrolled by.
  const json st = rig.status();
  ASSERT_TRUE(st["fault_emcy"].is_object()) << st.dump();
  EXPECT_EQ(st["fault_emcy"].value("code", 0), 0x2310);
  // The operator's view: the text lines of ffctl events name it too.
  const RunResult text = rig.ffctl({"events"});
  EXPECT_NE(text.out.find("EMCY: 0x2310 Continuous over current"), std::string::npos) << text.out;
  // The daemon logged it to the journal.
  EXPECT_TRUE(rig.daemon->wait_for("0x2310 Continuous over current", 2s)) << rig.daemon->output();
  // Reset clears the drive fault (CiA 402 fault reset) and the record.
  const RunResult reset = rig.ffctl({"reset"});
  EXPECT_EQ(reset.rc, 0) << reset.out << reset.err;
  EXPECT_TRUE(rig.wait_mode("disabled"));
  EXPECT_TRUE(rig.status()["fault_emcy"].is_null());
}

TEST(Hil, estop_is_a_fault_that_reset_clears_to_disabled) {
  Rig rig;
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  EXPECT_EQ(rig.ffctl({"estop"}).rc, 0);
  EXPECT_TRUE(rig.wait_mode("fault"));
  EXPECT_EQ(rig.ffctl({"mode", "hold"}).rc, 3);
  EXPECT_EQ(rig.ffctl({"reset"}).rc, 0);
  EXPECT_TRUE(rig.wait_mode("disabled"));
}

TEST(Hil, protocol_errors_get_error_replies_and_the_daemon_serves_many_clients) {
  Rig rig;
  const std::string sock = rig.dir.path() + "/pendant.sock";
  const json bad = json::parse(raw_request(sock, "{not json"), nullptr, false);
  ASSERT_TRUE(bad.is_object());
  EXPECT_FALSE(bad.value("ok", true));
  EXPECT_EQ(bad["error"]["code"], "parse_error");
  const json unknown = json::parse(raw_request(sock, R"({"id":7,"cmd":"fly"})"), nullptr, false);
  EXPECT_EQ(unknown["id"], 7);
  EXPECT_EQ(unknown["error"]["code"], "unknown_command");
  const json wrong = json::parse(raw_request(sock, R"({"id":8,"cmd":"set","k":"high"})"), nullptr, false);
  EXPECT_EQ(wrong["error"]["code"], "bad_argument");
  const json big = json::parse(raw_request(sock, std::string(10000, 'x')), nullptr, false);
  EXPECT_EQ(big["error"]["code"], "line_too_long");
  // 20 clients at once, all answered.
  std::vector<std::thread> clients;
  std::atomic<int> ok{0};
  for (int i = 0; i < 20; ++i)
    clients.emplace_back([&] {
      if (rig.ffctl({"--json", "status"}).rc == 0) ++ok;
    });
  for (auto& t : clients) t.join();
  EXPECT_EQ(ok.load(), 20);
  EXPECT_TRUE(rig.daemon->running());
}

TEST(Hil, commands_that_move_the_arm_need_the_group_whatever_the_socket) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to run a client as another user (setpriv)";
  if (::access("/usr/bin/setpriv", X_OK) != 0) GTEST_SKIP() << "setpriv (util-linux) not installed";
  Rig rig;
  auto as_nobody = [&](std::vector<std::string> args) {
    std::vector<std::string> a = {"/usr/bin/setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", FFCTL_EXE,
                                  "--socket", rig.dir.path() + "/status.sock"};
    a.insert(a.end(), args.begin(), args.end());
    return run(a);
  };
  const RunResult st = as_nobody({"status"});
  EXPECT_EQ(st.rc, 0) << st.out << st.err;
  const RunResult mv = as_nobody({"mode", "hold"});
  EXPECT_NE(mv.rc, 0);
  EXPECT_NE((mv.out + mv.err).find("permission"), std::string::npos) << mv.out << mv.err;
  EXPECT_EQ(rig.status().value("mode", ""), "disabled");
}

TEST(Hil, the_recorder_logs_every_cycle) {
  Rig rig;
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  const RunResult start = rig.ffctl({"record", "start"});
  ASSERT_EQ(start.rc, 0) << start.err;
  std::this_thread::sleep_for(3s);
  const RunResult stop = rig.ffctl({"record", "stop"});
  ASSERT_EQ(stop.rc, 0) << stop.err;
  const std::string path = stop.out.substr(stop.out.find('/'), stop.out.find(".csv") + 4 - stop.out.find('/'));
  const log::Log l = log::read_log_v1(path);
  ASSERT_GT(l.rows, 2000u);
  EXPECT_EQ(l.joints, 6);
  // No cycle missing: the cycle counter runs without gaps from the first row to the last.
  EXPECT_EQ(static_cast<std::size_t>(l.seq.back() - l.seq.front() + 1), l.rows);
  std::printf("recorded %zu cycles in 3 s, seq %lld..%lld, no gaps\n", l.rows, static_cast<long long>(l.seq.front()),
              static_cast<long long>(l.seq.back()));
}

TEST(Hil, a_hand_moves_the_arm_in_teach_and_not_in_hold) {
  Rig rig;
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  std::this_thread::sleep_for(300ms);
  const double j1_0 = rig.q_deg(1), j2_0 = rig.q_deg(2);
  ASSERT_EQ(rig.sim({"hand", "--offset", "0.3,0.2,-0.1", "--stiffness", "400", "--damping", "80", "--max-force", "60"}).rc, 0);
  std::this_thread::sleep_for(1500ms);
  const double hold_moved = std::max(std::abs(rig.q_deg(1) - j1_0), std::abs(rig.q_deg(2) - j2_0));
  Process teach({FFCTL_EXE, "--socket", rig.dir.path() + "/pendant.sock", "teach"});
  ASSERT_TRUE(rig.wait_mode("teach")) << teach.output() << rig.events();
  std::this_thread::sleep_for(2500ms);
  const double teach_moved = std::max(std::abs(rig.q_deg(1) - j1_0), std::abs(rig.q_deg(2) - j2_0));
  ::kill(teach.pid(), SIGINT);
  EXPECT_TRUE(rig.wait_mode("hold")) << rig.events() << teach.output();
  std::printf("hand pulling with <= 60 N: hold moved %.2f deg, teach moved %.2f deg (J1/J2, max)\n", hold_moved, teach_moved);
  EXPECT_LT(hold_moved, 0.5);
  EXPECT_GT(teach_moved, 1.0);
}

}  // namespace
}  // namespace ff::hil
