// forcefreed's cycle as daemon/main.cpp wires it, against ffsim's six emulated drives on a
// sim: bus. Two figures of the issue, each in its own part:
//
//   compute  compute time of the cycle (RtLoop::compute_time(): wake-up to the end of
//            ControlCycle::step(), i.e. SYNC out, waiting for the drives' TPDOs, the law,
//            the RPDOs out, telemetry and status) in hold, and in teach with a hand (ffsim's
//            hand spring) moving the arm along a circle; p50, p99, p99.9, max. The DriveIo is
//            wrapped to split it into bus read (SYNC + wait for the TPDOs), law, bus write,
//            and "compute cpu": the RT thread's CPU time from read() to the end of write(),
//            which preemption of the vCPU by other threads does not inflate.
//   flood    the teach-pendant socket under a flood, and its effect on the cycle (hold):
//            wake-up latency and compute time without clients, then with --clients
//            connections sending `status` as fast as the server answers (8 in flight each,
//            every 8th also `subscribe` at 100 Hz), one client that subscribes and sends but
//            never reads (the server drops it when its output is full; it reconnects a second
//            later), and one sending oversized and invalid lines. Prints requests/s served and
//            `ratio` lines flood / quiet (<= 1 is as good). With --rounds R the quiet and
//            flood phases alternate R times and are summed (a shared VM drifts).
//
//   build/bench/bench_daemon [--seconds 10] [--rounds 2] [--priority 80] [--cpu 1]
//                            [--clients 48] [--only compute|flood] [--schedule sync-last|wait]
//
// --schedule: the cycle's bus schedule (daemon/rt_loop.hpp BusSchedule, forcefreed --schedule;
// default sync-last as forcefreed). Run both to compare: the overruns per second of each phase
// are printed as figures (daemon_{hold,teach}_overruns_per_s).
//
// Not Google Benchmark and not a CTest test: a long wall-clock run that only means something
// on a quiet machine with SCHED_FIFO (root or LimitRTPRIO); without it the figures are printed
// with a NOT real-time warning. Values are upper edges of 1 us bins (rt/histogram.hpp).
//
// Wiring as forcefreed: ffsim (the real binary, a child process, its emulation thread
// SCHED_FIFO 70 through --priority when we may) on sim:bench-daemon-PID; the robot
// config/robots/industrial-6kg-1400mm.yaml through make_master_drive_io() + bring_up();
// ControlCycle; Recorder draining the telemetry (not recording); PendantServer on sockets in
// a temporary directory; daemon::RtLoop in rt::RtThread (SCHED_FIFO --priority, mlockall,
// prefaulted stack, --cpu). Modes are changed over the pendant socket like ffctl does (teach:
// the enabling keepalive at 50 Hz on the connection that asks for teach). Differences from
// a production start: fault budgets relaxed like tests/hil (max missed 200, overrun budget
// 1000, ffsim --watchdog-ms 200) so that a VM stall does not end a phase in fault (faults
// and overruns are reported per phase), cycle events are not logged to stderr, and the
// timing DriveIo wrapper adds four clock reads per cycle.
#include "config/robot_loader.hpp"
#include "daemon/master_drive_io.hpp"
#include "daemon/modes.hpp"
#include "daemon/pendant_server.hpp"
#include "daemon/recorder.hpp"
#include "daemon/rt_loop.hpp"
#include "drivers/ffsim/ctl.hpp"
#include "ffsim_rig.hpp"
#include "rt/rt_thread.hpp"

#include <nlohmann/json.hpp>

#include <poll.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace ff;
using namespace std::chrono_literals;
using json = nlohmann::json;

std::int64_t now_ns() { return rt::monotonic_now().count(); }

struct Args {
  int seconds = 10, rounds = 2, priority = 80, cpu = 1, clients = 48;
  bool compute = true, flood = true;
  daemon::BusSchedule schedule = daemon::BusSchedule::sync_last;
};

