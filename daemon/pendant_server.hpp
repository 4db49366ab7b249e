// The teach-pendant server of forcefreed: the protocol of daemon/pendant_protocol.hpp on
// two Unix sockets, served by ONE non-RT thread (poll(2) over the listening sockets, every
// client and an eventfd for stop()).
//
// Threading contract:
//   RT cycle  --replies/events rings, status seqlock-->  server thread (the single consumer)
//   server thread  --commands ring-->  RT cycle         (the single producer)
// So nobody else may push commands into, or pop replies/events from, this ControlCycle
// while the server runs. The server never blocks on the cycle: a request waits for its
// CommandReply asynchronously and is answered `busy` after reply_timeout. A slow client
// never delays others: sockets are non-blocking, each client's output is bounded (telemetry
// lines are dropped and counted once it holds telemetry_backlog_bytes; a client whose
// output exceeds max_output_bytes is dropped) and so are the bytes read and the requests
// handled per client and round (a flood cannot starve the enabling keepalive).
// RecorderControl's methods are called on the server thread: they must return promptly.
#pragma once

#include "daemon/cycle.hpp"
#include "daemon/recorder_control.hpp"
#include "daemon/pendant_protocol.hpp"

#include <sys/types.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

namespace ff::daemon {

struct PendantConfig {
  std::string pendant_socket{protocol::kDefaultPendantSocket};
  std::string status_socket{protocol::kDefaultStatusSocket};
  gid_t control_gid = static_cast<gid_t>(-1);  // -1: no group (root and the daemon's uid only)
  std::string waypoint_dir;                    // empty: waypoint save/load refused
  std::vector<std::string> joint_names;        // default J1..Jn
  std::vector<int> node_ids;                   // CANopen node per joint, default 1..n
  std::chrono::milliseconds reply_timeout{200};
  std::size_t max_clients = 128;
  std::size_t max_output_bytes = 256 * 1024;
  std::size_t telemetry_backlog_bytes = 64 * 1024;
  std::size_t max_pending_per_client = 16;
  // play: joint speed = min(model speed_max, playback_speed_limit_rad_s)
  double playback_speed_limit_rad_s = 0.5;
  double playback_accel_rad_s2 = 1.0, playback_jerk_rad_s3 = 10.0;
  // identify: targets stay this far inside the joint limits, speeds below this share of the max
  double identify_margin_rad = 0.1;
  double identify_speed_ratio = 0.8;
  bool log_events = true;  // cycle events to stderr (the journal)
  ReloadControl* reload = nullptr;  // `reload` (daemon/reload.hpp); null: refused. Must outlive the server.
};

class PendantServer {
 public:
  // Not RT. The cycle, model and recorder (may be null) must outlive the server.
  PendantServer(ControlCycle& cycle, const model::Model& model, RecorderControl* recorder, PendantConfig config);
  ~PendantServer();
  PendantServer(const PendantServer&) = delete;
  PendantServer& operator=(const PendantServer&) = delete;

  // Creates both sockets (refuses if a daemon already listens on either path; unlinks stale
  // ones) and starts the server thread. false and *error on failure (nothing left running).
  bool start(std::string* error);
  // Stops the thread, closes every client (releasing a held enabling device first, best
  // effort) and removes the socket files. Idempotent.
  void stop();

  struct Counters {
    std::uint64_t accepted = 0, dropped_clients = 0, telemetry_lines_dropped = 0;
    std::uint64_t busy_replies = 0, permission_refusals = 0, clients = 0;
    std::uint64_t requests = 0;  // request lines handled (valid or not)
  };
  Counters counters() const noexcept;  // any thread

  class Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace ff::daemon
