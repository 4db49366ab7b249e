// The daemon's HIL scenarios on the kernel's real SocketCAN (vcan), with candump recording
// every bus and the log checked by candump_log.hpp (tests/vm/README.md). Runs where vcan0..2
// exist: the QEMU guest of run-hil-vcan.sh, or a host whose kernel has CAN.
//
// Each scenario runs once per layout: socketcan:vcan0 (6 drives on one bus) and the cabinet's
// socketcan:vcan0,vcan1,vcan2 (2 drives each). Processes: candump, ffsim (the drives and the
// plant), forcefreed, ffctl and `ffsim ctl` as an operator and a test bench would use them.
//
// TCG is slow and shares a loaded host: the period is 40 ms, the drive watchdog 3 s and the
// data-lost budget 75 cycles (FF_HIL_PERIOD_US, FF_HIL_WATCHDOG_MS, FF_HIL_MAX_MISSED). The
// assertions are on behaviour (modes, causes, frames and their order), never on timing; the
// only durations are upper bounds for waiting.
#include "candump_log.hpp"
#include "config/robot_loader.hpp"
#include "drivers/canopen.hpp"
#include "drivers/cia402.hpp"
#include "drivers/master.hpp"
#include "log/log_v1.hpp"
#include "process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <net/if.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cmath>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <memory>
#include <sstream>
#include <thread>

namespace ff::hil {
namespace {

using namespace std::chrono_literals;
using json = nlohmann::json;
using vmtest::CandumpLog;
using vmtest::Window;
namespace co = ff::drivers::canopen;
namespace cia = ff::drivers::cia402;

std::string env(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return v != nullptr && *v != '\0' ? std::string(v) : fallback;
}
int env_int(const char* name, int fallback) { return std::stoi(env(name, std::to_string(fallback))); }

struct Settings {
  std::string forcefreed = env("FF_HIL_FORCEFREED", FORCEFREED_EXE);
  std::string ffsim = env("FF_HIL_FFSIM", FFSIM_EXE);
  std::string ffctl = env("FF_HIL_FFCTL", FFCTL_EXE);
  std::string candump = env("FF_HIL_CANDUMP", "/usr/bin/candump");
  std::string src = env("FF_HIL_SOURCE_DIR", FF_SOURCE_DIR);  // config/ is read from here
  int period_us = env_int("FF_HIL_PERIOD_US", 40000);
  int watchdog_ms = env_int("FF_HIL_WATCHDOG_MS", 3000);
  int max_missed = env_int("FF_HIL_MAX_MISSED", 75);
  // forcefreed --keepalive-ms: a guest vCPU stall longer than the 200 ms default ends teach.
  int keepalive_ms = env_int("FF_HIL_KEEPALIVE_MS", 200);
  // Plant time per SYNC (ffsim --period-us). Equal to the period normally; in the TCG guest
  // smaller (run-hil-vcan.sh): the plant's real-time cost is fixed (250 us substeps,
  // model/plant.hpp) and a TCG vCPU on a shared host cannot step it in real time, so the plant
  // runs in slow motion, in lockstep with the SYNCs all the same.
  int plant_period_us = env_int("FF_HIL_PLANT_PERIOD_US", period_us);
  std::string robot() const { return src + "/config/robots/industrial-6kg-1400mm.yaml"; }
  std::string plant() const { return src + "/config/plants/demo.yaml"; }
  double period_s() const { return period_us * 1e-6; }
};
const Settings& settings() {
  static const Settings s;
  return s;
}

double realtime_s() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

bool is_root() { return ::geteuid() == 0; }
// SCHED_FIFO at `prio` through chrt when we may (as the hil Rig does as root).
std::vector<std::string> rt_prefix(int prio) {
  if (!is_root() || ::access("/usr/bin/chrt", X_OK) != 0) return {};
  return {"/usr/bin/chrt", "-f", std::to_string(prio)};
}

struct Layout {
  std::string name;
  std::vector<std::string> ifaces;
  std::string bus() const {
    std::string b = "socketcan:";
    for (std::size_t i = 0; i < ifaces.size(); ++i) b += (i ? "," : "") + ifaces[i];
    return b;
  }
};

// One request line, one reply line, on a pendant/status socket (no ffctl process: polling
// status through ffctl would cost a fork/exec every time in a TCG guest).
json request(const std::string& socket, const json& req) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::snprintf(a.sun_path, sizeof a.sun_path, "%s", socket.c_str());
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return json();
  }
  json r = req;
  static int id = 0;
  r["id"] = ++id;
  const std::string msg = r.dump() + "\n";
  std::string reply;
  if (::write(fd, msg.data(), msg.size()) == static_cast<ssize_t>(msg.size())) {
    timeval tv{5, 0};
    ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    char c = 0;
    while (::read(fd, &c, 1) == 1 && c != '\n') reply += c;
  }
  ::close(fd);
  return json::parse(reply, nullptr, false);
}