// The RT thread's own CPU time (CLOCK_THREAD_CPUTIME_ID): unlike the monotonic clock it does
// not advance while another thread of this machine runs on the CPU, so the bench can tell the
// cycle's work from the time it was preempted (bench-only: the daemon reads the monotonic clock).
std::chrono::nanoseconds thread_cpu_now() noexcept {
  timespec ts{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return std::chrono::seconds(ts.tv_sec) + std::chrono::nanoseconds(ts.tv_nsec);
}

// The cycle's DriveIo with the time spent in read() (SYNC out + waiting for the TPDOs until
// the deadline), between read() and write() (supervision and the law) and in write() (RPDOs
// out), and the thread CPU time from the start of read() to the end of write(). RT like what
// it wraps: clock reads and relaxed atomics only.
class TimedIo final : public daemon::DriveIo {
 public:
  explicit TimedIo(daemon::MasterDriveIo& inner) : inner_(inner) {}
  int joints() const noexcept override { return inner_.joints(); }
  daemon::DriveIoStatus read(std::array<daemon::JointActual, daemon::kJ>& out, std::int64_t deadline_ns) noexcept override {
    cpu_start_ = thread_cpu_now();
    const auto t0 = rt::monotonic_now();
    const daemon::DriveIoStatus s = inner_.read(out, deadline_ns);
    read_end_ = rt::monotonic_now();
    read_.record(read_end_ - t0);
    if (inner_.last_result() != drivers::CycleResult::Ok) degraded_.fetch_add(1, std::memory_order_relaxed);
    return s;
  }
  daemon::DriveIoStatus write(const std::array<double, daemon::kJ>& tau_Nm, daemon::PowerRequest power) noexcept override {
    const auto t0 = rt::monotonic_now();
    law_.record(t0 - read_end_);
    const daemon::DriveIoStatus s = inner_.write(tau_Nm, power);
    write_.record(rt::monotonic_now() - t0);
    cpu_.record(thread_cpu_now() - cpu_start_);
    return s;
  }
  const rt::LatencyHistogram& read_time() const noexcept { return read_; }
  const rt::LatencyHistogram& law_time() const noexcept { return law_; }
  const rt::LatencyHistogram& write_time() const noexcept { return write_; }
  const rt::LatencyHistogram& cpu_time() const noexcept { return cpu_; }
  // Cycles in which some drive's TPDO was not in by the bus deadline (Master::collect() not Ok).
  std::uint64_t degraded() const noexcept { return degraded_.load(std::memory_order_relaxed); }

 private:
  daemon::MasterDriveIo& inner_;
  std::chrono::nanoseconds read_end_{0}, cpu_start_{0};
  rt::LatencyHistogram read_, law_, write_, cpu_;
  std::atomic<std::uint64_t> degraded_{0};
};

// A blocking line client of the pendant socket (what ffctl does), for mode changes.
class LineClient {
 public:
  ~LineClient() { close(); }
  bool connect(const std::string& path) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    return fd_ >= 0 && ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  }
  void close() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  // Sends {"id":"bN",BODY} and returns the reply with that id (pushed lines are skipped);
  // a discarded json on timeout or a closed connection.
  json request(const std::string& body, std::chrono::milliseconds timeout = 2s) {
    const std::string id = "b" + std::to_string(++seq_);
    const std::string line = "{\"id\":\"" + id + "\"," + body + "}\n";
    if (::send(fd_, line.data(), line.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(line.size())) return json(json::value_t::discarded);
    const std::int64_t until = now_ns() + std::chrono::nanoseconds(timeout).count();
    for (;;) {
      for (std::size_t nl; (nl = buf_.find('\n')) != std::string::npos;) {
        json j = json::parse(buf_.substr(0, nl), nullptr, false);
        buf_.erase(0, nl + 1);
        if (j.is_object() && j.contains("id") && j["id"] == id) return j;
      }
      const std::int64_t left_ms = (until - now_ns()) / 1'000'000;
      pollfd p{fd_, POLLIN, 0};
      if (left_ms <= 0 || ::poll(&p, 1, static_cast<int>(left_ms)) <= 0) return json(json::value_t::discarded);
      char tmp[65536];
      const ssize_t n = ::recv(fd_, tmp, sizeof tmp, 0);
      if (n <= 0) return json(json::value_t::discarded);
      buf_.append(tmp, static_cast<std::size_t>(n));
    }
  }

 private:
  int fd_ = -1;
  std::uint64_t seq_ = 0;
  std::string buf_;
};

bool ok_reply(const json& j) { return j.is_object() && j.value("ok", false); }

// --- the flood -----------------------------------------------------------------------------

class Flood {
 public:
  struct Totals {
    std::uint64_t status_replies = 0, telemetry_lines = 0, event_lines = 0, garbage_errors = 0, garbage_ok = 0;
    std::uint64_t non_reader_connects = 0, non_reader_drops = 0, lost = 0, connect_failures = 0;
    void add(const Totals& o) {
      status_replies += o.status_replies;
      telemetry_lines += o.telemetry_lines;
      event_lines += o.event_lines;
      garbage_errors += o.garbage_errors;
      garbage_ok += o.garbage_ok;
      non_reader_connects += o.non_reader_connects;
      non_reader_drops += o.non_reader_drops;
      lost += o.lost;
      connect_failures += o.connect_failures;
    }
  };

  Flood(std::string path, int clients, int threads) : path_(std::move(path)) {
    threads_.resize(static_cast<std::size_t>(threads));
    for (int i = 0; i < clients; ++i) add(i % threads, i % 8 == 7 ? Kind::subscriber : Kind::status);
    add(0, Kind::non_reader);
    add(threads - 1, Kind::garbage);
  }
  ~Flood() { stop(); }
  void start() {
    stop_.store(false);
    for (std::size_t t = 0; t < threads_.size(); ++t) threads_[t].thread = std::thread([this, t] { run(threads_[t]); });
  }
  void stop() {
    stop_.store(true);
    for (auto& t : threads_)
      if (t.thread.joinable()) t.thread.join();
  }
  Totals totals() const {
    Totals s;
    for (const auto& t : threads_) s.add(t.totals);
    return s;
  }

 private:
  enum class Kind { status, subscriber, non_reader, garbage };
  static constexpr int kInFlight = 8;
  struct Conn {
    Kind kind = Kind::status;
    int fd = -1;
    std::string out, line;
    std::size_t out_off = 0;
    int outstanding = 0;
    std::uint64_t next_id = 1;
    std::size_t garbage_i = 0;
    std::int64_t reconnect_ns = 0;
  };
  struct Worker {
    std::vector<Conn> conns;
    Totals totals;
    std::thread thread;
    int epfd = -1;
  };

  void add(int t, Kind k) {
    Conn c;
    c.kind = k;
    threads_[static_cast<std::size_t>(t)].conns.push_back(std::move(c));
  }

  static const std::vector<std::string>& garbage_lines() {
    static const std::vector<std::string> lines = {
        std::string(6000, 'x'),                                                  // line_too_long
        "this is not json",                                                      // parse_error
        "[1,2,3]",                                                               // not an object
        R"({"id":1,"cmd":"no_such_command"})",                                   // unknown_command
        R"({"cmd":"status"})",                                                   // no id
        R"({"id":2,"cmd":"status","bogus":true})",                               // unknown key
        R"({"id":3,"cmd":"events","n":99999})",                                  // out of range
        "{\"id\":4,\"cmd\":\"st\xff\xfe\"}",                                     // invalid UTF-8
        R"({"id":5,"cmd":"status","pad":")" + std::string(5000, 'a') + "\"}",  // too long, valid JSON
    };
    return lines;
  }

  void open(Worker& w, Conn& c) {
    c.fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path_.c_str());
    if (c.fd < 0 || ::connect(c.fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      ++w.totals.connect_failures;  // the listen backlog is full: try again shortly
      if (c.fd >= 0) ::close(c.fd);
      c.fd = -1;
      c.reconnect_ns = now_ns() + 10'000'000;
      return;
    }
    c.out.clear();
    c.line.clear();
    c.out_off = 0;
    c.outstanding = 0;
    epoll_event ev{};
    ev.events = EPOLLOUT | EPOLLET | EPOLLRDHUP | (c.kind == Kind::non_reader ? 0u : static_cast<unsigned>(EPOLLIN));
    ev.data.ptr = &c;
    ::epoll_ctl(w.epfd, EPOLL_CTL_ADD, c.fd, &ev);
    if (c.kind == Kind::subscriber || c.kind == Kind::non_reader) {
      c.out += R"({"id":0,"cmd":"subscribe","rate_hz":100})" "\n";
      ++c.outstanding;
    }
    if (c.kind == Kind::non_reader) ++w.totals.non_reader_connects;
    fill(c);
    flush(w, c);
  }

  // Closed by the server (the non-reader: expected) or broken: reconnect later.
  void closed(Worker& w, Conn& c) {
    if (c.fd < 0) return;
    ::close(c.fd);  // also removes it from the epoll set
    c.fd = -1;
    if (c.kind == Kind::non_reader) {
      ++w.totals.non_reader_drops;
      c.reconnect_ns = now_ns() + 1'000'000'000;
    } else {
      ++w.totals.lost;
      c.reconnect_ns = now_ns() + 100'000'000;
    }
  }

  void fill(Conn& c) {
    switch (c.kind) {
      case Kind::status:
      case Kind::subscriber:
        for (; c.outstanding < kInFlight; ++c.outstanding)
          c.out += "{\"id\":" + std::to_string(c.next_id++) + ",\"cmd\":\"status\"}\n";
        break;
      case Kind::garbage:
        for (; c.outstanding < kInFlight; ++c.outstanding) {
          const auto& g = garbage_lines();
          c.out += g[c.garbage_i++ % g.size()];
          c.out += '\n';
        }
        break;
      case Kind::non_reader:
        if (c.out.size() - c.out_off < 4096)
          for (int k = 0; k < 64; ++k) c.out += "{\"id\":" + std::to_string(c.next_id++) + ",\"cmd\":\"status\"}\n";
        break;
    }
  }

  void flush(Worker& w, Conn& c) {
    while (c.fd >= 0 && c.out_off < c.out.size()) {
      const ssize_t n = ::send(c.fd, c.out.data() + c.out_off, c.out.size() - c.out_off, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n < 0) {
        if (errno == EINTR) continue;
        if (errno != EAGAIN && errno != EWOULDBLOCK) closed(w, c);
        break;
      }
      c.out_off += static_cast<std::size_t>(n);
      if (c.kind == Kind::non_reader && c.out_off == c.out.size()) fill(c);  // never stops sending
    }
    if (c.out_off == c.out.size() || c.out_off > 65536) {
      c.out.erase(0, c.out_off);
      c.out_off = 0;
    }
  }

  void on_line(Worker& w, Conn& c, std::string_view l) {
    auto has = [&](std::string_view s) { return ::memmem(l.data(), l.size(), s.data(), s.size()) != nullptr; };
    if (has(R"("event":"telemetry")")) {
      ++w.totals.telemetry_lines;
      return;
    }
    if (has(R"("event":"cycle_event")")) {
      ++w.totals.event_lines;
      return;
    }
    --c.outstanding;
    if (c.kind == Kind::garbage) ++(has(R"("ok":false)") ? w.totals.garbage_errors : w.totals.garbage_ok);
    else ++w.totals.status_replies;
  }

  void read_all(Worker& w, Conn& c) {
    char buf[65536];
    while (c.fd >= 0) {
      const ssize_t n = ::recv(c.fd, buf, sizeof buf, MSG_DONTWAIT);
      if (n < 0) {
        if (errno == EINTR) continue;
        if (errno != EAGAIN && errno != EWOULDBLOCK) closed(w, c);
        return;
      }
      if (n == 0) {
        closed(w, c);
        return;
      }
      std::string_view data(buf, static_cast<std::size_t>(n));
      for (std::size_t nl; (nl = data.find('\n')) != std::string_view::npos; data.remove_prefix(nl + 1)) {
        if (c.line.empty()) {
          on_line(w, c, data.substr(0, nl));
        } else {
          c.line.append(data.substr(0, nl));
          on_line(w, c, c.line);
          c.line.clear();
        }
      }
      c.line.append(data);
    }
  }

  void run(Worker& w) {
    w.epfd = ::epoll_create1(EPOLL_CLOEXEC);
    for (auto& c : w.conns) open(w, c);
    epoll_event evs[64];
    while (!stop_.load(std::memory_order_relaxed)) {
      const int n = ::epoll_wait(w.epfd, evs, 64, 10);
      for (int i = 0; i < n; ++i) {
        Conn& c = *static_cast<Conn*>(evs[i].data.ptr);
        if (c.fd < 0) continue;
        if (c.kind != Kind::non_reader && (evs[i].events & (EPOLLIN | EPOLLHUP | EPOLLERR | EPOLLRDHUP))) read_all(w, c);
        if (c.fd >= 0 && c.kind == Kind::non_reader && (evs[i].events & (EPOLLHUP | EPOLLERR | EPOLLRDHUP))) closed(w, c);
        if (c.fd >= 0) {
          fill(c);
          flush(w, c);
        }
      }
      const std::int64_t t = now_ns();
      for (auto& c : w.conns)
        if (c.fd < 0 && t >= c.reconnect_ns) open(w, c);
    }
    for (auto& c : w.conns)
      if (c.fd >= 0) {
        ::close(c.fd);
        c.fd = -1;
      }
    ::close(w.epfd);
  }

  std::string path_;
  std::vector<Worker> threads_;
  std::atomic<bool> stop_{false};
};

