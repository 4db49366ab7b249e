// tools/ffctl as a process against the in-process pendant server (pendant_test_rig.hpp):
// readable output, --json, the exit codes 0/1/2/3, watch --once and teach with Ctrl-C.
#include "pendant_test_rig.hpp"

#include "config/robot_loader.hpp"
#include "daemon/reload.hpp"

#include <algorithm>
#include <fstream>

#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

extern char** environ;

namespace ff::daemon {
namespace {

using testing::LineClient;
using testing::ServerRig;
using testing::json;
using namespace std::chrono_literals;

struct Proc {
  pid_t pid = -1;
  int out = -1, err = -1;
};

Proc spawn(const std::vector<std::string>& args) {
  int o[2], e[2];
  if (pipe(o) != 0 || pipe(e) != 0) throw std::runtime_error("pipe");
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, o[1], 1);
  posix_spawn_file_actions_adddup2(&fa, e[1], 2);
  posix_spawn_file_actions_addclose(&fa, o[0]);
  posix_spawn_file_actions_addclose(&fa, e[0]);
  std::vector<std::string> all{FFCTL_EXE};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  Proc p;
  if (posix_spawn(&p.pid, FFCTL_EXE, &fa, nullptr, argv.data(), environ) != 0) throw std::runtime_error("spawn");
  posix_spawn_file_actions_destroy(&fa);
  close(o[1]);
  close(e[1]);
  p.out = o[0];
  p.err = e[0];
  return p;
}

struct Result {
  int rc;
  std::string out, err;
};

std::string slurp(int fd) {
  std::string s;
  char b[4096];
  ssize_t r;
  while ((r = read(fd, b, sizeof b)) > 0) s.append(b, static_cast<size_t>(r));
  close(fd);
  return s;
}

// Reads what the process printed until something arrived or timeout_ms passed.
std::string first_output(const Proc& p, int timeout_ms = 5000) {
  pollfd f{p.out, POLLIN, 0};
  std::string s;
  if (poll(&f, 1, timeout_ms) > 0) {
    char b[4096];
    const ssize_t r = read(p.out, b, sizeof b);
    if (r > 0) s.assign(b, static_cast<size_t>(r));
  }
  return s;
}

Result finish(Proc p, std::string seen = "") {
  Result r;
  r.out = seen + slurp(p.out);  // small outputs: the pipes do not fill
  r.err = slurp(p.err);
  int st = 0;
  waitpid(p.pid, &st, 0);
  r.rc = WIFEXITED(st) ? WEXITSTATUS(st) : 100 + WTERMSIG(st);
  return r;
}

Result ffctl(const ServerRig& rig, std::vector<std::string> args) {
  args.insert(args.begin(), {"--socket", rig.pendant});
  return finish(spawn(args));
}

TEST(Ffctl, status_prints_a_table_and_json_has_the_contract_keys) {
  ServerRig rig;
  Result r = ffctl(rig, {"status"});
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("mode disabled"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("J6"), std::string::npos) << r.out;
  r = ffctl(rig, {"--json", "status"});
  ASSERT_EQ(r.rc, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["mode"], "disabled");
  EXPECT_EQ(j["drives"].size(), 6u);
}

TEST(Ffctl, exit_codes_follow_the_contract) {
  ServerRig rig;
  EXPECT_EQ(ffctl(rig, {"version"}).rc, 0);
  EXPECT_EQ(ffctl(rig, {"mode", "fly"}).rc, 2);
  EXPECT_EQ(ffctl(rig, {"set", "k", "abc"}).rc, 2);
  EXPECT_EQ(ffctl(rig, {"frobnicate"}).rc, 2);
  EXPECT_EQ(ffctl(rig, {"identify", "steps"}).rc, 2);  // no --joints
  EXPECT_EQ(ffctl(rig, {"identify", "steps", "--joints", "1,x"}).rc, 2);
  EXPECT_EQ(ffctl(rig, {"waypoint", "save"}).rc, 2);
  EXPECT_EQ(ffctl(rig, {"--bogus", "status"}).rc, 2);
  EXPECT_EQ(ffctl(rig, {"identify", "steps", "--joints", "1"}).rc, 3);  // not in hold: refused
  const Result refused = ffctl(rig, {"mode", "teach"});
  EXPECT_EQ(refused.rc, 3);
  EXPECT_NE(refused.err.find("enable first"), std::string::npos) << refused.err;
  const Result gone = finish(spawn({"--socket", rig.dir + "/nothing.sock", "status"}));
  EXPECT_EQ(gone.rc, 1);
  EXPECT_NE(gone.err.find("systemctl status forcefreed"), std::string::npos) << gone.err;
  // Control commands on the status socket: permission_denied -> refused, and the hint names
  // the control group.
  const Result denied = finish(spawn({"--socket", rig.status, "mode", "hold"}));
  EXPECT_EQ(denied.rc, 3);
  EXPECT_NE(denied.err.find("group"), std::string::npos) << denied.err;
  EXPECT_NE(denied.err.find("forcefree"), std::string::npos) << denied.err;
  // An argument error is one line plus a hint, not the whole usage (issue 12).
  const Result bad = ffctl(rig, {"mode", "fly"});
  EXPECT_EQ(bad.err.find("usage:"), std::string::npos) << bad.err;
  EXPECT_EQ(std::count(bad.err.begin(), bad.err.end(), '\n'), 2) << bad.err;
  EXPECT_NE(bad.err.find("hint: ffctl --help"), std::string::npos) << bad.err;
}

// ffctl reload -> the server's reload command -> daemon/reload.hpp against the running cycle:
// a valid file is taken (exit 0, "reloaded: ..."), a bad one refused with FILE:LINE:COL (exit 3)
// and the running model kept.
TEST(Ffctl, reload_takes_a_valid_file_and_refuses_a_bad_one_with_file_line_col) {
  struct Forward : ReloadControl {
    ReloadControl* to = nullptr;
    bool reload(std::string* m) override { return to->reload(m); }
  } forward;
  PendantConfig pc;
  pc.reload = &forward;
  ServerRig rig(pc);
  const std::string robot = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";
  const config::LoadResult lr = config::load_robot_file(robot);
  ASSERT_TRUE(lr.robot);
  const std::string path = rig.dir + "/robot.yaml";
  std::filesystem::copy_file(robot, path);
  Reloader reloader(*rig.cycle, path, *lr.robot, 30s);
  forward.to = &reloader;

  const Result ok = ffctl(rig, {"reload"});
  EXPECT_EQ(ok.rc, 0) << ok.err;
  EXPECT_NE(ok.out.find("reloaded: " + path + ": industrial-6kg-1400mm, 6 joints"), std::string::npos) << ok.out;
  const model::Model* running = &rig.cycle->model();

  std::ofstream(path) << "robot: {name: broken\n";
  const Result bad = ffctl(rig, {"reload"});
  EXPECT_EQ(bad.rc, 3) << bad.out;
  EXPECT_NE(bad.err.find(path + ":"), std::string::npos) << bad.err;
  EXPECT_EQ(&rig.cycle->model(), running);
}

TEST(Ffctl, commands_reach_the_cycle) {
  ServerRig rig;
  EXPECT_EQ(ffctl(rig, {"set", "k", "0.8"}).rc, 0);
  EXPECT_EQ(ffctl(rig, {"set", "static-friction", "1", "dither"}).rc, 0);
  EXPECT_EQ(ffctl(rig, {"lock", "2"}).rc, 0);
  EXPECT_EQ(ffctl(rig, {"mode", "hold"}).rc, 0);
  std::this_thread::sleep_for(50ms);
  EXPECT_EQ(ffctl(rig, {"waypoint", "add"}).rc, 0);
  const Result st = ffctl(rig, {"status"});
  EXPECT_NE(st.out.find("locked 2"), std::string::npos) << st.out;
  const Result l = ffctl(rig, {"waypoint", "list"});
  EXPECT_NE(l.out.find("  1 "), std::string::npos) << l.out;
  EXPECT_EQ(ffctl(rig, {"record", "start"}).rc, 0);
  EXPECT_EQ(ffctl(rig, {"record", "start"}).rc, 3);
  EXPECT_EQ(ffctl(rig, {"estop"}).rc, 0);
  std::this_thread::sleep_for(20ms);
  EXPECT_EQ(ffctl(rig, {"reset"}).rc, 0);
  const Result ev = ffctl(rig, {"events"});
  EXPECT_NE(ev.out.find("mode_changed"), std::string::npos) << ev.out;
  LineClient c(rig.pendant);
  const json s = c.cmd("status");
  EXPECT_NEAR(s["k"].get<double>(), 0.8, 1e-12);
  EXPECT_EQ(s["drives"][0]["static_friction"], "dither");
  EXPECT_EQ(s["drives"][1]["locked"], false);  // the estop's fault cleared the lock
}

TEST(Ffctl, watch_once_prints_one_table) {
  ServerRig rig;
  const Result r = finish(spawn({"--socket", rig.status, "watch", "--once"}));
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("pos[deg]"), std::string::npos);
  EXPECT_EQ(r.out.find("\x1b["), std::string::npos);  // no escapes with --once
  // The estimated flange wrench (issue 11): force and moment with their band and the condition.
  const std::size_t w = r.out.find("wrench F ");
  ASSERT_NE(w, std::string::npos) << r.out;
  const std::string line = r.out.substr(w, r.out.find('\n', w) - w);
  EXPECT_NE(line.find(" N  +- "), std::string::npos) << line;
  EXPECT_NE(line.find(" Nm  +- "), std::string::npos) << line;
  EXPECT_NE(line.find("cond "), std::string::npos) << line;
  EXPECT_EQ(line.find("nan"), std::string::npos) << line;  // every number came from status
}