class VcanRig {
 public:
  explicit VcanRig(const Layout& l) : layout(l) {
    ::chmod(dir.path().c_str(), 0755);
    const config::LoadResult r = config::load_robot_file(settings().robot());
    if (!r.robot) throw std::runtime_error("robot file: " + config::format_errors(r.errors));
    const std::size_t n = r.robot->joints.size();
    for (std::size_t j = 0; j < n; ++j)
      node_bus.push_back({r.robot->joints[j].node_id, layout.ifaces[drivers::joint_bus_index(j, n, layout.ifaces.size())]});
  }
  ~VcanRig() {
    if (daemon) daemon->stop();
    if (ffsim) ffsim->stop();
    if (dump) dump->stop();
  }

  // candump on every interface of the layout, -d: drops are reported in the log. Its receive
  // buffer is large (-r) and it runs above the other test processes: the recording must be
  // complete for the checks to mean anything.
  void start_dump() {
    std::string cmd = "exec";
    for (const auto& p : rt_prefix(50)) cmd += " " + p;
    cmd += " " + settings().candump + " -L -D -d -r 8388608";
    for (const auto& i : layout.ifaces) cmd += " " + i;
    cmd += " > " + dump_path();
    dump = std::make_unique<Process>(std::vector<std::string>{"/bin/sh", "-c", cmd});
    std::this_thread::sleep_for(300ms);  // bound before the first frame we want to see
  }
  CandumpLog stop_dump() {
    if (dump) dump->stop();
    return vmtest::read_candump(dump_path());
  }
  std::string dump_path() const { return dir.path() + "/bus.log"; }

  void start_sim() {
    std::vector<std::string> a = rt_prefix(70);
    for (const std::string& x :
         {settings().ffsim, std::string("--plant"), settings().plant(), std::string("--bus"), layout.bus(), std::string("--ctl"),
          dir.path() + "/ffsim.sock", std::string("--period-us"), std::to_string(settings().plant_period_us), std::string("--watchdog-ms"),
          std::to_string(settings().watchdog_ms)})
      a.push_back(x);
    ffsim = std::make_unique<Process>(a);
    if (!ffsim->wait_for("ffsim: ready", 60s)) throw std::runtime_error("ffsim did not start: " + ffsim->output());
  }
  void start_daemon(const std::string& name = "pendant") {
    socket = dir.path() + "/" + name + ".sock";
    daemon = std::make_unique<Process>(std::vector<std::string>{
        settings().forcefreed, "--config", settings().robot(), "--bus", layout.bus(), "--socket", socket, "--status-socket",
        dir.path() + "/" + name + "-status.sock", "--log-dir", dir.path() + "/logs", "--no-rt", "--period-us",
        std::to_string(settings().period_us), "--max-missed", std::to_string(settings().max_missed), "--overrun-budget", "1000",
        "--drive-retry-ms", "500", "--keepalive-ms", std::to_string(settings().keepalive_ms),
        // No gravity probe: the guest's plant runs in slow motion (a SYNC steps it by less than
        // the daemon's period), so a weighing motion measures nothing true here; the probe is
        // tested on the host (gravity_check_test, daemon_hil_test).
        "--gravity-probe-deg", "0",
        // Nor contact detection: the slow-motion plant's dynamics are not the model's at the
        // daemon's period, so the estimate reads 100+ N in free playback (tested on the host).
        "--no-contact-detection"});
    if (!daemon->wait_for("forcefreed: ready", 90s)) throw std::runtime_error("forcefreed did not start: " + daemon->output());
  }
  void start_all() {
    start_dump();
    start_sim();
    start_daemon();
  }

  json status() { return request(socket, {{"cmd", "status"}}); }
  std::string mode() {
    const json s = status();
    return s.is_object() ? s.value("mode", "") : "";
  }
  bool wait_mode(const std::string& m, std::chrono::milliseconds timeout = 20s) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      if (mode() == m) return true;
      std::this_thread::sleep_for(100ms);
    }
    return false;
  }
  RunResult ffctl(std::vector<std::string> args) {
    args.insert(args.begin(), {settings().ffctl, "--socket", socket});
    return run(args, 60s);
  }
  RunResult sim(std::vector<std::string> args) {
    args.insert(args.begin(), {settings().ffsim, "ctl", "--ctl", dir.path() + "/ffsim.sock"});
    return run(args, 60s);
  }
  json sim_state() { return json::parse(sim({"state"}).out, nullptr, false); }
  std::string events() {
    const json e = request(socket, {{"cmd", "events"}, {"n", 256}});
    std::string out;
    if (e.is_object() && e.contains("events"))
      for (const auto& x : e["events"])
        if (x.value("kind", "") != "overrun") out += x.dump() + "\n";
    return out;
  }
  // `reset` until it is accepted (refused while the cause is present; the daemon may first
  // re-configure lost drives), at most `timeout`.
  bool reset_until_ok(std::chrono::seconds timeout = 90s) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      if (ffctl({"reset"}).rc == 0) return true;
      std::this_thread::sleep_for(500ms);
    }
    return false;
  }
  // Every drive reports Operation enabled, within `timeout`; the last status.
  json wait_all_enabled(bool enabled, std::chrono::seconds timeout = 20s) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    json s;
    while (std::chrono::steady_clock::now() < until) {
      s = status();
      bool all = s.is_object() && s.contains("drives");
      if (all)
        for (const auto& d : s["drives"]) all = all && d["enabled"].get<bool>() == enabled;
      if (all) break;
      std::this_thread::sleep_for(100ms);
    }
    return s;
  }
  double q_deg(const json& s, int joint) { return s["drives"][joint - 1]["q_rad"].get<double>() * 180.0 / M_PI; }
  // ffctl teach (SCHED_FIFO 60 as root: it asks for it itself) holding the keepalive.
  std::unique_ptr<Process> teach() {
    return std::make_unique<Process>(std::vector<std::string>{settings().ffctl, "--socket", socket, "teach"});
  }
  std::vector<int> nodes_on(const std::string& iface) const {
    std::vector<int> n;
    for (const auto& [node, i] : node_bus)
      if (i == iface) n.push_back(node);
    return n;
  }
  std::string iface_of(int node) const {
    for (const auto& [n, i] : node_bus)
      if (n == node) return i;
    return "";
  }

  Layout layout;
  TempDir dir;
  std::string socket;
  std::vector<std::pair<int, std::string>> node_bus;  // node id -> interface
  std::unique_ptr<Process> dump, ffsim, daemon;
};

