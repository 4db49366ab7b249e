// The teach-pendant server of forcefreed: the protocol of daemon/pendant_protocol.hpp on
// two Unix sockets, each served by its OWN thread (poll(2) over its listening socket, its
// clients and an eventfd for stop()):
//   pendant thread  pendant.sock (0660, control group): every command. With
//                   PendantConfig::pendant_rt_priority > 0 it runs SCHED_FIFO at that
//                   priority (forcefreed: the cycle's priority - 10), so the enabling
//                   keepalive, estop and mode changes are served under CPU load.
//   status thread   status.sock (0666, anyone): read-only commands only, SCHED_OTHER.
// The two share nothing a status client can hold up: separate client limits
// (max_pendant_clients with reserved_control_slots for control-capable clients,
// max_status_clients), separate poll loops, and the few shared data (event history,
// waypoints, the drives note) sit behind one priority-inheritance mutex held only for copies.
// Idle clients that cannot control (every status.sock client, and pendant.sock clients
// without control rights) are dropped after idle_timeout without a request or subscription.
//
// Threading contract:
//   RT cycle  --replies/events rings, status seqlock-->  pendant thread (the single consumer)
//   pendant thread  --commands ring-->  RT cycle        (the single producer)
// So nobody else may push commands into, or pop replies/events from, this ControlCycle
// while the server runs (the status thread only reads the status seqlock). The server never blocks on the cycle: a request waits for its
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
  std::size_t max_pendant_clients = 32;    // pendant.sock
  std::size_t reserved_control_slots = 8;  // of those, kept for clients that may control
  std::size_t max_status_clients = 128;    // status.sock
  // A client that may not control, with no request for this long and no subscription, is
  // dropped (a read-only client cannot hold a slot for ever).
  std::chrono::milliseconds idle_timeout{10000};
  int pendant_rt_priority = 0;  // > 0: SCHED_FIFO priority of the pendant thread (best effort)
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
    std::uint64_t refused_connections = 0, idle_timeouts = 0;
    bool pendant_realtime = false;  // the pendant thread runs SCHED_FIFO
  };
  Counters counters() const noexcept;  // any thread

  // Any thread. What status says about the drives while the cycle is not running (start-up:
  // "waiting for drives: joints 1-6 not answering"; a re-configuration): a non-empty note
  // with cycle_paused = true makes commands for the cycle refused with the note (instead of
  // `busy` after the reply timeout), and `status` answers with mode "starting" until the
  // cycle has published one. An empty note: the drives are up.
  void set_drives_note(const std::string& note, bool cycle_paused);
  // Any thread: warnings shown in status ("warnings": [...]), e.g. an unknown --group.
  void set_warnings(std::vector<std::string> warnings);

  class Impl;
  struct Shared;

 private:
  std::unique_ptr<Shared> shared_;
  std::unique_ptr<Impl> pendant_, status_;
};

}  // namespace ff::daemon