// One more pendant: a `status` request every 10 ms on its own connection, each reply's round
// trip kept. What an operator's ffctl or HMI sees of the server while it is flooded.
class Probe {
 public:
  explicit Probe(const std::string& path) {
    if (!client_.connect(path)) return;
    thread_ = std::thread([this] {
      while (!stop_.load()) {
        const std::int64_t t0 = now_ns();
        const json r = client_.request(R"("cmd":"status")");
        if (ok_reply(r)) rtt_us_.push_back(static_cast<double>(now_ns() - t0) * 1e-3);
        else ++failed_;
        std::this_thread::sleep_for(10ms);
      }
    });
  }
  ~Probe() { stop(); }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  std::vector<double>& rtt_us() { return rtt_us_; }
  std::uint64_t failed() const { return failed_; }

 private:
  LineClient client_;
  std::vector<double> rtt_us_;
  std::uint64_t failed_ = 0;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

double quantile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5))];
}

// --- the daemon ------------------------------------------------------------------------------

struct Snapshot {
  rt::HistogramCounts wakeup, compute, read, law, write, cpu;
  std::uint64_t cycles = 0, overruns = 0, missed = 0, late_data = 0;
};

struct Phase {
  rt::HistogramCounts wakeup, compute, read, law, write, cpu;
  std::uint64_t cycles = 0, overruns = 0, missed = 0, late_data = 0;
  std::uint32_t faults = 0;  // fault causes latched during the phase
  std::string mode_at_end;
  double seconds = 0;
  void add(const Phase& p) {
    auto sum = [](rt::HistogramCounts& a, const rt::HistogramCounts& b) {
      for (std::size_t i = 0; i < a.bins.size(); ++i) a.bins[i] += b.bins[i];
      a.count += b.count;
      a.max_ns = std::max(a.max_ns, b.max_ns);
    };
    sum(wakeup, p.wakeup);
    sum(compute, p.compute);
    sum(read, p.read);
    sum(law, p.law);
    sum(write, p.write);
    sum(cpu, p.cpu);
    cycles += p.cycles;
    overruns += p.overruns;
    missed += p.missed;
    late_data += p.late_data;
    faults |= p.faults;
    mode_at_end = p.mode_at_end;
    seconds += p.seconds;
  }
};