std::string describe(const vmtest::PdoReport& p) {
  std::ostringstream o;
  o << p.intervals << " intervals, " << p.rpdo_bad_intervals << " with RPDO1 != 1 per node;";
  for (const auto& [n, u] : p.unanswered) o << " node " << n << ": " << u << " unanswered, lag <= " << p.max_lag.at(n);
  if (!p.first_problem.empty()) o << "; first: " << p.first_problem;
  return o.str();
}

// The cyclic exchange in `w` on every bus: SYNC in every cycle (counter without a break, no
// gap the drives' watchdog would trip on), one RPDO1 of every node between SYNCs, every SYNC
// answered by every node's TPDO1, heartbeats of every node; and a complete recording.
void check_cyclic(const VcanRig& rig, const CandumpLog& log, Window w, const std::string& what) {
  SCOPED_TRACE(what);
  EXPECT_EQ(log.dropped, 0u) << "candump lost frames: the recording is incomplete";
  EXPECT_TRUE(log.bad_lines.empty()) << log.bad_lines.front();
  const double watchdog_s = settings().watchdog_ms * 1e-3;
  for (const auto& iface : rig.layout.ifaces) {
    const vmtest::SyncReport s = vmtest::check_sync(log, iface, w, drivers::kDefaultSyncOverflow);
    ASSERT_GT(s.syncs, 10u) << iface;
    EXPECT_EQ(s.counter_breaks, 0u) << iface << ": " << s.first_break;
    EXPECT_LT(s.max_gap_s, watchdog_s) << iface << ": a SYNC gap the drives' watchdog would trip on";
    const vmtest::PdoReport p = vmtest::check_pdos(log, iface, rig.nodes_on(iface), w);
    EXPECT_EQ(p.rpdo_bad_intervals, 0u) << iface << ": " << describe(p);
    for (const auto& [node, u] : p.unanswered) {
      EXPECT_EQ(u, 0u) << iface << ": " << describe(p);
      EXPECT_LT(p.max_lag.at(node), static_cast<std::size_t>(settings().max_missed)) << iface << ": " << describe(p);
    }
    std::printf("  bus %s %s: %zu SYNCs in %.1f s (longest gap %.0f ms), %s\n", iface.c_str(), what.c_str(), s.syncs,
                s.last_s - s.first_s, s.max_gap_s * 1e3, describe(p).c_str());
  }
  for (const auto& [node, iface] : rig.node_bus) {
    const vmtest::HeartbeatReport h = vmtest::check_heartbeat(log, node, w);
    EXPECT_GT(h.count, 0u) << "node " << node << ": no heartbeat";
    EXPECT_LT(h.max_gap_s, watchdog_s) << "node " << node << ": heartbeat gap";
  }
}

// The window of the daemon's cycle: from a few SYNCs after its first (the drives have just
// been started) to `to_s`.
Window cyclic_window(const CandumpLog& log, const VcanRig& rig, double from_s, double to_s) {
  double first = 0;
  for (const auto& iface : rig.layout.ifaces) {
    const double t = vmtest::first_id_s(log, iface, co::kSync, {from_s, to_s});
    first = std::max(first, t);
  }
  return {first + 3 * settings().period_s(), to_s};
}

// Statusword of the last TPDO1 of `node` in `w`.
std::optional<cia::State> last_state(const CandumpLog& log, int node, Window w) {
  std::optional<cia::State> s;
  for (const auto& f : log.frames)
    if (f.t_s >= w.from_s && f.t_s <= w.to_s && f.frame.can_id == co::tpdo_id(0, static_cast<std::uint8_t>(node)) && f.frame.len >= 2)
      s = cia::decode_state(static_cast<std::uint16_t>(co::get_le(f.frame.data, 2)));
  return s;
}

class HilVcan : public ::testing::TestWithParam<Layout> {
 protected:
  void SetUp() override {
    for (const auto& i : GetParam().ifaces)
      if (if_nametoindex(i.c_str()) == 0) GTEST_SKIP() << i << " does not exist: run through tests/vm/run-hil-vcan.sh";
    for (const std::string& exe : {settings().forcefreed, settings().ffsim, settings().ffctl, settings().candump})
      if (::access(exe.c_str(), X_OK) != 0) GTEST_SKIP() << exe << " not found (FF_HIL_* variables, tests/vm/README.md)";
  }
};

