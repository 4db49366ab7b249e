// forcefreed: the daemon (DESIGN.md "Shape", "Contracts").
//
//   forcefreed --config FILE --check            validate: 0 valid, 2 invalid (FILE:LINE:COL: ...)
//   forcefreed --config FILE [--bus BUS] [--socket PATH] [--status-socket PATH] [--no-rt] ...
//
// Threads (one process):
//   RT cycle      SCHED_FIFO (rt/rt_thread.hpp): daemon::RtLoop -> ControlCycle::step() every
//                 period: bus I/O and the clock only, no allocation, no locks.
//   pendant       daemon::PendantServer: both Unix sockets, JSON, commands into the cycle's
//                 ring, replies and events out of it, status from the seqlock.
//   recorder      daemon::Recorder: drains telemetry, writes log v1 and flight-recorder logs.
//   main          signals (signalfd), the systemd notifier (READY, STATUS, WATCHDOG only
//                 while the cycle advances), shutdown.
// Torque is never enabled automatically: the cycle starts in `disabled` and only a pendant
// command enables the drives. If real-time setup fails the daemon runs, says so loudly and
// refuses to enable the drives unless --no-rt was given.
#include "config/robot_loader.hpp"
#include "daemon/cycle.hpp"
#include "daemon/master_drive_io.hpp"
#include "daemon/notify.hpp"
#include "daemon/pendant_server.hpp"
#include "daemon/recorder.hpp"
#include "daemon/rt_loop.hpp"
#include "rt/rt_thread.hpp"
#include "forcefree/version.hpp"

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <grp.h>
#include <iostream>
#include <poll.h>
#include <string>
#include <string_view>
#include <sys/signalfd.h>
#include <thread>
#include <unistd.h>

namespace {

constexpr int kExitOk = 0, kExitRuntime = 1, kExitInvalid = 2;

void usage(std::FILE* to) {
  std::fputs(
      "usage: forcefreed --config FILE [--check] [--bus BUS] [--socket PATH] [--no-rt] [options]\n"
      "       forcefreed --help | --help-config | --version\n"
      "  --config FILE         robot file (config/robots/*.yaml)\n"
      "  --check               validate FILE and exit: 0 valid, 2 invalid (FILE:LINE:COL: message)\n"
      "  --bus BUS             socketcan:IFACE[,IFACE...] or sim:NAME (default socketcan:can0)\n"
      "  --socket PATH         teach-pendant socket (default /run/forcefree/pendant.sock)\n"
      "  --status-socket PATH  read-only status socket (default: next to --socket, status.sock)\n"
      "  --group NAME          group allowed to move the arm and change parameters (default forcefree)\n"
      "  --log-dir DIR         recorder logs (default $STATE_DIRECTORY/logs, else /var/lib/forcefree/logs)\n"
      "  --priority N          SCHED_FIFO priority of the cycle (default 80)\n"
      "  --cpu N               pin the cycle to CPU N (default: no affinity)\n"
      "  --period-us N         cycle period (default 1000)\n"
      "  --max-missed N        consecutive cycles without drive data before a fault (default 3)\n"
      "  --overrun-budget N    deadlines the cycle may miss at once before a fault (default 5)\n"
      "  --no-rt               development: allow enabling drives without real-time scheduling\n"
      "  --help-config         print the robot-file schema\n"
      "  --version             print the version (project version and git commit)\n",
      to);
}

struct Options {
  std::string config, bus = "socketcan:can0", socket = "/run/forcefree/pendant.sock", status_socket, group = "forcefree",
              log_dir;
  bool check = false, no_rt = false;
  int priority = 80, cpu = -1, period_us = 1000, max_missed = 3, overrun_budget = 5;
};

// 0: parsed; otherwise the exit code.
int parse(int argc, char** argv, Options& o) {
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    auto value = [&](std::string& out) {
      if (i + 1 >= argc) return false;
      out = argv[++i];
      return true;
    };
    auto number = [&](int& out, int lo, int hi) {
      std::string v;
      if (!value(v)) return false;
      char* end = nullptr;
      const long x = std::strtol(v.c_str(), &end, 10);
      if (end == v.c_str() || *end != '\0' || x < lo || x > hi) return false;
      out = static_cast<int>(x);
      return true;
    };
    bool ok = true;
    if (arg == "--help" || arg == "-h") {
      usage(stdout);
      return -1;
    } else if (arg == "--help-config") {
      std::cout << ff::config::robot_schema_doc();
      return -1;
    } else if (arg == "--version") {
      std::cout << "forcefreed " << ff::kVersionText << "\n";
      return -1;
    } else if (arg == "--check") {
      o.check = true;
    } else if (arg == "--no-rt") {
      o.no_rt = true;
    } else if (arg == "--config") {
      ok = value(o.config);
    } else if (arg == "--bus") {
      ok = value(o.bus);
    } else if (arg == "--socket") {
      ok = value(o.socket);
    } else if (arg == "--status-socket") {
      ok = value(o.status_socket);
    } else if (arg == "--group") {
      ok = value(o.group);
    } else if (arg == "--log-dir") {
      ok = value(o.log_dir);
    } else if (arg == "--priority") {
      ok = number(o.priority, 1, 99);
    } else if (arg == "--cpu") {
      ok = number(o.cpu, 0, 1023);
    } else if (arg == "--period-us") {
      ok = number(o.period_us, 100, 100000);
    } else if (arg == "--max-missed") {
      ok = number(o.max_missed, 1, 1000);
    } else if (arg == "--overrun-budget") {
      ok = number(o.overrun_budget, 1, 100000);
    } else {
      std::cerr << "forcefreed: unknown argument '" << arg << "'\n";
      usage(stderr);
      return kExitInvalid;
    }
    if (!ok) {
      std::cerr << "forcefreed: " << arg << " needs a value"
                << (arg == "--priority" || arg == "--cpu" || arg == "--period-us" || arg == "--max-missed" || arg == "--overrun-budget"
                       ? " (a number in range)"
                       : "") << "\n";
      usage(stderr);
      return kExitInvalid;
    }
  }
  if (o.config.empty()) {
    std::cerr << "forcefreed: --config FILE is required\n";
    usage(stderr);
    return kExitInvalid;
  }
  if (o.status_socket.empty()) {
    const auto slash = o.socket.rfind('/');
    o.status_socket = (slash == std::string::npos ? std::string() : o.socket.substr(0, slash + 1)) + "status.sock";
  }
  if (o.log_dir.empty()) {
    const char* state = std::getenv("STATE_DIRECTORY");  // systemd StateDirectory=
    o.log_dir = std::string(state ? state : "/var/lib/forcefree") + "/logs";
  }
  return 0;
}