TEST(Ffctl, watch_exits_1_when_the_daemon_goes_away_and_0_on_ctrl_c) {
  ServerRig rig;
  // Waits for the first frame, not a fixed time: a loaded CI machine starts processes slowly.
  Proc w = spawn({"--socket", rig.status, "watch", "--rate", "20"});
  std::string seen = first_output(w);
  kill(w.pid, SIGINT);
  Result r = finish(w, seen);
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("\x1b[H"), std::string::npos);  // it refreshed in place
  w = spawn({"--socket", rig.status, "watch"});
  seen = first_output(w);
  rig.server->stop();
  r = finish(w, seen);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("went away"), std::string::npos) << r.err;
}

TEST(Ffctl, help_is_available_for_every_command) {
  ServerRig rig;
  for (const char* c : {"status", "teach", "identify", "waypoint"}) {
    const Result r = ffctl(rig, {c, "--help"});
    EXPECT_EQ(r.rc, 0) << c;
    EXPECT_NE(r.out.find("usage: ffctl"), std::string::npos);
  }
}

TEST(Ffctl, teach_holds_the_enabling_device_until_ctrl_c_then_holds) {
  ServerRig rig;
  ASSERT_EQ(ffctl(rig, {"mode", "hold"}).rc, 0);
  std::this_thread::sleep_for(50ms);
  Proc p = spawn({"--socket", rig.pendant, "teach"});
  LineClient obs(rig.status);
  const std::string seen = first_output(p);  // the first table: teach was accepted
  std::this_thread::sleep_for(500ms);         // well beyond the 200 ms keepalive timeout
  EXPECT_EQ(obs.cmd("status")["mode"], "teach");
  kill(p.pid, SIGINT);
  const Result r = finish(p, seen);
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("released"), std::string::npos);
  const json s = obs.cmd("status");
  EXPECT_EQ(s["mode"], "hold");
  EXPECT_EQ(s["enabling"]["held"], false);
}

}  // namespace
}  // namespace ff::daemon