// Start-up: NMT pre-operational, SDO configuration, NMT start, then the cycle; the daemon
// comes up in `disabled` with every drive found and none enabled; hold enables all of them.
TEST_P(HilVcan, starts_disabled_with_every_drive_and_the_bus_shows_the_nmt_start_up) {
  VcanRig rig(GetParam());
  const double t0 = realtime_s();
  rig.start_all();
  json s = rig.status();
  ASSERT_TRUE(s.is_object()) << rig.daemon->output();
  EXPECT_EQ(s.value("mode", ""), "disabled") << s.dump();
  ASSERT_EQ(s["drives"].size(), rig.node_bus.size());
  for (int i = 0; i < 100; ++i) {  // every drive found: its data arrives (a slow guest may lag)
    bool all = true;
    for (const auto& d : s["drives"]) all = all && d["fresh"].get<bool>();
    if (all) break;
    std::this_thread::sleep_for(100ms);
    s = rig.status();
  }
  for (const auto& d : s["drives"]) {
    EXPECT_TRUE(d["fresh"].get<bool>()) << d.dump();
    EXPECT_FALSE(d["enabled"].get<bool>()) << d.dump();  // torque never on by itself
  }
  const RunResult hold = rig.ffctl({"mode", "hold"});
  ASSERT_EQ(hold.rc, 0) << hold.out << hold.err;
  ASSERT_TRUE(rig.wait_mode("hold")) << rig.events();
  s = rig.wait_all_enabled(true);  // every drive reports Operation enabled
  for (const auto& d : s["drives"]) EXPECT_TRUE(d["enabled"].get<bool>()) << d.dump();
  std::this_thread::sleep_for(1s);
  const double t_end = realtime_s();
  EXPECT_EQ(rig.ffctl({"mode", "disabled"}).rc, 0);
  EXPECT_TRUE(rig.wait_mode("disabled"));
  const CandumpLog log = rig.stop_dump();

  // NMT: per node, enter pre-operational, then (after its SDO configuration) start; the
  // drives answer with heartbeats pre-operational then operational; the first SYNC after all.
  const auto nmt = vmtest::nmt_commands(log, {t0, t_end});
  for (const auto& [node, iface] : rig.node_bus) {
    SCOPED_TRACE("node " + std::to_string(node));
    double pre = 0, start = 0;
    for (const auto& c : nmt) {
      if (c.node != node || c.iface != iface) continue;
      if (c.command == static_cast<std::uint8_t>(co::NmtCommand::EnterPreOperational) && pre == 0) pre = c.t_s;
      if (c.command == static_cast<std::uint8_t>(co::NmtCommand::Start) && pre != 0 && start == 0) start = c.t_s;
    }
    ASSERT_GT(pre, 0) << "no NMT enter pre-operational on " << iface;
    ASSERT_GT(start, 0) << "no NMT start after pre-operational on " << iface;
    const double sdo = vmtest::first_id_s(log, iface, co::sdo_rx_id(static_cast<std::uint8_t>(node)), {pre, t_end});
    EXPECT_GT(sdo, pre) << "SDO configuration after pre-operational";
    EXPECT_LT(sdo, start) << "SDO configuration before the start";
    EXPECT_GT(vmtest::first_id_s(log, iface, co::kSync, {t0, t_end}), start) << "the cycle's SYNC after NMT start";
    const vmtest::HeartbeatReport h = vmtest::check_heartbeat(log, node, {start, t_end});
    ASSERT_FALSE(h.states.empty());
    EXPECT_EQ(h.states.back(), static_cast<std::uint8_t>(co::NmtState::Operational));
  }
  check_cyclic(rig, log, cyclic_window(log, rig, t0, t_end), "start-up, disabled, hold");
}

