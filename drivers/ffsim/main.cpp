// ffsim: the vcan loopback emulator (docs/design.md "Shape", drivers/ffsim/emulator.hpp).
//   ffsim --plant PLANT.yaml --bus sim:NAME|socketcan:IFACE[,IFACE...] [--period-us N] [--watchdog-ms N]
//         [--capture FILE.pcap|FILE.log] [--ctl SOCKET] [--truth-log FILE] [--check]
//         [--strict-lockstep] [--initial-deg Q1,Q2,...]
//   ffsim ctl [--ctl PATH | --bus BUS] CMD ...
// Exit codes: 0 success, 1 runtime failure, 2 invalid input (plant file, arguments),
// 3 lockstep violation with --strict-lockstep (emulator.hpp "Strict lockstep").
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <string>
#include <string_view>
#include <vector>

#include "config/config_error.hpp"
#include "config/plant_loader.hpp"
#include "drivers/ffsim/ctl.hpp"
#include "drivers/ffsim/emulator.hpp"
#include "rt/rt_thread.hpp"
#include "forcefree/version.hpp"

namespace {

constexpr int kExitOk = 0, kExitRuntime = 1, kExitInvalid = 2, kExitLockstep = 3;

std::atomic<bool> g_stop{false};
static_assert(std::atomic<bool>::is_always_lock_free);
extern "C" void on_signal(int) { g_stop.store(true, std::memory_order_relaxed); }

void usage(std::FILE* to) {
  std::fputs(
      "usage: ffsim --plant PLANT.yaml --bus BUS [--period-us N] [--watchdog-ms N] [--priority N]\n"
      "             [--capture FILE] [--ctl SOCKET] [--truth-log FILE] [--check]\n"
      "             [--strict-lockstep] [--initial-deg Q1,Q2,...]\n"
      "       ffsim ctl [--ctl PATH | --bus BUS] CMD ...   (ffsim ctl --help for the commands)\n"
      "       ffsim --help | --help-plant | --version\n"
      "  --plant FILE      plant file (config/plants/*.yaml): the arm, its truth and drive settings\n"
      "  --bus BUS         sim:NAME or socketcan:IFACE[,IFACE...] (joints split in order over the\n"
      "                    interfaces, ceil(J/B) each, like the master)\n"
      "  --period-us N     plant time per SYNC (lockstep; default 1000)\n"
      "  --watchdog-ms N   drive-side watchdog, overrides the plant's truth.drive (0 = off; slow hosts)\n"
      "  --priority N      run the emulation thread SCHED_FIFO at N (below forcefreed's 80, e.g. 70);\n"
      "                    without the permission it runs normally and says so\n"
      "  --capture FILE    record the bus: .pcap (LINKTYPE_CAN_SOCKETCAN) or .log (candump)\n"
      "  --ctl SOCKET      control socket (default /tmp/ffsim-<bus name>.sock)\n"
      "  --truth-log FILE  log v1 of the simulation truth from the start\n"
      "  --check           validate the plant file and exit: 0 valid, 2 invalid (FILE:LINE:COL: ...)\n"
      "  --strict-lockstep stop at the first lockstep violation (a set-point missing, overwritten\n"
      "                    or computed before this SYNC's TPDOs were on the bus), exit 3; without\n"
      "                    it they are counted (ffsim ctl lockstep) and the first is printed\n"
      "  --initial-deg Q,.. start pose in degrees, one value per joint (default all 0)\n"
      "  --version         print the version (project version and git commit)\n"
      "Prints 'ffsim: ready ...' on stdout once the drives are on the bus; SIGINT/SIGTERM stop it.\n",
      to);
}

int ctl_main(int argc, char** argv) {
  std::string path, bus;
  std::vector<std::string> words;
  for (int i = 2; i < argc; ++i) {
    const std::string_view a = argv[i];
    if (words.empty() && (a == "--help" || a == "-h")) {
      std::fputs(ff::ffsim::ctl_usage().c_str(), stdout);
      return kExitOk;
    }
    if (words.empty() && (a == "--ctl" || a == "--bus")) {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "ffsim ctl: %s needs a value\n", argv[i]);
        return kExitInvalid;
      }
      (a == "--ctl" ? path : bus) = argv[++i];
      continue;
    }
    words.emplace_back(a);
  }
  if (path.empty() && bus.empty()) {
    std::fprintf(stderr, "ffsim ctl: give --ctl PATH or --bus BUS (the socket is then %s)\n%s",
                 ff::ffsim::default_ctl_path("NAME").c_str(), ff::ffsim::ctl_usage().c_str());
    return kExitInvalid;
  }
  if (path.empty()) path = ff::ffsim::default_ctl_path(bus);
  std::string request, error, reply;
  if (!ff::ffsim::ctl_args_to_json(words, request, error)) {
    std::fputs((error.back() == '\n' ? error : error + "\n").c_str(), stderr);
    return kExitInvalid;
  }
  if (!ff::ffsim::ctl_request(path, request, reply, error)) {
    std::fprintf(stderr, "ffsim ctl: %s\n", error.c_str());
    return kExitRuntime;
  }
  std::puts(reply.c_str());
  // {"ok":false,...}: the request was refused (bad joint, unknown node): invalid input.
  return reply.find("\"ok\":true") != std::string::npos ? kExitOk : kExitInvalid;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && std::string_view(argv[1]) == "ctl") return ctl_main(argc, argv);
  std::string plant_path, bus, capture, ctl_path, truth_log;
  long period_us = 1000, watchdog_ms = -1, priority = 0;
  bool check = false, strict_lockstep = false;
  std::vector<double> initial_q_rad;
  for (int i = 1; i < argc; ++i) {
    const std::string_view a = argv[i];
    const bool takes = a == "--plant" || a == "--bus" || a == "--capture" || a == "--ctl" || a == "--truth-log" || a == "--period-us" ||
                       a == "--watchdog-ms" || a == "--priority" || a == "--initial-deg";
    if (a == "--help" || a == "-h") {
      usage(stdout);
      return kExitOk;
    } else if (a == "--help-plant") {
      std::cout << ff::config::plant_schema_doc();
      return kExitOk;
    } else if (a == "--version") {
      std::cout << "ffsim " << ff::kVersionText << "\n";
      return kExitOk;
    } else if (a == "--check") {
      check = true;
    } else if (a == "--strict-lockstep") {
      strict_lockstep = true;
    } else if (takes) {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "ffsim: %s needs a value\n", argv[i]);
        usage(stderr);
        return kExitInvalid;
      }
      const std::string v = argv[++i];
      if (a == "--plant") plant_path = v;
      else if (a == "--bus") bus = v;
      else if (a == "--capture") capture = v;
      else if (a == "--ctl") ctl_path = v;
      else if (a == "--truth-log") truth_log = v;
      else if (a == "--initial-deg") {
        std::size_t pos = 0;
        while (pos <= v.size()) {
          const std::size_t comma = std::min(v.find(',', pos), v.size());
          const std::string item = v.substr(pos, comma - pos);
          char* end = nullptr;
          errno = 0;
          const double deg = std::strtod(item.c_str(), &end);
          if (item.empty() || errno != 0 || *end != '\0' || !std::isfinite(deg)) {
            std::fprintf(stderr, "ffsim: --initial-deg expects degrees separated by commas, got '%s'\n", v.c_str());
            return kExitInvalid;
          }
          initial_q_rad.push_back(deg * M_PI / 180.0);
          pos = comma + 1;
        }
      } else if (a == "--priority") {
        char* end = nullptr;
        errno = 0;
        priority = std::strtol(v.c_str(), &end, 10);
        if (errno != 0 || end == v.c_str() || *end != '\0' || priority < 1 || priority > 98) {
          std::fprintf(stderr, "ffsim: --priority expects a SCHED_FIFO priority 1..98, got '%s'\n", v.c_str());
          return kExitInvalid;
        }
      } else if (a == "--watchdog-ms") {
        char* end = nullptr;
        errno = 0;
        watchdog_ms = std::strtol(v.c_str(), &end, 10);
        if (errno != 0 || end == v.c_str() || *end != '\0' || watchdog_ms < 0 || watchdog_ms > 60'000) {
          std::fprintf(stderr, "ffsim: --watchdog-ms expects an integer in 0..60000, got '%s'\n", v.c_str());
          return kExitInvalid;
        }
      } else {
        char* end = nullptr;
        errno = 0;
        period_us = std::strtol(v.c_str(), &end, 10);
        if (errno != 0 || end == v.c_str() || *end != '\0' || period_us < 100 || period_us > 1'000'000) {
          std::fprintf(stderr, "ffsim: --period-us expects an integer in 100..1000000, got '%s'\n", v.c_str());
          return kExitInvalid;
        }
      }
    } else {
      std::fprintf(stderr, "ffsim: unknown argument '%s'\n", argv[i]);
      usage(stderr);
      return kExitInvalid;
    }
  }
  if (plant_path.empty()) {
    std::fprintf(stderr, "ffsim: --plant FILE is required\n");
    usage(stderr);
    return kExitInvalid;
  }
  const ff::config::PlantLoadResult r = ff::config::load_plant_file(plant_path);
  if (!r.plant) {
    std::cerr << ff::config::format_errors(r.errors);
    return kExitInvalid;
  }
  {
    std::optional<ff::model::Model> m, t;
    std::string e;
    if (!ff::config::build_plant(*r.plant, m, t, &e)) {
      std::cerr << plant_path << ": " << e << "\n";
      return kExitInvalid;
    }
  }
  if (check) {
    std::cout << plant_path << ": " << r.plant->model.name << ", " << r.plant->model.joints.size() << " drives, OK\n";
    return kExitOk;
  }
  if (bus.empty()) {
    std::fprintf(stderr, "ffsim: --bus BUS is required (sim:NAME or socketcan:IFACE[,IFACE...])\n");
    return kExitInvalid;
  }
  if (!bus.starts_with("sim:") && !bus.starts_with("socketcan:")) {
    std::fprintf(stderr, "ffsim: bus '%s': expected sim:NAME or socketcan:IFACE[,IFACE...]\n", bus.c_str());
    return kExitInvalid;
  }
  if (ctl_path.empty()) ctl_path = ff::ffsim::default_ctl_path(bus);
  if (!capture.empty() && !capture.ends_with(".pcap") && !capture.ends_with(".log")) {
    std::fprintf(stderr, "ffsim: --capture '%s': expected FILE.pcap or FILE.log\n", capture.c_str());
    return kExitInvalid;
  }

  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  if (sigaction(SIGINT, &sa, nullptr) != 0 || sigaction(SIGTERM, &sa, nullptr) != 0) {
    std::fprintf(stderr, "ffsim: sigaction: %s\n", std::strerror(errno));
    return kExitRuntime;
  }
  if (std::signal(SIGPIPE, SIG_IGN) == SIG_ERR) {  // ctl clients that hang up must not kill us
    std::fprintf(stderr, "ffsim: signal(SIGPIPE): %s\n", std::strerror(errno));
    return kExitRuntime;
  }

  ff::config::PlantDescription plant = *r.plant;
  if (watchdog_ms >= 0) plant.drive.watchdog_timeout = std::chrono::milliseconds(watchdog_ms);
  ff::ffsim::EmulatorOptions o;
  o.bus = bus;
  o.period = std::chrono::microseconds(period_us);
  o.capture_path = capture;
  o.truth_log_path = truth_log;
  o.strict_lockstep = strict_lockstep;
  o.initial_q_rad = initial_q_rad;
  std::string error;
  auto em = ff::ffsim::Emulator::make(plant, o, error);
  if (!em) {
    std::fprintf(stderr, "ffsim: %s\n", error.c_str());
    return error.starts_with("initial pose") ? kExitInvalid : kExitRuntime;
  }
  auto server = ff::ffsim::CtlServer::start(ctl_path, [&em](const std::string& req) { return em->ctl(req); }, error);
  if (!server) {
    std::fprintf(stderr, "ffsim: %s\n", error.c_str());
    return kExitRuntime;
  }
  em->boot();
  std::string nodes;
  for (const auto& j : r.plant->model.joints) nodes += (nodes.empty() ? "" : ",") + std::to_string(j.node_id);
  std::printf("ffsim: ready: %zu drives (nodes %s) on %s, ctl %s, period %ld us\n", em->drive_count(), nodes.c_str(),
              bus.c_str(), ctl_path.c_str(), period_us);
  std::fflush(stdout);
  if (priority > 0) {
    ff::rt::RtConfig rc;
    rc.priority = static_cast<int>(priority);
    rc.lock_memory = false;  // the plant and the ctl server allocate; only the scheduling matters
    ff::rt::RtThread t;
    ff::rt::RtReport report;
    if (!t.start(rc, [&em] { em->run(g_stop); }, true, report)) {
      std::fprintf(stderr, "ffsim: cannot start the emulation thread: %s\n", report.summary().c_str());
      return kExitRuntime;
    }
    if (!report.realtime) std::fprintf(stderr, "ffsim: not real-time: %s\n", report.summary().c_str());
    t.join();
  } else {
    em->run(g_stop);
  }
  server.reset();
  if (!em->close(error)) {
    std::fprintf(stderr, "ffsim: %s\n", error.c_str());
    return kExitRuntime;
  }
  const ff::ffsim::LockstepCounts ls = em->lockstep();
  std::fprintf(stderr, "ffsim: stopped after %llu plant steps; lockstep: %llu violations in %llu drive-SYNCs checked\n",
               static_cast<unsigned long long>(em->steps()), static_cast<unsigned long long>(ls.violations()),
               static_cast<unsigned long long>(ls.checked));
  if (em->failed()) {
    std::fprintf(stderr, "ffsim: lockstep violation (--strict-lockstep): %s\n", ls.first.c_str());
    return kExitLockstep;
  }
  return kExitOk;
}