class Daemon {
 public:
  ~Daemon() { shut_down(); }

  bool start(const Args& a, std::string& err) {
    char tmpl[] = "/tmp/ff-bench-daemon-XXXXXX";
    if (!::mkdtemp(tmpl)) {
      err = std::string("mkdtemp: ") + std::strerror(errno);
      return false;
    }
    dir_ = tmpl;
    bus_ = "sim:bench-daemon-" + std::to_string(::getpid());
    pendant_sock_ = dir_ + "/pendant.sock";
    ctl_sock_ = dir_ + "/ffsim.sock";
    std::vector<std::string> sim{"--plant", fftest::demo_plant_path(), "--bus", bus_, "--ctl", ctl_sock_, "--watchdog-ms", "200"};
    if (::geteuid() == 0) sim.insert(sim.end(), {"--priority", "70"});
    if (!ffsim_.start(sim, err)) return false;
    ffsim_started_ = true;

    robot_ = config::load_robot_file(std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml");
    if (!robot_.robot) {
      err = config::format_errors(robot_.errors);
      return false;
    }
    model_ = model::Model::build(*robot_.robot, &err);
    if (!model_) return false;
    daemon::MasterDriveIoOptions mo;
    mo.master.sync_last = a.schedule == daemon::BusSchedule::sync_last;
    io_ = daemon::make_master_drive_io(*robot_.robot, bus_, mo, err);
    if (!io_ || !io_->bring_up(err)) return false;
    timed_ = std::make_unique<TimedIo>(*io_);

    daemon::CycleConfig cc;
    cc.max_missed_cycles = 200;
    cc.overrun_budget = 1000;
    cycle_ = std::make_unique<daemon::ControlCycle>(*model_, *timed_, cc, false);
    recorder_ = std::make_unique<daemon::Recorder>(cycle_->telemetry(), *model_, dir_ + "/logs");
    recorder_->start_thread();
    daemon::PendantConfig pc;
    pc.pendant_socket = pendant_sock_;
    pc.status_socket = dir_ + "/status.sock";
    pc.waypoint_dir = dir_ + "/waypoints";
    pc.log_events = false;
    for (const auto& j : robot_.robot->joints) {
      pc.joint_names.push_back(j.name);
      pc.node_ids.push_back(j.node_id);
    }
    pendant_ = std::make_unique<daemon::PendantServer>(*cycle_, *model_, recorder_.get(), pc);

    loop_ = std::make_unique<daemon::RtLoop>(*cycle_, cc.period, a.schedule);
    rt::RtConfig rc;
    rc.priority = a.priority;
    rc.cpu = a.cpu;
    if (!thread_.start(rc, [this] {
          while (!go_.load(std::memory_order_acquire)) std::this_thread::sleep_for(1ms);
          loop_->run(stop_);
        }, /*allow_non_rt=*/true, report_)) {
      err = "cannot start the cycle thread: " + report_.summary();
      return false;
    }
    // Like forcefreed --no-rt when the RT setup failed: the figures are then not real-time.
    cycle_->set_rt_ok(true);
    go_.store(true, std::memory_order_release);
    for (int i = 0; i < 200 && !all_fresh(); ++i) std::this_thread::sleep_for(10ms);
    if (!all_fresh()) {
      err = "not every drive answered within 2 s";
      return false;
    }
    if (!pendant_->start(&err)) return false;
    pendant_started_ = true;
    if (!control_.connect(pendant_sock_)) {
      err = "cannot connect to " + pendant_sock_;
      return false;
    }
    return true;
  }

  void shut_down() {
    if (done_) return;
    done_ = true;
    control_.close();
    if (pendant_started_) pendant_->stop();
    if (cycle_ && thread_.running()) {
      daemon::Command off;
      off.kind = daemon::CommandKind::set_mode;
      off.mode = daemon::Mode::disabled;
      cycle_->commands().push(off);
      std::this_thread::sleep_for(50ms);
    }
    stop_ = true;
    go_ = true;
    thread_.join();
    std::string err;
    if (io_ && !io_->shut_down(err)) std::fprintf(stderr, "bench_daemon: drive shutdown: %s\n", err.c_str());
    if (recorder_) recorder_->stop_thread();
    io_.reset();
    if (ffsim_started_) (void)ffsim_.stop();
    (void)drivers::unlink_sim_bus(bus_, err);
    std::error_code ec;
    if (!dir_.empty()) std::filesystem::remove_all(dir_, ec);
  }

  bool all_fresh() const {
    daemon::Status st;
    if (!cycle_->status().load(st)) return false;
    for (int j = 0; j < model_->joints(); ++j)
      if ((st.last.flags[j] & daemon::kJointFresh) == 0) return false;
    return true;
  }
  daemon::Status status() const {
    daemon::Status st;
    (void)cycle_->status().load(st);
    return st;
  }
  bool wait_mode(daemon::Mode m, bool enabled, std::chrono::milliseconds timeout = 5s) const {
    const std::int64_t until = now_ns() + std::chrono::nanoseconds(timeout).count();
    while (now_ns() < until) {
      const daemon::Status st = status();
      bool ok = st.last.mode == m;
      for (int j = 0; ok && enabled && j < model_->joints(); ++j) ok = (st.last.flags[j] & daemon::kJointEnabled) != 0;
      if (ok) return true;
      std::this_thread::sleep_for(10ms);
    }
    return false;
  }

  void snapshot(Snapshot& s) const {
    loop_->wakeup_latency().copy_to(s.wakeup);
    loop_->compute_time().copy_to(s.compute);
    timed_->read_time().copy_to(s.read);
    timed_->law_time().copy_to(s.law);
    timed_->write_time().copy_to(s.write);
    timed_->cpu_time().copy_to(s.cpu);
    const daemon::Status st = status();
    s.cycles = loop_->cycles();
    s.overruns = st.overruns;
    s.missed = st.missed_deadlines;
    s.late_data = timed_->degraded();
  }

  // Runs `seconds` in the current mode and returns what the cycle did meanwhile.
  std::unique_ptr<Phase> measure(int seconds) const {
    auto a = std::make_unique<Snapshot>(), b = std::make_unique<Snapshot>();
    auto p = std::make_unique<Phase>();
    snapshot(*a);
    const std::int64_t t0 = now_ns();
    std::uint32_t faults = 0;
    for (const std::int64_t until = t0 + seconds * 1'000'000'000LL; now_ns() < until;) {
      std::this_thread::sleep_for(50ms);
      faults |= status().fault_latched;
    }
    snapshot(*b);
    p->seconds = static_cast<double>(now_ns() - t0) * 1e-9;
    p->wakeup = b->wakeup.since(a->wakeup);
    p->compute = b->compute.since(a->compute);
    p->read = b->read.since(a->read);
    p->law = b->law.since(a->law);
    p->write = b->write.since(a->write);
    p->cpu = b->cpu.since(a->cpu);
    p->cycles = b->cycles - a->cycles;
    p->overruns = b->overruns - a->overruns;
    p->missed = b->missed - a->missed;
    p->late_data = b->late_data - a->late_data;
    p->faults = faults;
    p->mode_at_end = std::string(daemon::mode_name(status().last.mode));
    return p;
  }

  LineClient& control() { return control_; }
  const std::string& pendant_socket() const { return pendant_sock_; }
  const std::string& ctl_socket() const { return ctl_sock_; }
  const rt::RtReport& report() const { return report_; }
  daemon::PendantServer& pendant() { return *pendant_; }

 private:
  std::string dir_, bus_, pendant_sock_, ctl_sock_;
  fftest::FfsimProcess ffsim_;
  bool ffsim_started_ = false, pendant_started_ = false, done_ = false;
  config::LoadResult robot_;
  std::optional<model::Model> model_;
  std::unique_ptr<daemon::MasterDriveIo> io_;
  std::unique_ptr<TimedIo> timed_;
  std::unique_ptr<daemon::ControlCycle> cycle_;
  std::unique_ptr<daemon::Recorder> recorder_;
  std::unique_ptr<daemon::PendantServer> pendant_;
  std::unique_ptr<daemon::RtLoop> loop_;
  rt::RtThread thread_;
  rt::RtReport report_;
  std::atomic<bool> go_{false}, stop_{false};
  LineClient control_;
};

// --- teach: the enabling keepalive and a hand moving the arm ---------------------------------

class Teacher {
 public:
  Teacher(const std::string& pendant, const std::string& ctl) : pendant_(pendant), ctl_(ctl) {}
  ~Teacher() { stop(); }
  // Holds the enabling device at 50 Hz and asks for teach on the same connection (ffctl teach);
  // a hand spring pulls the TCP around a circle of 10 cm radius, 8 s per turn.
  bool start(std::string& err) {
    std::string reply;
    if (!ffsim::ctl_request(ctl_, R"({"cmd":"state"})", reply, err)) return false;
    const json s = json::parse(reply, nullptr, false);
    if (!s.is_object() || !s.contains("tcp_m")) {
      err = "ffsim state without tcp_m: " + reply;
      return false;
    }
    for (int i = 0; i < 3; ++i) tcp0_[i] = s["tcp_m"][i].get<double>();
    if (!client_.connect(pendant_)) {
      err = "cannot connect to the pendant socket";
      return false;
    }
    if (!ok_reply(client_.request(R"("cmd":"enable")"))) {
      err = "enable refused";
      return false;
    }
    stop_ = false;
    keepalive_ = std::thread([this] {
      bool asked = false;
      while (!stop_.load()) {
        (void)client_.request(R"("cmd":"enable")");
        if (!asked) {  // again while the gravity check settles or probes (daemon/modes.hpp)
          const json r = client_.request(R"("cmd":"mode","mode":"teach")");
          const std::string msg = r.contains("error") && r["error"].is_object() ? r["error"].value("message", "") : "";
          asked = ok_reply(r) || !daemon::teach_retry_reason(msg);
          if (!ok_reply(r) && asked) std::fprintf(stderr, "bench_daemon: teach refused: %s\n", r.dump().c_str());
        }
        std::this_thread::sleep_for(20ms);
      }
      (void)client_.request(R"("cmd":"release")");
      client_.close();
    });
    hand_ = std::thread([this] {
      const std::int64_t t0 = now_ns();
      std::string r, e;
      while (!stop_.load()) {
        const double t = static_cast<double>(now_ns() - t0) * 1e-9, w = 2.0 * M_PI / 8.0, radius = 0.10;
        char req[256];
        std::snprintf(req, sizeof req,
                      R"({"cmd":"hand","target":[%.5f,%.5f,%.5f],"stiffness":400,"damping":80,"max_force":60})",
                      tcp0_[0] + radius * (std::cos(w * t) - 1.0), tcp0_[1] + radius * std::sin(w * t), tcp0_[2]);
        (void)ffsim::ctl_request(ctl_, req, r, e);
        std::this_thread::sleep_for(50ms);
      }
      (void)ffsim::ctl_request(ctl_, R"({"cmd":"release"})", r, e);
    });
    return true;
  }
  void stop() {
    stop_ = true;
    if (keepalive_.joinable()) keepalive_.join();
    if (hand_.joinable()) hand_.join();
  }

