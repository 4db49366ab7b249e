#pragma once
// Test support: ffsim as a child process (fork/exec of the real binary) on a private sim bus,
// and the master (through MasterDriveIo's factory, as forcefreed builds it) in this process.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <sstream>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "config/plant_loader.hpp"
#include "daemon/master_drive_io.hpp"
#include "drivers/ffsim/ctl.hpp"

namespace ff::fftest {

// Overrides for running inside the tests/vm guest: FF_FFSIM_EXE (the binary), FF_FFSIM_CONFIG
// (a copy of config/ with plants/ and robots/), FF_RIG_SOCKETCAN=1 (vcan0..2 instead of a sim
// bus), FF_RIG_PERIOD_MS (cycle period), FF_FFSIM_EXTRA (more ffsim arguments, separated by spaces or commas).
inline std::string env_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return v != nullptr && v[0] != '\0' ? std::string(v) : fallback;
}
inline std::string ffsim_exe() { return env_or("FF_FFSIM_EXE", FFSIM_EXE); }
inline std::string demo_plant_path() { return env_or("FF_FFSIM_CONFIG", std::string(FF_SOURCE_DIR) + "/config") + "/plants/demo.yaml"; }
inline bool on_socketcan() { return env_or("FF_RIG_SOCKETCAN", "0") == "1"; }

// The child ffsim. start() waits for its ready line.
class FfsimProcess {
 public:
  ~FfsimProcess() { (void)stop(); }
  bool start(const std::vector<std::string>& args, std::string& error, std::chrono::seconds timeout = std::chrono::seconds(20)) {
    int out[2];
    if (::pipe2(out, O_CLOEXEC) != 0) {
      error = std::string("pipe2: ") + std::strerror(errno);
      return false;
    }
    std::vector<std::string> argv_s{ffsim_exe()};
    argv_s.insert(argv_s.end(), args.begin(), args.end());
    std::string extra_s = env_or("FF_FFSIM_EXTRA", "");
    std::replace(extra_s.begin(), extra_s.end(), ',', ' ');  // FF_VM_ENV cannot carry spaces
    std::istringstream extra(extra_s);
    for (std::string w; extra >> w;) argv_s.push_back(w);
    std::vector<char*> argv;
    for (auto& s : argv_s) argv.push_back(s.data());
    argv.push_back(nullptr);
    pid_ = ::fork();
    if (pid_ < 0) {
      error = std::string("fork: ") + std::strerror(errno);
      return false;
    }
    if (pid_ == 0) {
      ::dup2(out[1], STDOUT_FILENO);
      ::execv(argv[0], argv.data());
      _exit(127);
    }
    ::close(out[1]);
    out_ = out[0];
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      pollfd p{out_, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      char buf[512];
      const ssize_t n = ::read(out_, buf, sizeof buf);
      if (n <= 0) break;
      stdout_.append(buf, static_cast<std::size_t>(n));
      if (stdout_.find("ffsim: ready") != std::string::npos) return true;
    }
    error = "ffsim did not print its ready line; stdout: " + stdout_;
    return false;
  }
  // SIGTERM, wait (5 s), SIGKILL. Returns the exit status (-1 if killed or never started).
  int stop() {
    if (pid_ <= 0) return -1;
    ::kill(pid_, SIGTERM);
    int status = 0;
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (::waitpid(pid_, &status, WNOHANG) == 0) {
      if (std::chrono::steady_clock::now() > until) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    pid_ = -1;
    if (out_ >= 0) ::close(out_);
    out_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  const std::string& ready_line() const { return stdout_; }
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  int out_ = -1;
  std::string stdout_;
};

struct FfsimRig {
  std::string name = "ffsim-t" + std::to_string(::getpid()) + "-" + std::to_string(serial()++);
  // Three vcans in the VM: the 1 Mbit/s budget allows two drives per bus at 1 kHz.
  std::string bus = on_socketcan() ? "socketcan:vcan0,vcan1,vcan2" : "sim:" + name;
  std::string ctl = "/tmp/" + name + ".sock";
  std::chrono::microseconds period{std::chrono::milliseconds(std::max(1, std::atoi(env_or("FF_RIG_PERIOD_MS", "2").c_str())))};
  config::PlantDescription plant;
  FfsimProcess proc;
  std::unique_ptr<daemon::MasterDriveIo> io;
  std::string error;

  static int& serial() {
    static int s = 0;
    return s;
  }
  explicit FfsimRig(std::vector<std::string> extra = {}, bool with_io = true) {
    auto r = config::load_plant_file(demo_plant_path());
    if (!r.plant) {
      error = "demo plant does not load";
      return;
    }
    plant = *r.plant;
    // Watchdog 200 ms (demo.yaml: 10): tests share 2 cores with other builds and the master
    // here is not SCHED_FIFO; FF_FFSIM_EXTRA (later on the command line) overrides it.
    std::vector<std::string> args{"--plant", demo_plant_path(), "--bus", bus, "--ctl", ctl,
                                  "--period-us", std::to_string(period.count()), "--watchdog-ms", "200"};
    args.insert(args.end(), extra.begin(), extra.end());
    if (!proc.start(args, error)) return;
    if (!with_io) return;
    daemon::MasterDriveIoOptions o;
    o.master.period = std::chrono::duration_cast<std::chrono::microseconds>(period);
    o.master.sdo_timeout = std::chrono::milliseconds(500);
    io = daemon::make_master_drive_io(plant.model, bus, o, error);
  }
  ~FfsimRig() {
    io.reset();
    (void)proc.stop();
    std::string e;
    if (!on_socketcan()) (void)drivers::unlink_sim_bus(name, e);
  }
  drivers::Master& master() { return io->master(); }
  // One master cycle at the period: collect until 3/4 period, hook(actuals, targets), send,
  // sleep to the next period.
  template <class F>
  drivers::CycleResult cycle(drivers::Actuals& out, drivers::Targets& in, F&& hook) {
    const auto t0 = drivers::Clock::now();
    const auto r = master().collect(out, t0 + period * 3 / 4);
    hook(out, in);
    const auto s = master().send_targets(in);
    std::this_thread::sleep_until(t0 + period);
    return s == drivers::CycleResult::BusError ? s : r;
  }
  drivers::CycleResult cycle(drivers::Actuals& out, drivers::Targets& in) {
    return cycle(out, in, [](const drivers::Actuals&, drivers::Targets&) {});
  }
  // One master cycle in lockstep with ffsim: collect waits until every due TPDO of this SYNC
  // is in (collect() returns as soon as they are; `patience` only bounds a dead ffsim), so
  // the hook always computes on the measurement of this SYNC, however loaded the host is.
  template <class F>
  drivers::CycleResult cycle_lockstep(drivers::Actuals& out, drivers::Targets& in, F&& hook,
                                      std::chrono::milliseconds patience = std::chrono::milliseconds(5000)) {
    const auto t0 = drivers::Clock::now();
    const auto r = master().collect(out, t0 + patience);
    hook(out, in);
    const auto s = master().send_targets(in);
    std::this_thread::sleep_until(t0 + period);
    return s == drivers::CycleResult::BusError ? s : r;
  }
  std::string ctl_json(const std::string& request) {
    std::string reply, e;
    if (!ffsim::ctl_request(ctl, request, reply, e)) return "{\"ok\":false,\"error\":\"" + e + "\"}";
    return reply;
  }
};

}  // namespace ff::fftest