int check_only(const ff::model::RobotDescription& robot) {
  double mass_kg = 0.0;
  for (const auto& j : robot.joints) mass_kg += j.mass_kg;
  char mass[32];
  std::snprintf(mass, sizeof mass, "%.1f", mass_kg);
  std::cout << robot.name << ": " << robot.joints.size() << " joints, total mass " << mass << " kg";
  if (robot.payload.mass_kg > 0.0) std::cout << " + payload " << robot.payload.mass_kg << " kg";
  std::cout << ", OK\n";
  return kExitOk;
}

gid_t lookup_group(const std::string& name) {
  if (name.empty()) return static_cast<gid_t>(-1);
  group g{};
  group* out = nullptr;
  char buf[4096];
  if (getgrnam_r(name.c_str(), &g, buf, sizeof buf, &out) != 0 || out == nullptr) return static_cast<gid_t>(-1);
  return out->gr_gid;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace ff;
  Options opt;
  if (const int rc = parse(argc, argv, opt); rc != 0) return rc < 0 ? kExitOk : rc;

  const config::LoadResult r = config::load_robot_file(opt.config);
  if (!r.robot) {
    std::cerr << config::format_errors(r.errors);
    return kExitInvalid;
  }
  if (opt.check) return check_only(*r.robot);
  std::string err;
  const std::optional<model::Model> model = model::Model::build(*r.robot, &err);
  if (!model) {
    std::cerr << opt.config << ": " << err << "\n";
    return kExitInvalid;
  }

  // Signals go to a signalfd read by this thread; every other thread inherits the mask.
  sigset_t sigs;
  sigemptyset(&sigs);
  sigaddset(&sigs, SIGINT);
  sigaddset(&sigs, SIGTERM);
  if (pthread_sigmask(SIG_BLOCK, &sigs, nullptr) != 0) return kExitRuntime;
  const int sfd = signalfd(-1, &sigs, SFD_CLOEXEC);
  if (sfd < 0) {
    std::perror("forcefreed: signalfd");
    return kExitRuntime;
  }

  // Drives: open the buses, configure, leave them disabled.
  daemon::MasterDriveIoOptions mo;
  mo.master.stop_after_missed = static_cast<std::uint32_t>(opt.max_missed);  // comm events = data_lost's rule
  std::unique_ptr<daemon::MasterDriveIo> io = daemon::make_master_drive_io(*r.robot, opt.bus, mo, err);
  if (!io) {
    std::cerr << "forcefreed: " << opt.bus << ": " << err << "\n";
    return kExitRuntime;
  }
  if (!io->bring_up(err)) {
    std::cerr << "forcefreed: " << opt.bus << ": drive start-up failed: " << err << "\n";
    return kExitRuntime;
  }

  daemon::CycleConfig cc;
  cc.period = std::chrono::microseconds(opt.period_us);
  cc.max_missed_cycles = static_cast<std::uint32_t>(opt.max_missed);
  cc.overrun_budget = opt.overrun_budget;
  // Heap: the telemetry ring alone is several MB. rt_ok is decided once the RT thread runs.
  auto cycle = std::make_unique<daemon::ControlCycle>(*model, *io, cc, false);
  daemon::Recorder recorder(cycle->telemetry(), *model, opt.log_dir);
  recorder.start_thread();

  daemon::PendantConfig pc;
  pc.pendant_socket = opt.socket;
  pc.status_socket = opt.status_socket;
  pc.control_gid = lookup_group(opt.group);
  pc.waypoint_dir = opt.log_dir + "/../waypoints";
  for (const auto& j : r.robot->joints) {
    pc.joint_names.push_back(j.name);
    pc.node_ids.push_back(j.node_id);
  }
  daemon::PendantServer pendant(*cycle, *model, &recorder, pc);

  // The RT thread waits for `go` so that rt_ok is set before its first cycle.
  daemon::RtLoop loop(*cycle, std::chrono::microseconds(opt.period_us));
  std::atomic<bool> go{false}, stop{false};
  rt::RtConfig rc;
  rc.priority = opt.priority;
  rc.cpu = opt.cpu;
  rt::RtReport report;
  rt::RtThread thread;
  if (!thread.start(rc, [&] {
        while (!go.load(std::memory_order_acquire)) std::this_thread::sleep_for(std::chrono::milliseconds(1));
        loop.run(stop);
      }, /*allow_non_rt=*/true, report)) {
    std::cerr << "forcefreed: cannot start the cycle thread: " << report.summary() << "\n";
    return kExitRuntime;
  }
  const bool rt_ok = (report.realtime && report.memory_locked) || opt.no_rt;
  if (!report.realtime || !report.memory_locked) {
    std::cerr << "forcefreed: WARNING: real-time setup incomplete (" << report.summary() << "): "
              << (opt.no_rt ? "--no-rt given, drives may be enabled anyway (development only)"
                            : "drives will NOT be enabled; fix LimitRTPRIO/LimitMEMLOCK or run with --no-rt for development")
              << "\n";
  }
  cycle->set_rt_ok(rt_ok);
  go.store(true, std::memory_order_release);

  // Ready means every drive has answered: wait (at most 2 s) for fresh data from all.
  for (int i = 0; i < 200; ++i) {
    daemon::Status st;
    bool all = cycle->status().load(st);
    for (int j = 0; all && j < model->joints(); ++j) all = (st.last.flags[j] & daemon::kJointFresh) != 0;
    if (all) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }

  if (!pendant.start(&err)) {
    std::cerr << "forcefreed: " << err << "\n";
    stop = true;
    thread.join();
    return kExitRuntime;
  }
  std::fprintf(stderr, "forcefreed: ready: %s, %d joints on %s, pendant %s, status %s, logs %s, %s\n", model->name().c_str(),
               model->joints(), opt.bus.c_str(), opt.socket.c_str(), opt.status_socket.c_str(), opt.log_dir.c_str(),
               report.summary().c_str());
  daemon::notify_ready();

  // Notifier: WATCHDOG=1 only while the cycle advances; STATUS= once a second.
  std::chrono::microseconds wd{0};
  const bool watchdog = daemon::watchdog_enabled(&wd);
  std::uint64_t last_cycles = 0;
  int ticks = 0;
  for (;;) {
    pollfd p{sfd, POLLIN, 0};
    const int n = poll(&p, 1, watchdog ? static_cast<int>(std::max<std::int64_t>(wd.count() / 4000, 10)) : 100);
    if (n > 0) {
      signalfd_siginfo si{};
      if (read(sfd, &si, sizeof si) == static_cast<ssize_t>(sizeof si)) {
        std::fprintf(stderr, "forcefreed: signal %u: stopping\n", si.ssi_signo);
        break;
      }
    }
    const std::uint64_t c = loop.cycles();
    if (c != last_cycles && watchdog) daemon::notify_watchdog();
    last_cycles = c;
    if (++ticks % 10 == 0) {
      daemon::Status st;
      if (cycle->status().load(st)) {
        char line[160];
        std::snprintf(line, sizeof line, "mode %s, cycles %llu, overruns %llu, wake-up p99.9 %.0f us",
                      std::string(daemon::mode_name(st.last.mode)).c_str(), static_cast<unsigned long long>(c),
                      static_cast<unsigned long long>(st.overruns), loop.wakeup_latency().percentile_us(0.999));
        daemon::notify_status(line);
      }
    }
  }

  // Shutdown: pendants first (they release the enabling device), then a disable request
  // through the ring the server no longer uses, a few cycles for the brakes, the RT thread,
  // and the drives back to Switch on disabled.
  daemon::notify_stopping();
  pendant.stop();
  daemon::Command off;
  off.kind = daemon::CommandKind::set_mode;
  off.mode = daemon::Mode::disabled;
  cycle->commands().push(off);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  stop = true;
  thread.join();
  int rc_exit = kExitOk;
  if (!io->shut_down(err)) {
    std::cerr << "forcefreed: drive shutdown: " << err << "\n";
    rc_exit = kExitRuntime;
  }
  recorder.stop_thread();
  std::string closed;
  if (recorder.stats().recording && recorder.stop(&closed)) std::fprintf(stderr, "forcefreed: log closed: %s\n", closed.c_str());
  std::fprintf(stderr, "forcefreed: stopped after %llu cycles\n", static_cast<unsigned long long>(loop.cycles()));
  close(sfd);
  return rc_exit;
}
