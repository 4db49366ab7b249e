// forcefreed: the daemon (docs/design.md "Shape", "Contracts").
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
//   main          signals (signalfd; SIGHUP reloads --config: daemon/reload.hpp), the systemd notifier (READY, STATUS, WATCHDOG only
//                 while the cycle advances), shutdown.
// Torque is never enabled automatically: the cycle starts in `disabled` and only a pendant
// command enables the drives. If real-time setup fails the daemon runs, says so loudly and
// refuses to enable the drives unless --no-rt was given.
//
// Drives that are not there (drive power comes up after the PC, review hole 7): the daemon
// does not exit. It listens on both sockets, sends READY=1, and retries the drive start-up
// every --drive-retry-ms; `status` answers mode "starting" with drives_note "waiting for
// drives: joints 1-6 not answering", STATUS= says the same, commands for the cycle are
// refused with that note. Once every drive answers the cycle starts, in `disabled`.
// Drives found in Fault then (daemon/startup_faults.hpp): a communication/watchdog fault
// (0x81xx, 0x8250) is what a killed daemon leaves behind, and gets a CiA 402 fault reset to
// Switch on disabled (journal line at notice naming joint and code; torque stays off); any
// other code stays, and the cycle starts in fault (drive) until the operator resets it.
// A drive that vanishes and comes back while the daemon runs (a drive rebooted, ffsim
// restarted: review hole 12) leaves the cycle in fault with data_lost; while the cycle is in
// fault or disabled (torque off) the main thread stops the cycle thread for a moment, asks
// the lost drives (SDO 0x1000), and when all answer configures the drives again and restarts
// the cycle: `reset` then clears the fault. Never in hold, teach, play or identify.
//
// Journal: stderr lines carry sd-daemon priority prefixes under systemd (daemon/journal.hpp):
// faults and fatal errors at err, degraded operation at warning, progress at info.
#include "config/robot_loader.hpp"
#include "daemon/cycle.hpp"
#include "daemon/journal.hpp"
#include "daemon/master_drive_io.hpp"
#include "daemon/notify.hpp"
#include "daemon/pendant_server.hpp"
#include "daemon/recorder.hpp"
#include "daemon/reload.hpp"
#include "daemon/rt_loop.hpp"
#include "drivers/canopen.hpp"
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
#include <sys/stat.h>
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
      "  --waypoint-dir DIR    waypoint save/load (default: next to the log folder, waypoints; created at start)\n"
      "  --recorder-min-free-kb N  refuse `record start` below N KiB free in the log folder (default 16384)\n"
      "  --drive-retry-ms N    drives absent or lost: retry their start-up every N ms (default 1000)\n"
      "  --pendant-priority N  SCHED_FIFO priority of the pendant.sock thread (default: cycle priority - 10;\n"
      "                        0: not real-time)\n"
      "  --priority N          SCHED_FIFO priority of the cycle (default 80)\n"
      "  --cpu N               pin the cycle to CPU N (default: no affinity)\n"
      "  --period-us N         cycle period (default 1000)\n"
      "  --max-missed N        consecutive cycles without drive data before a fault (default 3)\n"
      "  --overrun-budget N    deadlines the cycle may miss at once before a fault (default 5)\n"
      "  --keepalive-ms N      teach falls back to hold after N ms without an enabling keepalive (default 200)\n"
      "  --gravity-probe-deg N the gravity probe before the first teach after enable moves each joint\n"
      "                        N deg up and down in hold (default 1; 0: no probe, docs/teaching.md section 5)\n"
      "  --schedule S          bus schedule: sync-last (default: inputs since the last SYNC, law,\n"
      "                        RPDOs, SYNC; never waits on the bus) or wait (SYNC, wait for the\n"
      "                        TPDOs until 60 % of the period, law, RPDOs): daemon/rt_loop.hpp\n"
      "  --no-rt               development: allow enabling drives without real-time scheduling\n"
      "  --no-contact-detection  development: no contact stop (a plant slower than real time, e.g. in QEMU)\n"
      "  --help-config         print the robot-file schema\n"
      "  --version             print the version (project version and git commit)\n",
      to);
}