// Hold, then teach with the keepalive while a hand (ffsim's spring at the TCP) pulls the arm;
// the recorder logs every cycle; a vanished pendant (SIGKILL) ends teach in hold; the pose
// recorded as a waypoint before is played back.
TEST_P(HilVcan, hold_teach_by_hand_keepalive_loss_to_hold_then_record_and_play) {
  VcanRig rig(GetParam());
  const double t0 = realtime_s();
  rig.start_all();
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold")) << rig.events();
  // The wrist is locked (held) while teaching: its light joints with the TCG guest's delays
  // ran away (speed fault); the hand moves J1-J3.
  for (const char* j : {"4", "5", "6"}) {
    const RunResult lock = rig.ffctl({"lock", j});
    ASSERT_EQ(lock.rc, 0) << lock.out << lock.err << rig.events();
  }
  std::this_thread::sleep_for(1s);
  const json s0 = rig.status();
  const double j1_0 = rig.q_deg(s0, 1), j2_0 = rig.q_deg(s0, 2), j3_0 = rig.q_deg(s0, 3);
  ASSERT_EQ(rig.ffctl({"waypoint", "add"}).rc, 0);  // the start pose, played back at the end
  const RunResult rec = rig.ffctl({"record", "start"});
  ASSERT_EQ(rec.rc, 0) << rec.out << rec.err;
  const RunResult hand = rig.sim({"hand", "--offset", "0.2,0.15,-0.1", "--stiffness", "300", "--damping", "80", "--max-force", "30"});
  ASSERT_EQ(hand.rc, 0) << hand.out << hand.err;
  std::this_thread::sleep_for(2s);
  const json s1 = rig.status();
  const double hold_moved = std::max({std::abs(rig.q_deg(s1, 1) - j1_0), std::abs(rig.q_deg(s1, 2) - j2_0), std::abs(rig.q_deg(s1, 3) - j3_0)});
  auto teach = rig.teach();
  ASSERT_TRUE(rig.wait_mode("teach")) << teach->output() << rig.events();
  double teach_moved = 0;
  for (int i = 0; i < 40 && teach_moved < 2.0; ++i) {  // asserted: > 1 deg
    std::this_thread::sleep_for(200ms);
    const json s = rig.status();
    teach_moved = std::max({std::abs(rig.q_deg(s, 1) - j1_0), std::abs(rig.q_deg(s, 2) - j2_0), std::abs(rig.q_deg(s, 3) - j3_0)});
  }
  // Under a loaded host the guest can stall longer than the 200 ms keepalive timeout: teach
  // then ends in hold on its own, which is the behaviour asked for; it is reported, not failed.
  if (rig.mode() != "teach") std::printf("  note: teach ended before the pendant was killed (keepalive late): %s\n", rig.events().c_str());
  // A frozen pendant (SIGSTOP: the connection stays open, the keepalives stop) ends teach by
  // the keepalive timeout; then it is killed.
  ::kill(teach->pid(), SIGSTOP);
  EXPECT_TRUE(rig.wait_mode("hold")) << rig.events();
  EXPECT_NE(rig.events().find("keepalive_lost"), std::string::npos) << rig.events();
  ::kill(teach->pid(), SIGKILL);
  std::printf("  hand pulling with <= 30 N: hold moved %.2f deg, teach moved %.2f deg (J1-J3, max)\n", hold_moved, teach_moved);
  EXPECT_LT(hold_moved, 0.5);
  EXPECT_GT(teach_moved, 1.0);
  ASSERT_EQ(rig.sim({"release"}).rc, 0);
  const RunResult stop = rig.ffctl({"record", "stop"});
  ASSERT_EQ(stop.rc, 0) << stop.err;
  // Play back to the start pose; the cycle holds it at the end.
  const RunResult play = rig.ffctl({"play"});
  ASSERT_EQ(play.rc, 0) << play.out << play.err;
  EXPECT_TRUE(rig.wait_mode("playback", 10s) || rig.events().find("trajectory_done") != std::string::npos) << rig.events();
  bool done = false;
  for (int i = 0; i < 300 && !done; ++i) {
    done = rig.events().find("trajectory_done") != std::string::npos && rig.mode() == "hold";
    if (!done) std::this_thread::sleep_for(100ms);
  }
  ASSERT_TRUE(done) << rig.events();
  std::this_thread::sleep_for(500ms);
  const json s2 = rig.status();
  const double back = std::max({std::abs(rig.q_deg(s2, 1) - j1_0), std::abs(rig.q_deg(s2, 2) - j2_0), std::abs(rig.q_deg(s2, 3) - j3_0)});
  std::printf("  playback ended %.2f deg from the recorded waypoint (J1-J3, max)\n", back);
  EXPECT_LT(back, 1.0);
  const double t_end = realtime_s();
  // The recording: one row per cycle, no cycle missing.
  const std::size_t slash = stop.out.find('/'), csv = stop.out.find(".csv");
  ASSERT_NE(csv, std::string::npos) << stop.out;
  const log::Log l = log::read_log_v1(stop.out.substr(slash, csv + 4 - slash));
  ASSERT_GT(l.rows, 10u);
  EXPECT_EQ(static_cast<std::size_t>(l.seq.back() - l.seq.front() + 1), l.rows) << "the recorder lost cycles";
  rig.daemon->stop();
  const CandumpLog log = rig.stop_dump();
  check_cyclic(rig, log, cyclic_window(log, rig, t0, t_end), "hold, teach, play");
}

