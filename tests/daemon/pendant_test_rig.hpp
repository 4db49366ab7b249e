// A forcefreed without the bus, for tests of the pendant server: the demo plant behind a
// PlantDriveIo, a ControlCycle stepped at 1 kHz on its own thread (absolute CLOCK_MONOTONIC
// sleeps, like the RT thread), and a PendantServer on sockets in a fresh temp directory.
// Plus a blocking line client with timeouts.
#pragma once

#include "config/plant_loader.hpp"
#include "daemon/pendant_server.hpp"
#include "plant_drive_io.hpp"

#include <nlohmann/json.hpp>

#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

namespace ff::daemon::testing {

using json = nlohmann::json;

inline std::int64_t now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

class FakeRecorder : public RecorderControl {
 public:
  bool start(std::string* p) override {
    if (recording_) {
      *p = "already recording";
      return false;
    }
    recording_ = true;
    *p = path_ = "/tmp/fake-" + std::to_string(++n_) + ".csv";
    return true;
  }
  bool stop(std::string* p) override {
    if (!recording_) {
      *p = "not recording";
      return false;
    }
    recording_ = false;
    *p = path_;
    return true;
  }
  RecorderStats stats() override {
    RecorderStats st;
    st.recording = recording_;
    st.path = path_;
    st.rows = 1000u * static_cast<unsigned>(n_);
    return st;
  }

 private:
  bool recording_ = false;
  std::string path_;
  int n_ = 0;
};

struct ServerRig {
  static constexpr gid_t kControlGid = 4242;
  std::optional<model::Model> model, truth;
  std::unique_ptr<model::PlantSim> plant;
  std::unique_ptr<PlantDriveIo> io;
  std::unique_ptr<ControlCycle> cycle;
  FakeRecorder recorder;
  std::unique_ptr<PendantServer> server;
  std::string dir, pendant, status, waypoints;
  std::atomic<bool> stop{false};
  std::atomic<std::uint64_t> steps{0};
  std::thread rt;

  explicit ServerRig(PendantConfig cfg = {}) {
    const auto r = config::load_plant_file(std::string(FF_SOURCE_DIR) + "/config/plants/demo.yaml");
    if (!r.plant) throw std::runtime_error(config::format_errors(r.errors));
    std::string err;
    if (!config::build_plant(*r.plant, model, truth, &err)) throw std::runtime_error(err);
    plant = std::make_unique<model::PlantSim>(*truth, r.plant->options);
    model::VecJ q = model::VecJ::Zero(model->joints());
    q[1] = 0.3;
    plant->reset(q);
    io = std::make_unique<PlantDriveIo>(*plant, std::chrono::milliseconds(1));
    cycle = std::make_unique<ControlCycle>(*model, *io, CycleConfig{}, true);
    rt = std::thread([this] {
      std::int64_t next = now_ns();
      while (!stop.load(std::memory_order_acquire)) {
        const std::int64_t t = now_ns();
        cycle->step(t, t + 500'000, 0);
        steps.fetch_add(1, std::memory_order_relaxed);
        next += 1'000'000;
        if (next < t) next = t + 1'000'000;
        timespec ts{static_cast<time_t>(next / 1'000'000'000), static_cast<long>(next % 1'000'000'000)};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
        }
      }
    });
    char tmpl[] = "/tmp/ff-pendant-XXXXXX";
    if (!mkdtemp(tmpl)) throw std::runtime_error("mkdtemp");
    dir = tmpl;
    chmod(dir.c_str(), 0755);  // other uids must reach the sockets (permission tests)
    pendant = dir + "/pendant.sock";
    status = dir + "/status.sock";
    waypoints = dir + "/waypoints";
    std::filesystem::create_directory(waypoints);
    cfg.pendant_socket = pendant;
    cfg.status_socket = status;
    cfg.control_gid = kControlGid;
    cfg.waypoint_dir = waypoints;
    cfg.log_events = false;
    server = std::make_unique<PendantServer>(*cycle, *model, &recorder, cfg);
    if (!server->start(&err)) throw std::runtime_error("server start: " + err);
    // Let the cycle publish a status first.
    while (steps.load() < 5) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ~ServerRig() {
    if (server) server->stop();
    stop.store(true, std::memory_order_release);
    rt.join();
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
};

// Connects to a Unix socket; sends and receives lines with timeouts.
class LineClient {
 public:
  explicit LineClient(const std::string& path) {
    fd_ = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, path.c_str(), sizeof a.sun_path - 1);
    if (fd_ < 0 || connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
      throw std::runtime_error("connect " + path + ": " + std::strerror(errno));
  }
  ~LineClient() { close(); }
  LineClient(const LineClient&) = delete;
  LineClient& operator=(const LineClient&) = delete;
  void close() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  int fd() const { return fd_; }

  void send_raw(const std::string& s) {
    std::size_t off = 0;
    while (off < s.size()) {
      const ssize_t w = ::send(fd_, s.data() + off, s.size() - off, MSG_NOSIGNAL);
      if (w <= 0) throw std::runtime_error("send failed");
      off += static_cast<size_t>(w);
    }
  }
  // One line, or nullopt after timeout_ms.
  std::optional<std::string> line(int timeout_ms = 2000) {
    const std::int64_t end = now_ns() + std::int64_t{timeout_ms} * 1'000'000;
    for (;;) {
      const std::size_t nl = buf_.find('\n');
      if (nl != std::string::npos) {
        std::string l = buf_.substr(0, nl);
        buf_.erase(0, nl + 1);
        return l;
      }
      const std::int64_t left = end - now_ns();
      if (left <= 0) return std::nullopt;
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(left / 1'000'000) + 1) <= 0) continue;
      char b[65536];
      const ssize_t r = ::recv(fd_, b, sizeof b, 0);
      if (r <= 0) return std::nullopt;
      buf_.append(b, static_cast<size_t>(r));
    }
  }
  // Sends a request and returns the reply with its id (pushed lines are skipped).
  json request(json req, int timeout_ms = 2000) {
    if (!req.contains("id")) req["id"] = ++id_;
    send_raw(req.dump() + "\n");
    return reply_for(req["id"], timeout_ms);
  }
  json reply_for(const json& id, int timeout_ms = 2000) {
    const std::int64_t end = now_ns() + std::int64_t{timeout_ms} * 1'000'000;
    while (now_ns() < end) {
      auto l = line(static_cast<int>((end - now_ns()) / 1'000'000) + 1);
      if (!l) break;
      json j = json::parse(*l, nullptr, false);
      if (j.is_object() && j.contains("id") && j["id"] == id) return j;
    }
    return json{{"timeout", true}};
  }
  json cmd(const std::string& name, json args = json::object()) {
    args["cmd"] = name;
    return request(args);
  }

 private:
  int fd_ = -1;
  std::string buf_;
  int id_ = 0;
};

inline std::string error_code(const json& reply) {
  if (reply.contains("error") && reply["error"].contains("code")) return reply["error"]["code"].get<std::string>();
  return "";
}

}  // namespace ff::daemon::testing