 private:
  std::string pendant_, ctl_;
  LineClient client_;
  double tcp0_[3]{};
  std::atomic<bool> stop_{false};
  std::thread keepalive_, hand_;
};

// --- output ----------------------------------------------------------------------------------

double ratio(double a, double b) { return b > 0 ? a / b : (a > 0 ? std::numeric_limits<double>::infinity() : 1.0); }

void print_row(const char* what, const rt::HistogramCounts& h) {
  std::printf("  %-14s n=%7llu p50 %6.0f us  p99 %6.0f us  p99.9 %6.0f us  max %7.0f us\n", what,
              static_cast<unsigned long long>(h.count), h.percentile_us(0.5), h.percentile_us(0.99), h.percentile_us(0.999),
              h.percentile_us(1.0));
}

void print_figures(const std::string& prefix, const rt::HistogramCounts& h) {
  std::printf("figure %s_p50_us: %.0f\nfigure %s_p99_us: %.0f\nfigure %s_p999_us: %.0f\nfigure %s_max_us: %.0f\n", prefix.c_str(),
              h.percentile_us(0.5), prefix.c_str(), h.percentile_us(0.99), prefix.c_str(), h.percentile_us(0.999), prefix.c_str(),
              h.percentile_us(1.0));
}

std::string fault_text(std::uint32_t f) {
  if (f == 0) return "none";
  std::string s;
  const char* names[] = {"drive", "data_lost", "hard_limit", "non_finite", "overrun", "estop", "speed", "bus", "bus_down"};
  for (int b = 0; b < 9; ++b)
    if (f & (1u << b)) s += (s.empty() ? "" : ",") + std::string(names[b]);
  return s;
}

void print_phase(const char* name, const Phase& p, bool split) {
  std::printf("== %s: %.1f s, %llu cycles, mode at end %s, overruns %llu (%llu deadlines missed), faults %s\n", name, p.seconds,
              static_cast<unsigned long long>(p.cycles), p.mode_at_end.c_str(), static_cast<unsigned long long>(p.overruns),
              static_cast<unsigned long long>(p.missed), fault_text(p.faults).c_str());
  print_row("wake-up", p.wakeup);
  print_row("compute", p.compute);
  print_row("compute cpu", p.cpu);
  std::printf("  cycles with a drive's TPDO not in by the bus deadline (60 %% into the period): %llu (%.2f %%)\n",
              static_cast<unsigned long long>(p.late_data),
              p.cycles ? 100.0 * static_cast<double>(p.late_data) / static_cast<double>(p.cycles) : 0.0);
  if (split) {
    print_row("  bus read", p.read);
    print_row("  law", p.law);
    print_row("  bus write", p.write);
  }
}

int usage() {
  std::fprintf(stderr,
               "usage: bench_daemon [--seconds S] [--rounds R] [--priority P] [--cpu C] [--clients N] [--only compute|flood]\n"
               "                    [--schedule sync-last|wait]\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; i += 2) {
    const std::string k = argv[i];
    if (i + 1 >= argc) return usage();
    const std::string v = argv[i + 1];
    char* end = nullptr;
    const long n = std::strtol(v.c_str(), &end, 10);
    const bool num = end != v.c_str() && *end == '\0';
    if (k == "--only" && (v == "compute" || v == "flood")) {
      a.compute = v == "compute";
      a.flood = v == "flood";
    } else if (k == "--schedule" && (v == "sync-last" || v == "wait")) {
      a.schedule = v == "wait" ? daemon::BusSchedule::wait_for_inputs : daemon::BusSchedule::sync_last;
    } else if (k == "--seconds" && num && n >= 1) a.seconds = static_cast<int>(n);
    else if (k == "--rounds" && num && n >= 1) a.rounds = static_cast<int>(n);
    else if (k == "--priority" && num && n >= 1 && n <= 99) a.priority = static_cast<int>(n);
    else if (k == "--cpu" && num && n >= -1) a.cpu = static_cast<int>(n);
    else if (k == "--clients" && num && n >= 1 && n <= 120) a.clients = static_cast<int>(n);
    else return usage();
  }
  if (a.cpu >= static_cast<int>(std::thread::hardware_concurrency())) {
    std::fprintf(stderr, "bench_daemon: --cpu %d: this machine has %u CPUs\n", a.cpu, std::thread::hardware_concurrency());
    return 2;
  }

  Daemon d;
  std::string err;
  if (!d.start(a, err)) {
    std::fprintf(stderr, "bench_daemon: %s\n", err.c_str());
    return 1;
  }
  std::printf("cycle thread: %s, priority %d, cpu %d; ffsim (6 drives, demo plant) on a sim bus%s\n", d.report().summary().c_str(),
              a.priority, a.cpu, ::geteuid() == 0 ? ", its emulation thread SCHED_FIFO 70" : "");
  if (!d.report().realtime || !d.report().memory_locked)
    std::printf("WARNING: real-time setup incomplete (%s): run as root or with LimitRTPRIO/LimitMEMLOCK; the figures below are NOT real-time\n",
                d.report().summary().c_str());

  if (!ok_reply(d.control().request(R"("cmd":"mode","mode":"hold")")) || !d.wait_mode(daemon::Mode::hold, true)) {
    std::fprintf(stderr, "bench_daemon: the cycle did not enter hold with every drive enabled\n");
    return 1;
  }
  std::this_thread::sleep_for(500ms);  // settle

  if (a.compute) {
    const auto hold = d.measure(a.seconds);
    print_phase("hold", *hold, true);
    Teacher teacher(d.pendant_socket(), d.ctl_socket());
    if (!teacher.start(err) || !d.wait_mode(daemon::Mode::teach, true)) {
      std::fprintf(stderr, "bench_daemon: teach did not start: %s\n", err.c_str());
      return 1;
    }
    const auto teach = d.measure(a.seconds);
    teacher.stop();
    print_phase("teach (hand moving the arm)", *teach, true);
    if (!d.wait_mode(daemon::Mode::hold, true)) {
      std::fprintf(stderr, "bench_daemon: no hold after teach\n");
      return 1;
    }
    print_figures("daemon_hold_compute", hold->compute);
    print_figures("daemon_teach_compute", teach->compute);
    print_figures("daemon_hold_compute_cpu", hold->cpu);
    print_figures("daemon_teach_compute_cpu", teach->cpu);
    std::printf("figure daemon_hold_bus_read_p50_us: %.0f\nfigure daemon_hold_law_p50_us: %.0f\n", hold->read.percentile_us(0.5),
                hold->law.percentile_us(0.5));
    std::printf("figure daemon_teach_bus_read_p50_us: %.0f\nfigure daemon_teach_law_p50_us: %.0f\n", teach->read.percentile_us(0.5),
                teach->law.percentile_us(0.5));
    std::printf("figure daemon_hold_wakeup_p999_us: %.0f\nfigure daemon_teach_wakeup_p999_us: %.0f\n", hold->wakeup.percentile_us(0.999),
                teach->wakeup.percentile_us(0.999));
    std::printf("figure daemon_hold_overruns_per_s: %.2f\nfigure daemon_teach_overruns_per_s: %.2f  (schedule %s)\n",
                hold->seconds > 0 ? static_cast<double>(hold->overruns) / hold->seconds : 0.0,
                teach->seconds > 0 ? static_cast<double>(teach->overruns) / teach->seconds : 0.0,
                a.schedule == daemon::BusSchedule::sync_last ? "sync-last" : "wait");
    std::this_thread::sleep_for(500ms);
  }

  if (a.flood) {
    auto quiet = std::make_unique<Phase>(), flood = std::make_unique<Phase>();
    Flood::Totals tot;
    const daemon::PendantServer::Counters c0 = d.pendant().counters();
    double flood_s = 0;
    std::vector<double> probe_quiet, probe_flood;
    std::uint64_t probe_failed_quiet = 0, probe_failed_flood = 0;
    for (int r = 0; r < a.rounds; ++r) {
      {
        Probe probe(d.pendant_socket());
        quiet->add(*d.measure(a.seconds));
        probe.stop();
        probe_quiet.insert(probe_quiet.end(), probe.rtt_us().begin(), probe.rtt_us().end());
        probe_failed_quiet += probe.failed();
      }
      Flood f(d.pendant_socket(), a.clients, 2);
      const std::int64_t t0 = now_ns();
      f.start();
      Probe probe(d.pendant_socket());
      flood->add(*d.measure(a.seconds));
      probe.stop();
      f.stop();
      flood_s += static_cast<double>(now_ns() - t0) * 1e-9;
      tot.add(f.totals());
      probe_flood.insert(probe_flood.end(), probe.rtt_us().begin(), probe.rtt_us().end());
      probe_failed_flood += probe.failed();
      std::this_thread::sleep_for(200ms);  // the server closes the connections
    }
    const daemon::PendantServer::Counters c1 = d.pendant().counters();
    print_phase("hold, no clients", *quiet, false);
    char name[96];
    std::snprintf(name, sizeof name, "hold, flood (%d clients + 1 never reading + 1 invalid lines)", a.clients);
    print_phase(name, *flood, false);
    const double served = static_cast<double>(tot.status_replies + tot.garbage_errors + tot.garbage_ok);
    std::printf("figure flood_requests_per_s: %.0f\n", served / flood_s);
    std::printf("figure flood_status_replies_per_s: %.0f\n", static_cast<double>(tot.status_replies) / flood_s);
    std::printf("figure flood_telemetry_lines_per_s: %.0f\n", static_cast<double>(tot.telemetry_lines) / flood_s);
    std::printf("figure flood_invalid_lines_answered: %llu (unexpected ok replies: %llu)\n",
                static_cast<unsigned long long>(tot.garbage_errors), static_cast<unsigned long long>(tot.garbage_ok));
    std::printf("figure flood_non_reader_dropped_by_server: %llu of %llu connections\n",
                static_cast<unsigned long long>(tot.non_reader_drops), static_cast<unsigned long long>(tot.non_reader_connects));
    std::printf("figure flood_server_dropped_clients: %llu, telemetry lines dropped: %llu, busy replies: %llu\n",
                static_cast<unsigned long long>(c1.dropped_clients - c0.dropped_clients),
                static_cast<unsigned long long>(c1.telemetry_lines_dropped - c0.telemetry_lines_dropped),
                static_cast<unsigned long long>(c1.busy_replies - c0.busy_replies));
    if (a.clients >= 8)
      std::printf("figure flood_telemetry_per_subscriber_hz: %.1f (subscribed at 100 Hz)\n",
                static_cast<double>(tot.telemetry_lines) / flood_s / static_cast<double>(a.clients / 8));
    for (const auto& [what, v, failed] : {std::tuple{"quiet", &probe_quiet, probe_failed_quiet}, std::tuple{"flood", &probe_flood, probe_failed_flood}})
      std::printf("figure pendant_status_rtt_%s_p50_us: %.0f\nfigure pendant_status_rtt_%s_p99_us: %.0f\n"
                  "figure pendant_status_rtt_%s_max_us: %.0f (%zu requests, %llu without a reply in 2 s)\n",
                  what, quantile(*v, 0.5), what, quantile(*v, 0.99), what, quantile(*v, 1.0), v->size(),
                  static_cast<unsigned long long>(failed));
    if (tot.lost + tot.connect_failures > 0)
      std::printf("flood clients: %llu connections lost, %llu connects refused (backlog)\n", static_cast<unsigned long long>(tot.lost),
                  static_cast<unsigned long long>(tot.connect_failures));
    print_figures("flood_quiet_wakeup", quiet->wakeup);
    print_figures("flood_wakeup", flood->wakeup);
    print_figures("flood_quiet_compute", quiet->compute);
    print_figures("flood_compute", flood->compute);
    for (const auto& [what, q, f] : {std::tuple{"wakeup", &quiet->wakeup, &flood->wakeup}, std::tuple{"compute", &quiet->compute, &flood->compute}}) {
      std::printf("ratio flood_%s_p50: %.2f\nratio flood_%s_p99: %.2f\nratio flood_%s_p999: %.2f\nratio flood_%s_max: %.2f\n", what,
                  ratio(f->percentile_us(0.5), q->percentile_us(0.5)), what, ratio(f->percentile_us(0.99), q->percentile_us(0.99)),
                  what, ratio(f->percentile_us(0.999), q->percentile_us(0.999)), what,
                  ratio(f->percentile_us(1.0), q->percentile_us(1.0)));
    }
  }
  std::fflush(stdout);
  d.shut_down();
  return 0;
}