// A drive that goes silent (ffsim stops all its frames) faults the cycle with data_lost;
// reset is refused while it is silent and works once it is back, to disabled.
TEST_P(HilVcan, a_silent_drive_faults_and_reset_waits_until_it_is_back) {
  VcanRig rig(GetParam());
  const double t0 = realtime_s();
  rig.start_all();
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  std::this_thread::sleep_for(500ms);
  const double t_silent = realtime_s();
  ASSERT_EQ(rig.sim({"silent", "3", "on"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("fault", 30s)) << rig.events();
  const double t_fault = realtime_s();  // node 3 has been quiet for the data-lost budget
  const json s = rig.status();
  EXPECT_NE(s["fault_latched"].dump().find("data_lost"), std::string::npos) << s.dump();
  std::this_thread::sleep_for(1s);
  const double t_back = realtime_s();
  EXPECT_EQ(rig.ffctl({"reset"}).rc, 3);  // the cause is still there
  ASSERT_EQ(rig.sim({"silent", "3", "off"}).rc, 0);
  EXPECT_TRUE(rig.reset_until_ok()) << rig.events() << rig.daemon->output();  // after the re-configuration
  EXPECT_TRUE(rig.wait_mode("disabled"));  // never back to torque by itself
  rig.daemon->stop();
  const CandumpLog log = rig.stop_dump();
  check_cyclic(rig, log, cyclic_window(log, rig, t0, t_silent), "before the silence");
  // Silent: node 3 sends nothing, the others keep their heartbeats.
  const Window quiet{t_fault, t_back};
  std::size_t from_node3 = 0;
  for (const auto& f : log.frames) {
    const co::CobInfo c = co::classify(f.frame.can_id);
    const bool drive_sends = c.kind == co::CobKind::Tpdo || c.kind == co::CobKind::SdoTx || c.kind == co::CobKind::Heartbeat ||
                             c.kind == co::CobKind::Emcy;
    from_node3 += f.t_s >= quiet.from_s && f.t_s <= quiet.to_s && c.node == 3 && drive_sends;
  }
  EXPECT_EQ(from_node3, 0u) << "frames from the silent drive";
  EXPECT_GT(vmtest::check_heartbeat(log, 2, quiet).count, 0u);
}

// ffsim's drive 3 sends EMCY 0x2310 and faults: the EMCY is on the bus, the daemon faults and
// names the code; reset brings it to disabled.
TEST_P(HilVcan, an_emcy_is_on_the_bus_and_faults_the_cycle_with_its_code) {
  VcanRig rig(GetParam());
  const double t0 = realtime_s();
  rig.start_all();
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  std::this_thread::sleep_for(500ms);
  const double t_emcy = realtime_s();
  ASSERT_EQ(rig.sim({"emcy", "3", "0x2310"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("fault")) << rig.events();
  const json st = rig.status();
  ASSERT_TRUE(st["fault_emcy"].is_object()) << st.dump();
  EXPECT_EQ(st["fault_emcy"].value("code", 0), 0x2310);
  EXPECT_NE(rig.events().find("0x2310 Continuous over current"), std::string::npos) << rig.events();
  EXPECT_TRUE(rig.reset_until_ok()) << rig.events();
  EXPECT_TRUE(rig.wait_mode("disabled"));
  const double t_end = realtime_s();
  rig.daemon->stop();
  const CandumpLog log = rig.stop_dump();
  const auto e = vmtest::emcys(log, {t_emcy, t_end});
  bool seen = false;
  for (const auto& x : e) seen = seen || (x.node == 3 && x.code == 0x2310 && (x.error_register & 0x03) == 0x03);
  EXPECT_TRUE(seen) << e.size() << " EMCYs after the injection, none 0x2310 from node 3";
  // Drive 3's statusword went to Fault on the bus.
  bool fault_seen = false;
  for (const auto& f : log.frames)
    if (f.t_s >= t_emcy && f.frame.can_id == co::tpdo_id(0, 3) && f.frame.len >= 2)
      fault_seen = fault_seen || cia::decode_state(static_cast<std::uint16_t>(co::get_le(f.frame.data, 2))) == cia::State::Fault;
  EXPECT_TRUE(fault_seen);
  check_cyclic(rig, log, cyclic_window(log, rig, t0, t_emcy), "before the EMCY");
}

// estop: fault at once, hold refused until reset, reset to disabled; on the bus every drive
// leaves Operation enabled.
TEST_P(HilVcan, estop_is_a_fault_that_disables_every_drive_and_reset_clears_to_disabled) {
  VcanRig rig(GetParam());
  const double t0 = realtime_s();
  rig.start_all();
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  std::this_thread::sleep_for(500ms);
  const double t_estop = realtime_s();
  EXPECT_EQ(rig.ffctl({"estop"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("fault"));
  EXPECT_NE(rig.status()["fault_latched"].dump().find("estop"), std::string::npos);
  EXPECT_EQ(rig.ffctl({"mode", "hold"}).rc, 3);
  std::this_thread::sleep_for(1s);
  const double t_after = realtime_s();
  EXPECT_EQ(rig.ffctl({"reset"}).rc, 0);
  EXPECT_TRUE(rig.wait_mode("disabled"));
  rig.daemon->stop();
  const CandumpLog log = rig.stop_dump();
  for (const auto& [node, iface] : rig.node_bus) {
    EXPECT_EQ(last_state(log, node, {t0, t_estop}), cia::State::OperationEnabled) << "node " << node << " before the estop";
    const auto after = last_state(log, node, {t_estop, t_after});
    EXPECT_TRUE(after && *after != cia::State::OperationEnabled) << "node " << node << " still enabled after the estop";
  }
  check_cyclic(rig, log, cyclic_window(log, rig, t0, t_after), "hold, estop");
}

// forcefreed SIGKILLed mid-teach: nothing sends SYNC or RPDOs any more, every drive's own
// watchdog trips (EMCY 0x8100 on the bus, brake, Fault). A restarted daemon comes up
// without torque and only a command enables it again.
TEST_P(HilVcan, a_killed_daemon_leaves_the_drives_to_their_watchdog_and_a_restart_comes_up_without_torque) {
  VcanRig rig(GetParam());
  const double t0 = realtime_s();
  rig.start_all();
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  for (const char* j : {"4", "5", "6"}) ASSERT_EQ(rig.ffctl({"lock", j}).rc, 0);
  ASSERT_EQ(rig.sim({"hand", "--offset", "0.2,0.15,-0.1", "--stiffness", "300", "--damping", "80", "--max-force", "30"}).rc, 0);
  // ffctl teach; on a loaded host a guest stall longer than the 200 ms keepalive timeout can end
  // teach on its own (ffctl then exits): started again, at most 3 times, and reported.
  std::unique_ptr<Process> teach;
  bool in_teach = false;
  for (int attempt = 0; attempt < 3 && !in_teach; ++attempt) {
    teach = rig.teach();
    in_teach = rig.wait_mode("teach", 20s);
    if (in_teach) std::this_thread::sleep_for(500ms);
    in_teach = in_teach && teach->running() && rig.mode() == "teach";
    if (!in_teach) std::printf("  note: teach attempt %d ended early\n", attempt + 1);
  }
  ASSERT_TRUE(in_teach) << teach->output() << rig.events();
  const double t_kill = realtime_s();
  ::kill(rig.daemon->pid(), SIGKILL);
  rig.daemon->stop();
  // The pendant notices: ffctl teach ends (with "forcefreed went away", or by SIGPIPE).
  for (int i = 0; i < 300 && teach->running(); ++i) std::this_thread::sleep_for(100ms);
  EXPECT_FALSE(teach->running()) << teach->output();
  // Every drive trips its watchdog and brakes.
  json st;
  bool all_tripped = false;
  for (int i = 0; i < 60 && !all_tripped; ++i) {
    std::this_thread::sleep_for(250ms);
    st = rig.sim_state();
    all_tripped = st.is_object();
    for (const auto& d : st.value("drives", json::array())) all_tripped = all_tripped && d.value("watchdog_trips", 0) >= 1;
  }
  ASSERT_TRUE(all_tripped) << st.dump();
  for (std::size_t j = 0; j < st["drives"].size(); ++j) {
    EXPECT_EQ(st["drives"][j].value("state", ""), "fault") << st["drives"][j].dump();
    EXPECT_TRUE(st["brakes"][j].get<bool>()) << "joint " << j + 1 << " not braked";
  }
  const double t_tripped = realtime_s();
  // A restart: up without torque.
  rig.start_daemon("pendant2");
  const json s = rig.status();
  ASSERT_TRUE(s.is_object());
  const std::string m = s.value("mode", "");
  EXPECT_TRUE(m == "disabled" || m == "fault") << s.dump();
  for (const auto& d : s["drives"]) EXPECT_FALSE(d["enabled"].get<bool>()) << d.dump();
  std::this_thread::sleep_for(1s);
  for (const auto& d : rig.status()["drives"]) EXPECT_FALSE(d["enabled"].get<bool>()) << d.dump();  // still none
  if (m == "fault") {  // the drives' watchdog fault: reset, as an operator would
    EXPECT_TRUE(rig.reset_until_ok()) << rig.events();
  }
  EXPECT_TRUE(rig.wait_mode("disabled")) << rig.events();
  const double t_hold = realtime_s();
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0) << rig.events();
  EXPECT_TRUE(rig.wait_mode("hold")) << rig.events();
  rig.daemon->stop();
  const CandumpLog log = rig.stop_dump();
  check_cyclic(rig, log, cyclic_window(log, rig, t0, t_kill), "hold, teach until the kill");
  // On the bus, from the restart until the operator's hold: the drives report (TPDO1), and
  // none of them in Operation enabled.
  for (const auto& [node, iface] : rig.node_bus) {
    std::size_t tpdos = 0, enabled = 0;
    for (const auto& f : log.frames)
      if (f.t_s > t_tripped && f.t_s < t_hold && f.frame.can_id == co::tpdo_id(0, static_cast<std::uint8_t>(node)) && f.frame.len >= 2) {
        ++tpdos;
        enabled += cia::decode_state(static_cast<std::uint16_t>(co::get_le(f.frame.data, 2))) == cia::State::OperationEnabled;
      }
    EXPECT_GT(tpdos, 0u) << "node " << node << ": no TPDO1 after the restart";
    EXPECT_EQ(enabled, 0u) << "node " << node << ": Operation enabled after the restart, before hold";
  }
  // After the last SYNC of the killed daemon: every node's communication EMCY (the drive's
  // quick stop by its watchdog), and no SYNC/RPDO until the restart.
  for (const auto& [node, iface] : rig.node_bus) {
    const double last = vmtest::last_sync_s(log, iface, {t0, t_tripped});
    ASSERT_GT(last, t0);
    bool emcy = false;
    for (const auto& e : vmtest::emcys(log, {last, t_tripped})) emcy = emcy || (e.node == node && (e.code & 0xFF00U) == 0x8100U);
    EXPECT_TRUE(emcy) << "node " << node << ": no communication EMCY (0x81xx) after the last SYNC";
    std::size_t rpdos = 0;
    for (const auto& f : log.frames)
      rpdos += f.t_s > last && f.t_s <= t_tripped && f.iface == iface && co::classify(f.frame.can_id).kind == co::CobKind::Rpdo;
    EXPECT_EQ(rpdos, 0u) << iface << ": RPDOs after the daemon died";
  }
}

// `ip link set vcan0 down` in hold: the daemon faults, and bus_down is a present cause naming
// vcan0 for as long as it is down, so reset is refused with that reason; after `up` the drives
// on vcan0 are re-configured while the torque is off, reset clears the fault, and hold works
// again.
TEST_P(HilVcan, vcan0_down_in_hold_faults_with_the_bus_as_cause_and_recovers_after_up) {
  VcanRig rig(GetParam());
  const double t0 = realtime_s();
  rig.start_all();
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0);
  ASSERT_TRUE(rig.wait_mode("hold"));
  std::this_thread::sleep_for(500ms);
  const double t_down = realtime_s();
  const RunResult down = run({"/bin/sh", "-c", "ip link set vcan0 down"});
  ASSERT_EQ(down.rc, 0) << down.out << down.err;
  const double t_is_down = realtime_s();
  struct Up {
    ~Up() { (void)run({"/bin/sh", "-c", "ip link set vcan0 up"}); }
  } up_on_exit;
  ASSERT_TRUE(rig.wait_mode("fault", 30s)) << rig.events();
  const json s = rig.status();
  std::printf("  vcan0 down: fault_latched %s, fault_causes %s, fault_reason %s\n", s["fault_latched"].dump().c_str(),
              s["fault_causes"].dump().c_str(), s["fault_reason"].dump().c_str());
  EXPECT_NE(s["fault_latched"].dump().find("bus_down"), std::string::npos) << s.dump() << rig.events();
  // Present at once and for as long as vcan0 is down (it was empty here before: a reset in
  // the first second was accepted and the cycle faulted again on data_lost later).
  for (int i = 0; i < 3; ++i) {
    const json si = rig.status();
    EXPECT_NE(si["fault_causes"].dump().find("bus_down"), std::string::npos) << si.dump();
    EXPECT_EQ(si.value("fault_reason", json()).dump(), "\"bus_down: vcan0 is down\"") << si.dump();
    const RunResult refused = rig.ffctl({"reset"});
    EXPECT_EQ(refused.rc, 3) << refused.out << refused.err << rig.events();  // vcan0 still down
    // With the reason; or, once every drive has been silent for the data-lost budget (one
    // bus: all of them), while the daemon pauses the cycle to probe its lost drives.
    const std::string said = refused.out + refused.err;
    const bool named = said.find("bus_down: vcan0 is down") != std::string::npos;
    const bool probing = said.find("re-configuring drives") != std::string::npos;
    EXPECT_TRUE(named || (i > 0 && probing)) << said;
    EXPECT_EQ(rig.mode(), "fault");
    for (int k = 0; k < 10; ++k) {  // in every status between (about every cycle)
      std::this_thread::sleep_for(50ms);
      const json sk = rig.status();
      EXPECT_NE(sk["fault_causes"].dump().find("bus_down"), std::string::npos) << sk.dump();
    }
  }
  const double t_up_cmd = realtime_s();
  const RunResult up = run({"/bin/sh", "-c", "ip link set vcan0 up"});
  ASSERT_EQ(up.rc, 0) << up.out << up.err;
  const double t_up = realtime_s();
  ASSERT_TRUE(rig.reset_until_ok()) << rig.events() << rig.daemon->output();
  EXPECT_TRUE(rig.wait_mode("disabled"));
  ASSERT_EQ(rig.ffctl({"mode", "hold"}).rc, 0) << rig.events();
  ASSERT_TRUE(rig.wait_mode("hold")) << rig.events();
  const json s2 = rig.wait_all_enabled(true);
  for (const auto& d : s2["drives"]) EXPECT_TRUE(d["enabled"].get<bool>()) << d.dump();
  const double t_end = realtime_s();
  rig.daemon->stop();
  const CandumpLog log = rig.stop_dump();
  check_cyclic(rig, log, cyclic_window(log, rig, t0, t_down), "before vcan0 down");
  // Nothing on vcan0 while it was down (candump -D kept recording).
  std::size_t on_vcan0 = 0;
  for (const auto& f : log.frames) on_vcan0 += f.iface == "vcan0" && f.t_s > t_is_down && f.t_s < t_up_cmd;
  EXPECT_EQ(on_vcan0, 0u);
  // After up the cycle runs on vcan0 again and its drives are back in Operation enabled.
  const double restart = vmtest::last_sync_s(log, "vcan0", {t_up, t_end});
  EXPECT_GT(restart, t_up) << "no SYNC on vcan0 after up";
  for (const int node : rig.nodes_on("vcan0"))
    EXPECT_EQ(last_state(log, node, {t_up, t_end}), cia::State::OperationEnabled) << "node " << node << " after up and hold";
}

INSTANTIATE_TEST_SUITE_P(Layouts, HilVcan,
                         ::testing::Values(Layout{"one_bus", {"vcan0"}}, Layout{"three_buses", {"vcan0", "vcan1", "vcan2"}}),
                         [](const ::testing::TestParamInfo<Layout>& i) { return i.param.name; });

}  // namespace
}  // namespace ff::hil
