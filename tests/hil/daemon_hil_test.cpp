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
#include "config/robot_loader.hpp"
#include "log/log_v1.hpp"
#include "model/kinematics.hpp"
#include "process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <sys/mount.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <thread>

namespace ff::hil {
namespace {

using namespace std::chrono_literals;
using json = nlohmann::json;

const std::string kSrc = FF_SOURCE_DIR;

struct RigOptions {
  bool sim_first = true;                    // false: the daemon starts without drives on the bus
  std::vector<std::string> daemon_args;     // appended to forcefreed's arguments
  std::vector<std::string> daemon_prefix;   // e.g. a shell that sets the environment
  std::function<void(const std::string& dir)> before_daemon;  // e.g. mount a small tmpfs
  std::string robot = kSrc + "/config/robots/industrial-6kg-1400mm.yaml";  // forcefreed --config
  std::vector<std::string> sim_args;        // appended to ffsim's arguments (e.g. --initial-deg)
};

class Rig {
 public:
  explicit Rig(RigOptions o = {}) : sim_args_(o.sim_args) {
    ::chmod(dir.path().c_str(), 0755);  // the permission test connects as another user
    bus = "sim:hil" + std::to_string(::getpid()) + "-" + std::to_string(counter()++);
    if (o.sim_first) start_sim();
    if (o.before_daemon) o.before_daemon(dir.path());
    std::vector<std::string> d = o.daemon_prefix;
    for (const std::string& a : {std::string(FORCEFREED_EXE), std::string("--config"), o.robot,
                                 std::string("--bus"), bus, std::string("--socket"), dir.path() + "/pendant.sock", std::string("--log-dir"),
                                 dir.path() + "/logs", std::string("--no-rt"), std::string("--max-missed"), std::string("200"),
                                 std::string("--overrun-budget"), std::string("1000")})
      d.push_back(a);
    d.insert(d.end(), o.daemon_args.begin(), o.daemon_args.end());
    daemon_argv_ = d;
    daemon = std::make_unique<Process>(d);
    if (o.sim_first && !daemon->wait_for("forcefreed: ready")) throw std::runtime_error("forcefreed did not start: " + daemon->output());
  }
  // forcefreed again with the same arguments (after a kill: same sockets, same bus).
  void restart_daemon() {
    daemon->stop();
    daemon = std::make_unique<Process>(daemon_argv_);
    if (!daemon->wait_for("forcefreed: ready")) throw std::runtime_error("forcefreed did not restart: " + daemon->output());
  }
  ~Rig() {
    daemon->stop();
    if (ffsim) ffsim->stop();
  }
  // ffsim on this rig's bus (again, after a kill: same bus name, same ctl socket).
  void start_sim() {
    std::vector<std::string> sim = {FFSIM_EXE, "--plant", kSrc + "/config/plants/demo.yaml", "--bus", bus, "--ctl", dir.path() + "/ffsim.sock"};
    sim.insert(sim.end(), sim_args_.begin(), sim_args_.end());
    if (::geteuid() == 0) sim.insert(sim.begin(), {"/usr/bin/chrt", "-f", "70"});
    ffsim = std::make_unique<Process>(sim);
    if (!ffsim->wait_for("ffsim: ready")) throw std::runtime_error("ffsim did not start: " + ffsim->output());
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
  bool wait_mode(const std::string& mode, std::chrono::milliseconds timeout = 15s) {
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
  std::vector<std::string> sim_args_, daemon_argv_;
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
  // Status names the holder of the enabling device by process, pid and uid (issue 12).
  const json peer = rig.status()["enabling"].value("peer", json());
  ASSERT_TRUE(peer.is_object()) << rig.status()["enabling"].dump();
  EXPECT_EQ(peer.value("pid", 0), teach.pid());
  EXPECT_EQ(peer.value("name", ""), "ffctl");
  const RunResult text = rig.ffctl({"status"});
  EXPECT_NE(text.out.find("held by ffctl (pid " + std::to_string(teach.pid())), std::string::npos) << text.out;
  // Events carry the wall-clock time: "YYYY-MM-DD HH:MM:SS.mmm" first.
  const RunResult ev = rig.ffctl({"events", "1"});
  EXPECT_TRUE(ev.out.size() > 24 && ev.out[4] == '-' && ev.out[10] == ' ' && ev.out[13] == ':' && ev.out[19] == '.') << ev.out;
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
  // The estimates (issue 11): tau_ext_est{j}_Nm and the flange wrench, every row.
  ASSERT_TRUE(l.has_tau_ext_est());
  ASSERT_TRUE(l.has_wrench_est());
  EXPECT_EQ(l.tau_ext_est_Nm.size(), 6u);
  EXPECT_EQ(l.wrench_est.size(), 6u);
  EXPECT_EQ(l.wrench_est[0].size(), l.rows);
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
  // The hand lets go for the gravity probe before teach (a pull would read as a wrong model:
  // the next test), then takes the arm again in teach.
  ASSERT_EQ(rig.sim({"release"}).rc, 0);
  std::this_thread::sleep_for(300ms);
  Process teach({FFCTL_EXE, "--socket", rig.dir.path() + "/pendant.sock", "teach"});
  ASSERT_TRUE(rig.wait_mode("teach")) << teach.output() << rig.events();
  const double j1_t = rig.q_deg(1), j2_t = rig.q_deg(2);
  ASSERT_EQ(rig.sim({"hand", "--offset", "0.3,0.2,-0.1", "--stiffness", "400", "--damping", "80", "--max-force", "60"}).rc, 0);
  std::this_thread::sleep_for(2500ms);
  const double teach_moved = std::max(std::abs(rig.q_deg(1) - j1_t), std::abs(rig.q_deg(2) - j2_t));
  ::kill(teach.pid(), SIGINT);
  EXPECT_TRUE(rig.wait_mode("hold")) << rig.events() << teach.output();
  std::printf("hand pulling with <= 60 N: hold moved %.2f deg, teach moved %.2f deg (J1/J2, max)\n", hold_moved, teach_moved);
  EXPECT_LT(hold_moved, 0.5);
  EXPECT_GT(teach_moved, 1.0);
}

// The gravity probe (daemon/gravity_check.hpp, GC2) weighs the arm with a 1 deg motion before
// the first teach: a hand pulling meanwhile reads as a wrong model, so teach is refused with
// the numbers and "let go"; once the hand lets go, the next teach probes again and teaches.
TEST(Hil, a_hand_pulling_during_the_gravity_probe_refuses_teach_until_it_lets_go) {
  Rig rig;
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  std::this_thread::sleep_for(300ms);
  ASSERT_EQ(rig.sim({"hand", "--offset", "0.3,0.2,-0.1", "--stiffness", "400", "--damping", "80", "--max-force", "60"}).rc, 0);
  std::this_thread::sleep_for(500ms);
  const RunResult refused = rig.ffctl({"teach"});
  EXPECT_EQ(refused.rc, 3) << refused.out << refused.err;
  EXPECT_NE(refused.err.find("gravity probe"), std::string::npos) << refused.err;
  EXPECT_NE(refused.err.find("or let go of the arm"), std::string::npos) << refused.err;
  EXPECT_EQ(rig.status().value("mode", ""), "hold");
  ASSERT_EQ(rig.sim({"release"}).rc, 0);
  std::this_thread::sleep_for(300ms);
  Process teach({FFCTL_EXE, "--socket", rig.dir.path() + "/pendant.sock", "teach"});
  ASSERT_TRUE(rig.wait_mode("teach")) << teach.output() << rig.events();
  EXPECT_EQ(rig.status()["gravity"].value("verdict", ""), "consistent") << rig.status()["gravity"].dump();
  ::kill(teach.pid(), SIGINT);
  EXPECT_TRUE(rig.wait_mode("hold")) << rig.events() << teach.output();
}

// Review hole 7: drive power comes up after the PC. The daemon must not exit: it waits,
// says so in status, keeps the torque off, and comes up (disabled) when the drives appear.
TEST(Hil, drives_powered_after_the_daemon_are_waited_for_and_come_up_disabled) {
  RigOptions o;
  o.sim_first = false;
  o.daemon_args = {"--drive-retry-ms", "300"};
  Rig rig(o);
  ASSERT_TRUE(rig.daemon->wait_for("waiting for drives", 10s)) << rig.daemon->output();
  json s;
  for (int i = 0; i < 100; ++i) {  // the sockets listen while the daemon waits
    s = rig.status();
    if (s.is_object()) break;
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_TRUE(s.is_object()) << rig.daemon->output();
  EXPECT_EQ(s.value("mode", ""), "starting") << s.dump();
  EXPECT_EQ(s.value("drives_note", ""), "waiting for drives: joints 1-6 not answering") << s.dump();
  const RunResult text = rig.ffctl({"status"});
  EXPECT_EQ(text.rc, 0);
  EXPECT_NE(text.out.find("waiting for drives: joints 1-6 not answering"), std::string::npos) << text.out;
  const RunResult hold = rig.ffctl({"mode", "hold"});
  EXPECT_EQ(hold.rc, 3) << hold.out << hold.err;
  EXPECT_NE(hold.err.find("waiting for drives"), std::string::npos) << hold.err;
  std::this_thread::sleep_for(1s);  // a few retries: still running, never gave up
  ASSERT_TRUE(rig.daemon->running()) << rig.daemon->output();
  rig.start_sim();  // drive power on
  ASSERT_TRUE(rig.daemon->wait_for("forcefreed: ready", 20s)) << rig.daemon->output();
  ASSERT_TRUE(rig.wait_mode("disabled"));
  s = rig.status();
  EXPECT_TRUE(s["drives_note"].is_null()) << s.dump();
  for (const auto& d : s["drives"]) EXPECT_FALSE(d["enabled"].get<bool>()) << d.dump();  // no torque by itself
  EXPECT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  EXPECT_TRUE(rig.wait_mode("hold"));
}

// Review hole 8: nothing created the waypoints folder, so `waypoint save` failed.
TEST(Hil, waypoint_save_works_on_a_fresh_state_folder) {
  Rig rig;
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  std::this_thread::sleep_for(200ms);
  ASSERT_EQ(rig.ffctl({"waypoint", "add"}).rc, 0);
  const RunResult save = rig.ffctl({"waypoint", "save", "wp1"});
  EXPECT_EQ(save.rc, 0) << save.out << save.err;
  EXPECT_TRUE(std::filesystem::is_regular_file(rig.dir.path() + "/waypoints/wp1.json")) << save.out << save.err;
  EXPECT_EQ(rig.ffctl({"waypoint", "load", "wp1"}).rc, 0);
}

// Review hole 9: 128 idle connections to status.sock locked root out of estop. Now each
// socket has its own limit; estop on pendant.sock succeeds, and a status client beyond the
// limit is told why instead of "connection closed".
TEST(Hil, idle_connections_to_the_status_socket_cannot_lock_the_operator_out_of_estop) {
  Rig rig;
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  std::vector<int> fds;
  for (int i = 0; i < 140; ++i) {
    const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", (rig.dir.path() + "/status.sock").c_str());
    if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) fds.push_back(fd);
    else ::close(fd);
  }
  std::this_thread::sleep_for(300ms);  // the server has accepted (or turned away) them all
  const RunResult estop = rig.ffctl({"estop"});
  EXPECT_EQ(estop.rc, 0) << estop.out << estop.err;
  EXPECT_TRUE(rig.wait_mode("fault"));
  const RunResult full = run({FFCTL_EXE, "--socket", rig.dir.path() + "/status.sock", "status"});
  EXPECT_NE(full.rc, 0);
  EXPECT_NE(full.err.find("too many clients on " + rig.dir.path() + "/status.sock"), std::string::npos) << full.err;
  EXPECT_EQ(full.err.find("connection closed"), std::string::npos) << full.err;
  for (int fd : fds) ::close(fd);
  EXPECT_EQ(rig.ffctl({"reset"}).rc, 0);
}

// Review hole 11: a full disk lost recorder data silently. On a 1 MiB tmpfs the recording
// fails loudly: status, an event, a journal line, rows that stop; record start is refused
// until there is space again.
TEST(Hil, a_full_disk_fails_the_recording_loudly_and_start_waits_for_space) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to mount a small tmpfs";
  bool mounted = false;
  std::string logs;
  RigOptions o;
  o.daemon_args = {"--recorder-min-free-kb", "256"};
  o.before_daemon = [&](const std::string& dir) {
    logs = dir + "/logs";
    std::filesystem::create_directories(logs);
    mounted = ::mount("tmpfs", logs.c_str(), "tmpfs", 0, "size=1m,mode=0755") == 0;
  };
  std::unique_ptr<Rig> rig;
  try {
    rig = std::make_unique<Rig>(o);
  } catch (...) {
    if (mounted) ::umount(logs.c_str());
    throw;
  }
  struct Unmount {
    std::string path;
    bool on;
    ~Unmount() {
      if (on) ::umount2(path.c_str(), MNT_DETACH);
    }
  } unmount{logs, mounted};
  if (!mounted) GTEST_SKIP() << "mount tmpfs failed: " << std::strerror(errno);
  const RunResult start = rig->ffctl({"record", "start"});
  ASSERT_EQ(start.rc, 0) << start.out << start.err;
  json rec;
  for (int i = 0; i < 300; ++i) {  // about 300 bytes a cycle: 1 MiB lasts a few seconds
    rec = rig->status()["recorder"];
    if (rec.value("failed", false)) break;
    std::this_thread::sleep_for(100ms);
  }
  ASSERT_TRUE(rec.value("failed", false)) << rec.dump();
  EXPECT_FALSE(rec.value("recording", true));
  EXPECT_NE(rec.value("error", "").find("No space left on device"), std::string::npos) << rec.dump();
  const auto rows = rec.value("rows", 0ull);
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(rig->status()["recorder"].value("rows", 0ull), rows);  // rows stop counting
  EXPECT_TRUE(rig->daemon->wait_for("recorder: FAILED", 2s)) << rig->daemon->output();
  const json ev = json::parse(rig->ffctl({"--json", "events", "256"}).out, nullptr, false);
  bool event = false;
  for (const auto& e : ev.value("events", json::array())) event = event || e.value("kind", "") == "recorder_failed";
  EXPECT_TRUE(event) << rig->events();
  const RunResult again = rig->ffctl({"record", "start"});
  EXPECT_EQ(again.rc, 3) << again.out << again.err;
  EXPECT_NE(again.err.find("disk full"), std::string::npos) << again.err;
  // Space back (the operator moved the log away): recording works again.
  for (const auto& f : std::filesystem::directory_iterator(logs)) std::filesystem::remove(f.path());
  const RunResult after = rig->ffctl({"record", "start"});
  EXPECT_EQ(after.rc, 0) << after.out << after.err;
  EXPECT_EQ(rig->ffctl({"record", "stop"}).rc, 0);
  rig.reset();  // the daemon closes its files before the unmount
}

// Review hole 12: a killed ffsim restarted on the same sim: name. The new drives boot
// unconfigured (pre-operational): the daemon re-configures them while the torque is off,
// and reset then recovers.
TEST(Hil, a_killed_ffsim_restarted_on_the_same_bus_is_taken_back_after_reset) {
  RigOptions o;
  o.daemon_args = {"--drive-retry-ms", "300"};
  Rig rig(o);
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  ::kill(rig.ffsim->pid(), SIGKILL);
  rig.ffsim->stop();
  ASSERT_TRUE(rig.wait_mode("fault", 10s)) << rig.events();
  EXPECT_NE(rig.status().dump().find("data_lost"), std::string::npos);
  rig.start_sim();
  bool reset = false;
  for (int i = 0; i < 100 && !reset; ++i) {  // refused while the cause is present
    reset = rig.ffctl({"reset"}).rc == 0;
    if (!reset) std::this_thread::sleep_for(100ms);
  }
  ASSERT_TRUE(reset) << rig.events() << rig.daemon->output();
  ASSERT_TRUE(rig.wait_mode("disabled"));
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold")) << rig.events();
  std::this_thread::sleep_for(300ms);
  const json s = rig.status();
  for (const auto& d : s["drives"]) EXPECT_TRUE(d["enabled"].get<bool>()) << d.dump();
}

// Review hole 13: an unknown --group was dropped silently (only root could then control).
TEST(Hil, an_unknown_group_is_warned_about_at_start_and_in_status) {
  RigOptions o;
  o.daemon_args = {"--group", "no-such-group-ff"};
  Rig rig(o);
  EXPECT_NE(rig.daemon->output().find("WARNING: group 'no-such-group-ff' (--group) does not exist"), std::string::npos)
      << rig.daemon->output();
  const json s = rig.status();
  ASSERT_TRUE(s["warnings"].is_array()) << s.dump();
  EXPECT_NE(s["warnings"].dump().find("no-such-group-ff"), std::string::npos) << s.dump();
  EXPECT_NE(rig.ffctl({"status"}).out.find("WARNING: group 'no-such-group-ff'"), std::string::npos);
}

// Journal priorities: under systemd ($JOURNAL_STREAM names stderr) every line carries an
// sd-daemon prefix, faults at err (<3>), so `journalctl -p err` finds them.
TEST(Hil, journal_lines_carry_priorities_and_faults_are_errors) {
  RigOptions o;
  o.daemon_prefix = {"/bin/sh", "-c", "JOURNAL_STREAM=$(stat -L -c %d:%i /proc/self/fd/2) exec \"$0\" \"$@\""};
  Rig rig(o);
  EXPECT_NE(rig.daemon->output().find("<6>forcefreed: ready"), std::string::npos) << rig.daemon->output();
  ASSERT_EQ(rig.ffctl({"estop"}).rc, 0);
  EXPECT_TRUE(rig.daemon->wait_for("<3>forcefreed: event fault", 5s)) << rig.daemon->output();
}


// A copy of the shipped robot file with one text replaced (a plausible but wrong value).
std::string robot_with(const std::string& dir, const std::string& from, const std::string& to) {
  std::ifstream in(kSrc + "/config/robots/industrial-6kg-1400mm.yaml");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::size_t at = text.find(from);
  if (at == std::string::npos) throw std::runtime_error("robot file: '" + from + "' not found");
  text.replace(at, from.size(), to);
  const std::string path = dir + "/robot.yaml";
  std::ofstream(path) << text;
  return path;
}

bool wait_gravity_verdict(Rig& rig, std::chrono::milliseconds timeout = 10s) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < until) {
    const json s = rig.status();
    if (s.is_object() && s.contains("gravity") && s["gravity"].value("verdict", "pending") != "pending") return true;
    std::this_thread::sleep_for(20ms);
  }
  return false;
}

// The gravity check in hold (daemon/gravity_check.hpp): ffsim's plant keeps the shipped Kt,
// forcefreed's robot file says J2's is 3 x that. J2 starts forward (60 deg: about 260 Nm of
// gravity) so the error shows above J2's static friction (a Kt x 1.5 does not: README
// "Reliability"). Teach is refused with the numbers and the hint, hold stays; with the right
// file at the same pose ffctl teach, started at once after hold, waits out the check and teaches.
TEST(Hil, a_kt_the_holding_torque_contradicts_refuses_teach_with_the_numbers_and_the_right_file_teaches) {
  TempDir cfg;
  RigOptions wrong;
  wrong.sim_args = {"--initial-deg", "0,60,0,0,0,0"};
  wrong.robot = robot_with(cfg.path(), "node_id: 2, kt_joint_Nm_per_A: 76,", "node_id: 2, kt_joint_Nm_per_A: 228,");
  {
    Rig rig(wrong);
    ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
    ASSERT_TRUE(rig.wait_mode("hold"));
    ASSERT_TRUE(wait_gravity_verdict(rig)) << rig.status().dump();
    const RunResult t = rig.ffctl({"teach"});
    EXPECT_EQ(t.rc, 3) << t.out << t.err;
    EXPECT_NE(t.err.find("gravity check: J2 measured"), std::string::npos) << t.err;
    EXPECT_NE(t.err.find("check kt / mass / payload in the robot file"), std::string::npos) << t.err;
    const json st = rig.status();
    EXPECT_EQ(st.value("mode", ""), "hold");
    EXPECT_EQ(st["gravity"].value("verdict", ""), "inconsistent") << st["gravity"].dump();
    EXPECT_EQ(st["gravity"].value("joint", 0), 2);
    const json ev = json::parse(rig.ffctl({"--json", "events", "256"}).out, nullptr, false);
    bool event = false;
    for (const auto& e : ev["events"])
      event |= e.value("kind", "") == "gravity_check" && e.value("joint", 0) == 2 &&
               e.value("reason", "").find("gravity check: J2 measured") != std::string::npos;
    EXPECT_TRUE(event) << rig.events();
    EXPECT_TRUE(rig.daemon->wait_for("event gravity_check: gravity check: J2", 2s)) << rig.daemon->output();
  }
  RigOptions right;
  right.sim_args = wrong.sim_args;
  Rig rig(right);
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  Process teach({FFCTL_EXE, "--socket", rig.dir.path() + "/pendant.sock", "teach"});
  ASSERT_TRUE(rig.wait_mode("teach", 10s)) << teach.output() << rig.events();
  EXPECT_NE(rig.status()["gravity"].value("verdict", ""), "inconsistent");
  ::kill(teach.pid(), SIGINT);
}

// ffsim's true state of every drive (cia402 state names).
std::vector<std::string> sim_drive_states(Rig& rig) {
  std::vector<std::string> out;
  const json s = json::parse(rig.sim({"state"}).out, nullptr, false);
  if (s.is_object() && s.contains("drives"))
    for (const auto& d : s["drives"]) out.push_back(d.value("state", "?"));
  return out;
}

// forcefreed SIGKILLed mid-teach: every drive quick-stops on its own watchdog and latches the
// communication fault 0x8100; the restarted daemon resets that fault at start-up only
// (daemon/startup_faults.hpp) and starts disabled, no drive enabled, a journal line per joint.
TEST(Hil, after_forcefreed_is_killed_mid_teach_the_restarted_daemon_starts_disabled) {
  Rig rig;
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  Process teach({FFCTL_EXE, "--socket", rig.dir.path() + "/pendant.sock", "teach"});
  ASSERT_TRUE(rig.wait_mode("teach", 10s)) << teach.output() << rig.events();
  ASSERT_EQ(::kill(rig.daemon->pid(), SIGKILL), 0);
  // The drives' watchdog (150 ms in the demo plant) faults them.
  bool all_fault = false;
  for (int i = 0; i < 250 && !all_fault; ++i) {
    const std::vector<std::string> st = sim_drive_states(rig);
    all_fault = !st.empty();
    for (const std::string& x : st) all_fault = all_fault && x == "fault";
    if (!all_fault) std::this_thread::sleep_for(20ms);
  }
  ASSERT_TRUE(all_fault) << rig.sim({"state"}).out;
  rig.restart_daemon();
  const json s = rig.status();
  EXPECT_EQ(s.value("mode", ""), "disabled") << s.dump();
  for (const auto& d : s["drives"]) EXPECT_FALSE(d.value("enabled", true)) << d.dump();
  for (const std::string& x : sim_drive_states(rig)) EXPECT_EQ(x, "switch_on_disabled");
  for (int j = 1; j <= 6; ++j)
    EXPECT_NE(rig.daemon->output().find("joint " + std::to_string(j) + " (node " + std::to_string(j) +
                                        ") in fault at start-up, error code 0x8100"),
              std::string::npos)
        << rig.daemon->output();
  EXPECT_NE(rig.daemon->output().find("fault reset to switch on disabled"), std::string::npos);
  // And it enables on request as after any start.
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  EXPECT_TRUE(rig.wait_mode("hold"));
}

// Any other fault survives a restart: the operator resets it knowing why.
TEST(Hil, a_drive_fault_other_than_communication_survives_a_restart) {
  Rig rig;
  ASSERT_EQ(rig.sim({"emcy", "3", "0x2310"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("fault"));  // a drive in Fault faults the cycle in disabled too
  ASSERT_EQ(::kill(rig.daemon->pid(), SIGKILL), 0);
  rig.restart_daemon();
  EXPECT_NE(rig.daemon->output().find("joint 3 (node 3) in fault at start-up, error code 0x2310"), std::string::npos)
      << rig.daemon->output();
  EXPECT_NE(rig.daemon->output().find("kept: reset it once the cause is known"), std::string::npos);
  EXPECT_TRUE(rig.wait_mode("fault")) << rig.status().dump();
  const std::vector<std::string> st = sim_drive_states(rig);
  ASSERT_EQ(st.size(), 6u);
  EXPECT_EQ(st[2], "fault");
}

// Issue 11: the sensing hold (contact.hold_dither_speed_deg_s, docs/physics.md X8) on the
// processes: forcefreed says it dithers (status, ffctl status), and a constant push on the
// held arm (ffsim ctl wrench: 30 N out, 20 N down at the flange) shows in its wrench estimate,
// averaged over 1 s of status snapshots. Held still, the heavy joints' static friction would
// take almost all of it (tests/daemon: 100 % off still, 1.2 % dithered, in lockstep).
TEST(Hil, a_sensing_hold_reads_a_push_on_the_held_arm) {
  TempDir files;
  const std::string robot = files.path() + "/sensing.yaml";
  {
    std::ifstream in(kSrc + "/config/robots/industrial-6kg-1400mm.yaml");
    std::ofstream out(robot);
    out << in.rdbuf() << "\ncontact: {hold_dither_speed_deg_s: 2.865, hold_dither_frequency_Hz: 8}\n";
  }
  RigOptions o;
  o.robot = robot;
  Rig rig(o);
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  bool sensing = false;
  for (int k = 0; k < 100 && !sensing; ++k) {
    sensing = rig.status().value("sensing_hold", false);
    if (!sensing) std::this_thread::sleep_for(50ms);
  }
  ASSERT_TRUE(sensing) << rig.status().dump();
  EXPECT_NE(rig.ffctl({"status"}).out.find("sensing hold"), std::string::npos);
  const Eigen::Vector3d push(30.0, 0.0, -20.0);
  ASSERT_EQ(rig.sim({"wrench", "30", "0", "-20", "0", "0", "0"}).rc, 0);
  std::this_thread::sleep_for(1s);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int n = 0;
  for (int k = 0; k < 20; ++k) {
    const json s = rig.status();
    if (s.is_object() && s["wrench"]["F_N"].is_array()) {
      for (int i = 0; i < 3; ++i) sum[i] += s["wrench"]["F_N"][i].get<double>();
      ++n;
    }
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_GT(n, 10);
  const Eigen::Vector3d mean = sum / n;
  std::printf("sensing hold: push (30, 0, -20) N read as (%.1f, %.1f, %.1f) N over %d snapshots\n", mean.x(), mean.y(),
              mean.z(), n);
  EXPECT_LT((mean - push).norm(), 0.25 * push.norm()) << rig.events();
  EXPECT_EQ(rig.status().value("mode", ""), "hold");
}

// Issue 11: a playback into a wall (ffsim ctl wall: a spring-damper plane, emulator.hpp
// "Wall") stops in hold with a contact event whose estimated force points along the wall's
// normal, with the penetration and the contact force bounded; the same playback without the
// wall completes with no detection. Every joint moves (a joint at rest hides tens of N behind
// its static friction band, docs/physics.md X6).
struct WallPath {
  Eigen::Vector3d start_m, end_m;  // flange, base frame
  std::string waypoint;            // the file name in the waypoint folder
};

constexpr double kWallStartDeg[6] = {0, 0, 0, 0, 45, 0};
constexpr double kWallMoveDeg[6] = {20, 15, -15, 20, 15, 20};

RigOptions wall_rig_options() {
  RigOptions o;
  o.sim_args = {"--initial-deg", "0,0,0,0,45,0"};
  return o;
}

// Hold, the waypoint file written into the daemon's waypoint folder and loaded, and the
// flange at both ends (forward kinematics of the robot file: the demo plant's geometry).
WallPath prepare_wall_path(Rig& rig) {
  EXPECT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  EXPECT_TRUE(rig.wait_mode("hold"));
  std::this_thread::sleep_for(500ms);
  const auto r = config::load_robot_file(kSrc + "/config/robots/industrial-6kg-1400mm.yaml");
  if (!r.robot) throw std::runtime_error("robot file");
  std::string err;
  const auto m = model::Model::build(*r.robot, &err);
  if (!m) throw std::runtime_error(err);
  model::Workspace ws(*m);
  model::VecJ q(6);
  json pts = json::array(), pt = json::array();
  WallPath w;
  for (int j = 0; j < 6; ++j) q[j] = kWallStartDeg[j] * M_PI / 180.0;
  model::forward_kinematics(*m, ws, q);
  w.start_m = ws.base_T_flange.translation();
  for (int j = 0; j < 6; ++j) {
    q[j] = (kWallStartDeg[j] + kWallMoveDeg[j]) * M_PI / 180.0;
    pt.push_back(q[j]);
  }
  pts.push_back(pt);
  model::forward_kinematics(*m, ws, q);
  w.end_m = ws.base_T_flange.translation();
  w.waypoint = "wall-path";
  std::ofstream(rig.dir.path() + "/waypoints/" + w.waypoint + ".json")
      << json{{"format", "forcefree waypoints v1"}, {"unit", "rad"}, {"joints", 6}, {"waypoints", pts}}.dump();
  const RunResult load = rig.ffctl({"waypoint", "load", w.waypoint});
  EXPECT_EQ(load.rc, 0) << load.out << load.err;
  return w;
}

// Plays the loaded path and waits for the end of the motion (hold again), at most 15 s.
json play_and_wait(Rig& rig) {
  const RunResult play = rig.ffctl({"play", "--speed", "0.5"});
  EXPECT_EQ(play.rc, 0) << play.out << play.err;
  EXPECT_TRUE(rig.wait_mode("playback", 3s)) << rig.events();
  EXPECT_TRUE(rig.wait_mode("hold", 15s)) << rig.events();
  return json::parse(rig.ffctl({"--json", "events", "256"}).out, nullptr, false);
}

const json* find_event(const json& events, const std::string& kind) {
  if (!events.is_object() || !events.contains("events")) return nullptr;
  for (const json& e : events["events"])
    if (e.value("kind", "") == kind) return &e;
  return nullptr;
}

TEST(Hil, a_playback_without_the_wall_completes_with_no_contact_detected) {
  Rig rig(wall_rig_options());
  const WallPath w = prepare_wall_path(rig);
  const json events = play_and_wait(rig);
  EXPECT_NE(find_event(events, "trajectory_done"), nullptr) << rig.events();
  EXPECT_EQ(find_event(events, "contact"), nullptr) << rig.events();
  EXPECT_TRUE(rig.status()["contact"].is_null());
  const json st = json::parse(rig.sim({"state"}).out, nullptr, false);
  const Eigen::Vector3d end(st["flange_m"][0].get<double>(), st["flange_m"][1].get<double>(), st["flange_m"][2].get<double>());
  std::printf("free playback: flange moved %.3f m, ended %.4f m from the planned end\n", (w.end_m - w.start_m).norm(),
              (end - w.end_m).norm());
  EXPECT_LT((end - w.end_m).norm(), 0.01);
}

TEST(Hil, a_playback_into_a_wall_stops_in_hold_with_the_contact_force_along_its_normal) {
  Rig rig(wall_rig_options());
  const WallPath w = prepare_wall_path(rig);
  // The wall across the path, 40 % of the way, facing the start.
  const Eigen::Vector3d chord = w.end_m - w.start_m;
  const Eigen::Vector3d normal = -chord.normalized(), point = w.start_m + 0.4 * chord;
  char p[96], n[96];
  std::snprintf(p, sizeof p, "%.6f,%.6f,%.6f", point.x(), point.y(), point.z());
  std::snprintf(n, sizeof n, "%.6f,%.6f,%.6f", normal.x(), normal.y(), normal.z());
  const RunResult wall = rig.sim({"wall", "--point", p, "--normal", n, "--stiffness", "20000", "--damping", "200"});
  ASSERT_EQ(wall.rc, 0) << wall.out << wall.err;
  const json events = play_and_wait(rig);
  const json* contact = find_event(events, "contact");
  ASSERT_NE(contact, nullptr) << rig.events();
  EXPECT_EQ(find_event(events, "trajectory_done"), nullptr) << rig.events();
  const json s = rig.status();
  EXPECT_EQ(s.value("mode", ""), "hold");
  ASSERT_TRUE(s["contact"].is_object()) << s.dump();
  const json& c = (*contact)["contact"];
  const Eigen::Vector3d F(c["F_N"][0].get<double>(), c["F_N"][1].get<double>(), c["F_N"][2].get<double>());
  const double along = F.dot(normal) / F.norm();
  const json st = json::parse(rig.sim({"state"}).out, nullptr, false);
  const double pen = st["wall"]["max_penetration_m"].get<double>(), fmax = st["wall"]["max_force_N"].get<double>();
  std::printf("wall: detected %s, estimate |F| %.1f +- %.1f N, cos to the normal %.3f; true peak %.1f N, "
              "penetration %.1f mm; trajectory at %.2f of %.2f s\n",
              c.value("kind", "?").c_str(), c["force_N"].get<double>(), c["force_band_N"].get<double>(), along, fmax,
              pen * 1e3, s["trajectory"]["t_s"].get<double>(), s["trajectory"]["duration_s"].get<double>());
  EXPECT_GT(along, 0.8) << c.dump();
  // Bounded: the arm stopped within a few mm of the wall, with a force of the order of the
  // detection's (not the drives' full torque against a stiff wall).
  EXPECT_LT(pen, 0.02);
  EXPECT_LT(fmax, 400.0);
  EXPECT_LT(s["trajectory"]["t_s"].get<double>(), s["trajectory"]["duration_s"].get<double>());
  // Still holding, not pushing on: 1 s later the contact force is no larger.
  std::this_thread::sleep_for(1s);
  const json st2 = json::parse(rig.sim({"state"}).out, nullptr, false);
  EXPECT_EQ(rig.status().value("mode", ""), "hold");
  EXPECT_LE(st2["wall"]["max_force_N"].get<double>(), fmax + 1e-9);
}

}  // namespace
}  // namespace ff::hil