struct Options {
  std::string config, bus = "socketcan:can0", socket = "/run/forcefree/pendant.sock", status_socket, group = "forcefree",
              log_dir, waypoint_dir;
  bool check = false, no_rt = false;
  ff::daemon::BusSchedule schedule = ff::daemon::BusSchedule::sync_last;
  int priority = 80, cpu = -1, period_us = 1000, max_missed = 3, overrun_budget = 5, drive_retry_ms = 1000;
  int pendant_priority = -1;  // -1: priority - 10
  int recorder_min_free_kb = 16384;
  int keepalive_ms = 200;  // enabling keepalive timeout: teach -> hold
  int gravity_probe_deg = 1;  // GC2 amplitude (daemon/gravity_check.hpp)
  bool no_contact = false;    // development: contact detection off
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
    } else if (arg == "--no-contact-detection") {
      o.no_contact = true;
    } else if (arg == "--config") {
      ok = value(o.config);
    } else if (arg == "--schedule") {
      std::string v;
      ok = value(v) && (v == "sync-last" || v == "wait");
      if (ok) o.schedule = v == "wait" ? ff::daemon::BusSchedule::wait_for_inputs : ff::daemon::BusSchedule::sync_last;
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
    } else if (arg == "--waypoint-dir") {
      ok = value(o.waypoint_dir);
    } else if (arg == "--recorder-min-free-kb") {
      ok = number(o.recorder_min_free_kb, 0, 1 << 30);
    } else if (arg == "--drive-retry-ms") {
      ok = number(o.drive_retry_ms, 50, 600000);
    } else if (arg == "--pendant-priority") {
      ok = number(o.pendant_priority, 0, 98);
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
    } else if (arg == "--keepalive-ms") {
      ok = number(o.keepalive_ms, 50, 5000);
    } else if (arg == "--gravity-probe-deg") {
      ok = number(o.gravity_probe_deg, 0, 5);
    } else {
      std::cerr << "forcefreed: unknown argument '" << arg << "'\n";
      usage(stderr);
      return kExitInvalid;
    }
    if (!ok) {
      std::cerr << "forcefreed: " << arg << " needs a value"
                << (arg == "--priority" || arg == "--cpu" || arg == "--period-us" || arg == "--max-missed" || arg == "--overrun-budget" ||
                           arg == "--drive-retry-ms" || arg == "--pendant-priority" || arg == "--recorder-min-free-kb" || arg == "--keepalive-ms" ||
                           arg == "--gravity-probe-deg"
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
  // systemd StateDirectory=forcefree forcefree/logs ... sets $STATE_DIRECTORY to the
  // ':'-separated list of those folders: the first is the daemon's state folder.
  std::string state = "/var/lib/forcefree";
  if (const char* env = std::getenv("STATE_DIRECTORY"); env != nullptr && *env != '\0') {
    state = env;
    state = state.substr(0, state.find(':'));
  }
  if (o.log_dir.empty()) o.log_dir = state + "/logs";
  if (o.waypoint_dir.empty()) {
    // Next to the log folder: STATE/logs -> STATE/waypoints (the package's layout).
    std::string parent = o.log_dir;
    while (parent.size() > 1 && parent.back() == '/') parent.pop_back();
    const auto slash = parent.rfind('/');
    parent = slash == std::string::npos ? std::string(".") : (slash == 0 ? std::string("/") : parent.substr(0, slash));
    o.waypoint_dir = (parent == "/" ? std::string() : parent) + "/waypoints";
  }
  if (o.pendant_priority < 0) o.pendant_priority = std::max(1, o.priority - 10);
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

// mkdir -p with `mode` for the folders created here; false + *error on failure.
bool make_dirs(const std::string& path, mode_t mode, std::string* error) {
  for (std::size_t at = 1; at <= path.size(); ++at) {
    if (at != path.size() && path[at] != '/') continue;
    const std::string part = path.substr(0, at);
    if (::mkdir(part.c_str(), mode) != 0 && errno != EEXIST) {
      *error = "cannot create " + part + ": " + std::strerror(errno);
      return false;
    }
  }
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
    *error = path + " is not a folder";
    return false;
  }
  return true;
}

// "1-6", "3", "1, 3-4": joint numbers (1-based) as ranges.
std::string joint_ranges(const std::vector<int>& joints) {
  std::string out;
  for (std::size_t i = 0; i < joints.size();) {
    std::size_t k = i;
    while (k + 1 < joints.size() && joints[k + 1] == joints[k] + 1) ++k;
    if (!out.empty()) out += ", ";
    out += std::to_string(joints[i]);
    if (k > i) out += "-" + std::to_string(joints[k]);
    i = k + 1;
  }
  return out;
}

// Which of `drives` (0-based) answer an SDO read of 0x1000 (device type, CiA 301): the
// 1-based numbers of those that do not. Not RT; the cycle must not be running.
std::vector<int> silent_drives(ff::daemon::MasterDriveIo& io, const std::vector<int>& drives) {
  std::vector<int> silent;
  for (const int d : drives) {
    std::uint32_t v = 0;
    std::string e;
    if (!io.master().sdo_read(static_cast<std::size_t>(d), 0x1000, 0, v, e)) silent.push_back(d + 1);
  }
  return silent;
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
    std::cerr << ff::daemon::journal_prefix(3) << config::format_errors(r.errors);
    return kExitInvalid;
  }
  if (opt.check) return check_only(*r.robot);
  std::string err;
  const std::optional<model::Model> model = model::Model::build(*r.robot, &err);
  if (!model) {
    std::cerr << ff::daemon::journal_prefix(3) << opt.config << ": " << err << "\n";
    return kExitInvalid;
  }

  // Signals go to a signalfd read by this thread; every other thread inherits the mask.
  sigset_t sigs;
  sigemptyset(&sigs);
  sigaddset(&sigs, SIGINT);
  sigaddset(&sigs, SIGTERM);
  sigaddset(&sigs, SIGHUP);
  if (pthread_sigmask(SIG_BLOCK, &sigs, nullptr) != 0) return kExitRuntime;
  const int sfd = signalfd(-1, &sigs, SFD_CLOEXEC);
  if (sfd < 0) {
    std::perror("forcefreed: signalfd");
    return kExitRuntime;
  }

  using daemon::journal_prefix;
  // Drives: open the buses; configuring them may have to wait for drive power (below).
  daemon::MasterDriveIoOptions mo;
  mo.master.stop_after_missed = static_cast<std::uint32_t>(opt.max_missed);  // comm events = data_lost's rule
  mo.master.sync_last = opt.schedule == daemon::BusSchedule::sync_last;
  mo.master.period = std::chrono::microseconds(opt.period_us);  // bus-load budget, velocity filter, start-up pacing
  std::unique_ptr<daemon::MasterDriveIo> io = daemon::make_master_drive_io(*r.robot, opt.bus, mo, err);
  if (!io) {
    std::fprintf(stderr, "%sforcefreed: %s\n", journal_prefix(3), err.c_str());
    return kExitRuntime;
  }
  const int joints = model->joints();

  // Start-up warnings, also shown in status ("warnings").
  std::vector<std::string> warnings;
  auto warn = [&](const std::string& w) {
    std::fprintf(stderr, "%sforcefreed: WARNING: %s\n", journal_prefix(4), w.c_str());
    warnings.push_back(w);
  };
  const gid_t control_gid = lookup_group(opt.group);
  if (!opt.group.empty() && control_gid == static_cast<gid_t>(-1))
    warn("group '" + opt.group + "' (--group) does not exist: only root and the daemon's own user may control the arm");
  std::string dir_err;
  if (!make_dirs(opt.waypoint_dir, 0750, &dir_err)) warn("waypoint folder: " + dir_err + ": waypoint save/load will fail");
  if (!make_dirs(opt.log_dir, 0750, &dir_err)) warn("log folder: " + dir_err + ": recording will fail");

  daemon::CycleConfig cc;
  cc.period = std::chrono::microseconds(opt.period_us);
  cc.max_missed_cycles = static_cast<std::uint32_t>(opt.max_missed);
  cc.overrun_budget = opt.overrun_budget;
  cc.keepalive_timeout = std::chrono::milliseconds(opt.keepalive_ms);
  cc.gravity_check.probe_amplitude_rad = opt.gravity_probe_deg * (3.14159265358979323846 / 180.0);
  cc.contact_detection = !opt.no_contact;
  // Heap: the telemetry ring alone is several MB. rt_ok is decided once the RT thread runs.
  auto cycle = std::make_unique<daemon::ControlCycle>(*model, *io, cc, false);
  daemon::Recorder recorder(cycle->telemetry(), *model, opt.log_dir, 2000, std::uint64_t{1024} * static_cast<std::uint64_t>(opt.recorder_min_free_kb));
  recorder.start_thread();

  daemon::PendantConfig pc;
  pc.pendant_socket = opt.socket;
  pc.status_socket = opt.status_socket;
  pc.control_gid = control_gid;
  pc.waypoint_dir = opt.waypoint_dir;
  pc.pendant_rt_priority = opt.pendant_priority;
  for (const auto& j : r.robot->joints) {
    pc.joint_names.push_back(j.name);
    pc.node_ids.push_back(j.node_id);
  }
  daemon::Reloader reloader(*cycle, opt.config, *r.robot);
  pc.reload = &reloader;
  daemon::PendantServer pendant(*cycle, *model, &recorder, pc);
  pendant.set_warnings(warnings);
  pendant.set_drives_note("waiting for drives: starting them", true);
  if (!pendant.start(&err)) {
    std::fprintf(stderr, "%sforcefreed: %s\n", journal_prefix(3), err.c_str());
    recorder.stop_thread();
    return kExitRuntime;
  }
  // READY=1 once both sockets listen: drives that are not powered yet are a state the
  // daemon reports (status, STATUS=), not a failed start (systemd/README.md).
  daemon::notify_ready();

  std::chrono::microseconds wd{0};
  const bool watchdog = daemon::watchdog_enabled(&wd);
  const int tick_ms = watchdog ? static_cast<int>(std::max<std::int64_t>(wd.count() / 4000, 10)) : 100;
  // Waits up to ms for a signal on the signalfd; true: stop (SIGINT/SIGTERM). SIGHUP reloads.
  auto signalled = [&](int ms) {
    pollfd p{sfd, POLLIN, 0};
    if (poll(&p, 1, ms) <= 0) return false;
    signalfd_siginfo si{};
    if (read(sfd, &si, sizeof si) != static_cast<ssize_t>(sizeof si)) return false;
    if (si.ssi_signo == SIGHUP) {
      std::string message;
      const bool ok = reloader.reload(&message);
      std::fprintf(stderr, "%sforcefreed: SIGHUP: reload %s: %s\n", journal_prefix(ok ? 6 : 4), ok ? "done" : "refused",
                   message.c_str());
      return false;
    }
    std::fprintf(stderr, "%sforcefreed: signal %u: stopping\n", journal_prefix(6), si.ssi_signo);
    return true;
  };
  std::vector<int> all_drives;
  for (int j = 0; j < joints; ++j) all_drives.push_back(j);

  // Drive start-up, retried until every drive answers (hole 7). The watchdog is fed while
  // waiting: the daemon is healthy, the drives are absent.
  std::string last_note;
  auto report_waiting = [&](const std::string& note, const std::string& detail) {
    pendant.set_drives_note(note, true);
    daemon::notify_status(note);
    if (note != last_note)
      std::fprintf(stderr, "%sforcefreed: %s (%s); retrying every %d ms, torque stays off\n", journal_prefix(4), note.c_str(),
                   detail.c_str(), opt.drive_retry_ms);
    last_note = note;
  };
  bool stopping = false;
  for (;;) {
    if (io->bring_up(err)) break;
    const std::vector<int> silent = silent_drives(*io, all_drives);
    report_waiting(silent.empty() ? "waiting for drives: start-up failed" : "waiting for drives: joint" +
                                                                               std::string(silent.size() > 1 ? "s " : " ") +
                                                                               joint_ranges(silent) + " not answering",
                   opt.bus + ": " + err);
    bool stop_now = false;
    for (int waited = 0; waited < opt.drive_retry_ms && !stop_now; waited += tick_ms) {
      stop_now = signalled(std::min(tick_ms, opt.drive_retry_ms - waited));
      if (watchdog) daemon::notify_watchdog();
    }
    if (stop_now) {
      stopping = true;
      break;
    }
  }
  if (stopping) {
    daemon::notify_stopping();
    pendant.stop();
    recorder.stop_thread();
    close(sfd);
    return kExitOk;
  }
  if (!last_note.empty()) std::fprintf(stderr, "%sforcefreed: drives answer: starting the cycle\n", journal_prefix(6));
  // Drives in Fault at start-up (daemon/startup_faults.hpp): the communication fault a killed
  // master leaves behind is reset to Switch on disabled (torque stays off); any other stays.
  for (const daemon::StartupFault& f : io->clear_startup_faults()) {
    const bool reset = f.action == daemon::StartupFaultAction::reset_to_disabled;
    char code[96] = "unreadable (SDO 0x603F)";
    if (f.known) {
      const std::string_view text = drivers::canopen::emcy_entry(f.code).text;
      std::snprintf(code, sizeof code, "0x%04X %.*s", static_cast<unsigned>(f.code), static_cast<int>(text.size()), text.data());
    }
    std::fprintf(stderr, "%sforcefreed: joint %d (node %u) in fault at start-up, error code %s: %s%s\n",
                 journal_prefix(reset && f.cleared ? 5 : 4), f.joint + 1, static_cast<unsigned>(f.node), code,
                 std::string(daemon::startup_fault_action_name(f.action)).c_str(),
                 reset && !f.cleared ? ": the reset did not take, the drive stays in fault" : "");
  }

  // The RT thread waits for `go` so that rt_ok is set before its first cycle. It is stopped
  // and started again around a drive re-configuration (below).
  daemon::RtLoop loop(*cycle, std::chrono::microseconds(opt.period_us), opt.schedule);
  std::atomic<bool> go{false}, stop{false};
  rt::RtConfig rc;
  rc.priority = opt.priority;
  rc.cpu = opt.cpu;
  rt::RtReport report;
  auto thread = std::make_unique<rt::RtThread>();
  auto start_cycle = [&](rt::RtReport& rep) {
    stop = false;
    return thread->start(rc, [&] {
          while (!go.load(std::memory_order_acquire)) std::this_thread::sleep_for(std::chrono::milliseconds(1));
          loop.run(stop);
        }, /*allow_non_rt=*/true, rep);
  };
  auto stop_cycle = [&] {
    stop = true;
    thread->join();
    thread = std::make_unique<rt::RtThread>();
  };
  if (!start_cycle(report)) {
    std::fprintf(stderr, "%sforcefreed: cannot start the cycle thread: %s\n", journal_prefix(3), report.summary().c_str());
    pendant.stop();
    return kExitRuntime;
  }
  const bool rt_ok = (report.realtime && report.memory_locked) || opt.no_rt;
  if (!report.realtime || !report.memory_locked) {
    std::fprintf(stderr, "%sforcefreed: WARNING: real-time setup incomplete (%s): %s\n", journal_prefix(4), report.summary().c_str(),
                 opt.no_rt ? "--no-rt given, drives may be enabled anyway (development only)"
                           : "drives will NOT be enabled; fix LimitRTPRIO/LimitMEMLOCK or run with --no-rt for development");
  }
  cycle->set_rt_ok(rt_ok);
  go.store(true, std::memory_order_release);

  // Ready means every drive has answered: wait (at most 2 s) for fresh data from all.
  for (int i = 0; i < 200; ++i) {
    daemon::Status st;
    bool all = cycle->status().load(st);
    for (int j = 0; all && j < joints; ++j) all = (st.last.flags[j] & daemon::kJointFresh) != 0;
    if (all) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  pendant.set_drives_note("", false);
  const auto pc_rt = pendant.counters().pendant_realtime;
  std::fprintf(stderr, "%sforcefreed: ready: %s, %d joints on %s, pendant %s, status %s, logs %s, waypoints %s, %s, pendant thread %s, schedule %s\n",
               journal_prefix(6), model->name().c_str(), joints, opt.bus.c_str(), opt.socket.c_str(), opt.status_socket.c_str(),
               opt.log_dir.c_str(), opt.waypoint_dir.c_str(), report.summary().c_str(),
               pc_rt ? ("SCHED_FIFO " + std::to_string(opt.pendant_priority)).c_str() : "SCHED_OTHER",
               opt.schedule == daemon::BusSchedule::sync_last ? "sync-last" : "wait");

  // Notifier: WATCHDOG=1 only while the cycle advances; STATUS= once a second. Drives lost
  // while the torque is off get re-configured (hole 12, see the header comment).
  std::uint64_t last_cycles = 0;
  int ticks = 0;
  auto lost_since = std::chrono::steady_clock::time_point{};
  auto last_attempt = std::chrono::steady_clock::time_point{};
  const auto retry = std::chrono::milliseconds(opt.drive_retry_ms);
  std::string lost_note;
  for (;;) {
    if (signalled(tick_ms)) break;
    const std::uint64_t c = loop.cycles();
    if (c != last_cycles && watchdog) daemon::notify_watchdog();
    last_cycles = c;
    daemon::Status st;
    if (!cycle->status().load(st)) continue;
    std::vector<int> lost;
    for (int j = 0; j < joints; ++j)
      if (st.consecutive_missed[j] >= static_cast<std::uint32_t>(opt.max_missed)) lost.push_back(j);
    const bool torque_off = st.last.mode == daemon::Mode::fault || st.last.mode == daemon::Mode::disabled;
    const auto now = std::chrono::steady_clock::now();
    if (lost.empty()) {
      lost_since = {};
      if (!lost_note.empty()) {
        pendant.set_drives_note("", false);
        lost_note.clear();
      }
    } else if (lost_since == std::chrono::steady_clock::time_point{}) {
      lost_since = now;
    } else if (torque_off && now - lost_since >= retry && now - last_attempt >= retry) {
      last_attempt = now;
      const std::string which = "joint" + std::string(lost.size() > 1 ? "s " : " ");
      std::vector<int> numbers;
      for (int j : lost) numbers.push_back(j + 1);
      pendant.set_drives_note("re-configuring drives: " + which + joint_ranges(numbers) + " lost", true);
      stop_cycle();
      const std::vector<int> silent = silent_drives(*io, lost);
      std::string note;
      if (silent.empty()) {
        if (io->bring_up(err)) {
          std::fprintf(stderr, "%sforcefreed: %s%s answer again: drives re-configured; reset clears the fault\n", journal_prefix(5),
                       which.c_str(), joint_ranges(numbers).c_str());
        } else {
          note = "drives lost: re-configuration failed: " + err;
        }
      } else {
        note = "drives lost: " + std::string(silent.size() > 1 ? "joints " : "joint ") + joint_ranges(silent) + " not answering";
      }
      if (note != lost_note && !note.empty())
        std::fprintf(stderr, "%sforcefreed: %s; retrying every %d ms while the torque is off\n", journal_prefix(4), note.c_str(),
                     opt.drive_retry_ms);
      lost_note = note;
      pendant.set_drives_note(note, false);
      rt::RtReport again;
      if (!start_cycle(again)) {
        std::fprintf(stderr, "%sforcefreed: cannot restart the cycle thread: %s\n", journal_prefix(3), again.summary().c_str());
        break;
      }
      lost_since = {};
    }
    if (++ticks % 10 == 0) {
      char line[200];
      std::snprintf(line, sizeof line, "mode %s, cycles %llu, overruns %llu, wake-up p99.9 %.0f us%s%s",
                    std::string(daemon::mode_name(st.last.mode)).c_str(), static_cast<unsigned long long>(c),
                    static_cast<unsigned long long>(st.overruns), loop.wakeup_latency().percentile_us(0.999),
                    lost_note.empty() ? "" : ", ", lost_note.c_str());
      daemon::notify_status(line);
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
  thread->join();
  int rc_exit = kExitOk;
  if (!io->shut_down(err)) {
    std::fprintf(stderr, "%sforcefreed: drive shutdown: %s\n", journal_prefix(4), err.c_str());
    rc_exit = kExitRuntime;
  }
  recorder.stop_thread();
  std::string closed;
  if (recorder.stats().recording && recorder.stop(&closed))
    std::fprintf(stderr, "%sforcefreed: log closed: %s\n", journal_prefix(6), closed.c_str());
  std::fprintf(stderr, "%sforcefreed: stopped after %llu cycles\n", journal_prefix(6), static_cast<unsigned long long>(loop.cycles()));
  close(sfd);
  return rc_exit;
}
