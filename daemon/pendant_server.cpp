// The pendant server (see pendant_server.hpp for the threading contract and
// pendant_protocol.hpp for the grammar). Everything here runs on the server thread except
// the constructor, start(), stop() and counters().
#include "daemon/pendant_server.hpp"

#include "rt/pi_mutex.hpp"

#include "daemon/journal.hpp"
#include "daemon/pendant_request.hpp"

#include "model/trajectory.hpp"

#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <grp.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <pwd.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <variant>

#ifndef FF_VERSION
#define FF_VERSION "0.0.0"
#endif

namespace ff::daemon {

using json = nlohmann::json;
namespace proto = protocol;

namespace {

constexpr double kRadToDeg = 57.295779513082320876798;
constexpr std::int64_t kReplyGrace_ns = 50'000'000;  // a reply's way back after the cycle handled it
constexpr std::size_t kReadChunk = 16384;  // per client and round (read_client)
constexpr int kLinesPerRound = 4;          // requests per client and round (read_client)
static_assert(kReadChunk > proto::kMaxLineBytes + 1, "an overlong line must fit in one buffer to be seen");

std::int64_t mono_ns() noexcept {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

std::string sys_error(const std::string& what) { return what + ": " + std::strerror(errno); }

// sd-daemon(3) priority prefix of a cycle event's journal line: faults at err, the events
// that end or refuse an operator's action at warning/notice, the rest at info.
int event_priority(EventKind k) noexcept {
  switch (k) {
    case EventKind::fault: return 3;
    case EventKind::keepalive_lost:
    case EventKind::overrun:
    case EventKind::drive_event:
    case EventKind::gravity_check: return 4;
    case EventKind::refused: return 5;
    default: return 6;
  }
}

std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

// A bad argument inside a command handler: becomes a bad_argument reply.
struct ArgError {
  std::string message;
};
// A refusal decided by the server (not the cycle): becomes a refused reply.
struct Refusal {
  std::string message;
};

// --- trajectories handed to the cycle --------------------------------------------------

class PathTrajectory final : public JointTrajectory {
 public:
  PathTrajectory(std::vector<model::VecJ> pts, const std::vector<model::MotionLimits>& lim, double scale, int n)
      : path_(std::move(pts), lim, scale), n_(n) {}
  double duration_s() const noexcept override { return path_.duration_s(); }
  void sample(double t_s, double* q, double* dq, double* ddq, int n) const noexcept override {
    model::VecJ vq, vdq, vddq;  // fixed maximum size: no allocation
    path_.sample(t_s, vq, vdq, vddq);
    for (int j = 0; j < n && j < n_; ++j) {
      q[j] = vq[j];
      dq[j] = vdq[j];
      ddq[j] = vddq[j];
    }
  }

 private:
  model::WaypointPath path_;
  int n_;
};

// Per joint: held at q0, or one of model/trajectory.hpp's experiments.
class ExperimentTrajectory final : public JointTrajectory {
 public:
  struct Hold {
    double q0;
  };
  struct Steps {
    model::ConstantVelocitySteps steps;
    double q0, sign;  // sign -1: mirrored about q0 (the experiment runs downwards)
  };
  using Joint = std::variant<Hold, Steps, model::GrowingSine, model::Chirp>;

  ExperimentTrajectory(std::vector<Joint> joints, double duration_s) : joints_(std::move(joints)), T_(duration_s) {}
  double duration_s() const noexcept override { return T_; }
  void sample(double t_s, double* q, double* dq, double* ddq, int n) const noexcept override {
    const double t = std::min(t_s, T_);
    for (int j = 0; j < n && j < static_cast<int>(joints_.size()); ++j) {
      model::MotionSample s;
      const Joint& jt = joints_[static_cast<size_t>(j)];
      if (const auto* h = std::get_if<Hold>(&jt)) {
        s.q = h->q0;
      } else if (const auto* st = std::get_if<Steps>(&jt)) {
        s = st->steps.sample(t);
        s.q = st->q0 + st->sign * (s.q - st->q0);
        s.dq *= st->sign;
        s.ddq *= st->sign;
      } else if (const auto* gs = std::get_if<model::GrowingSine>(&jt)) {
        s = gs->sample(t);
      } else if (const auto* ch = std::get_if<model::Chirp>(&jt)) {
        s = ch->sample(t);
      }
      q[j] = s.q;
      dq[j] = s.dq;
      ddq[j] = s.ddq;
    }
  }

 private:
  std::vector<Joint> joints_;
  double T_;
};

// --- argument access ---------------------------------------------------------------------

void allow_keys(const json& req, std::initializer_list<std::string_view> keys) {
  for (auto it = req.begin(); it != req.end(); ++it) {
    const std::string& k = it.key();
    if (k == "id" || k == "cmd") continue;
    if (std::find(keys.begin(), keys.end(), k) == keys.end())
      throw ArgError{"unknown argument '" + k + "' for " + req["cmd"].get<std::string>()};
  }
}

double number(const json& v, std::string_view name) {
  if (!v.is_number()) throw ArgError{std::string(name) + " must be a number"};
  const double d = v.get<double>();
  if (!std::isfinite(d)) throw ArgError{std::string(name) + " must be finite"};
  return d;
}

double number_or(const json& req, const char* key, double dflt) {
  return req.contains(key) ? number(req[key], key) : dflt;
}

std::string string_arg(const json& req, const char* key) {
  if (!req.contains(key)) throw ArgError{std::string("missing argument '") + key + "'"};
  if (!req[key].is_string()) throw ArgError{std::string(key) + " must be a string"};
  return req[key].get<std::string>();
}

int joint_arg(const json& v, int n, std::string_view what) {
  if (!v.is_number_integer()) throw ArgError{std::string(what) + " must be a joint number 1.." + std::to_string(n)};
  const auto j = v.get<std::int64_t>();
  if (j < 1 || j > n) throw ArgError{std::string(what) + " must be a joint number 1.." + std::to_string(n)};
  return static_cast<int>(j - 1);
}

json bit_names(std::uint32_t bits, const auto& table) {
  json a = json::array();
  for (const auto& b : table)
    if (bits & b.bit) a.push_back(b.name);
  return a;
}

// A joint set (status' "locked", "recovery") as joint numbers from 1.
json joint_list(JointMask mask, int n) {
  json a = json::array();
  for (int j = 0; j < n; ++j)
    if (mask & joint_bit(j)) a.push_back(j + 1);
  return a;
}

// What a drive reported (events' "drive", status' "fault_emcy").
json drive_json(const DriveEvent& d) {
  const auto k = static_cast<std::size_t>(d.kind);
  char hex[8];
  std::snprintf(hex, sizeof hex, "0x%04X", static_cast<unsigned>(d.code));
  json j = {{"event", k < proto::kDriveEventNames.size() ? proto::kDriveEventNames[k] : "?"},
            {"joint", d.joint >= 0 ? json(d.joint + 1) : json(nullptr)},
            {"node", d.node},
            {"code", d.code},
            {"code_hex", hex},
            {"name", std::string(d.name)},
            {"text", std::string(d.text)}};
  if (d.kind == DriveEventKind::emcy) {
    j["error_register"] = d.error_register;
    j["vendor"] = std::vector<int>(d.vendor.begin(), d.vendor.end());
  }
  return j;
}

// A reason with the gravity check's numbers (daemon/gravity_check.hpp), e.g. "gravity check:
// J2 measured 172.3 Nm, model gravity 114.9 Nm, allowed +- 40.1 Nm: <reason>".
std::string gravity_reason(std::string_view reason, const GravityReport& g) {
  if (g.joint < 0 || (g.verdict != GravityVerdict::inconsistent && g.verdict != GravityVerdict::cannot_tell))
    return std::string(reason);
  char buf[200];
  std::snprintf(buf, sizeof buf, "gravity check: J%d measured %.1f Nm (drive current x the file's kt), model gravity %.1f Nm, "
                "allowed difference +- %.1f Nm: ", g.joint + 1, g.tau_meas_Nm, g.tau_model_Nm, g.band_Nm);
  return buf + std::string(reason);
}

// A contact's reason with its numbers (daemon/contact_check.hpp), e.g. "contact: flange force
// beyond its threshold: |F| 34.2 N +- 3.1 N > 20.0 N, F (0.3, -34.1, 1.0) N, joint J2 12.0 Nm +- 1.1 Nm".
std::string contact_reason(std::string_view reason, const ContactReport& c) {
  if (c.kind == ContactKind::none) return std::string(reason);
  char buf[320];
  const bool joint = c.kind == ContactKind::joint;
  std::snprintf(buf, sizeof buf, ": %s %.1f %s +- %.1f %s > %.1f %s, F (%.1f, %.1f, %.1f) N, M (%.1f, %.1f, %.1f) Nm, J%d %.1f Nm +- %.1f Nm",
                joint ? "torque" : "|F|", joint ? std::abs(c.tau_ext_Nm) : c.force_N, joint ? "Nm" : "N",
                joint ? c.tau_band_Nm : c.force_band_N, joint ? "Nm" : "N", c.threshold, joint ? "Nm" : "N", c.F_N[0], c.F_N[1],
                c.F_N[2], c.M_Nm[0], c.M_Nm[1], c.M_Nm[2], c.joint + 1, c.tau_ext_Nm, c.tau_band_Nm);
  return std::string(reason) + buf;
}

json contact_json(const ContactReport& c) {
  return {{"kind", std::string(contact_kind_name(c.kind))},
          {"joint", c.joint >= 0 ? json(c.joint + 1) : json(nullptr)},
          {"tau_ext_Nm", c.tau_ext_Nm},
          {"tau_band_Nm", c.tau_band_Nm},
          {"threshold", c.threshold},
          {"F_N", c.F_N},
          {"M_Nm", c.M_Nm},
          {"F_band_N", c.F_band_N},
          {"force_N", c.force_N},
          {"force_band_N", c.force_band_N}};
}

// "<label>: 0x2310 Continuous over current, error register 0x03, node 3" and the like.
std::string drive_reason(std::string_view label, const DriveEvent& d) {
  char buf[160];
  const int n = static_cast<int>(d.text.size());
  switch (d.kind) {
    case DriveEventKind::emcy:
      std::snprintf(buf, sizeof buf, "0x%04X %.*s, error register 0x%02X", static_cast<unsigned>(d.code), n, d.text.data(),
                    static_cast<unsigned>(d.error_register));
      break;
    default: std::snprintf(buf, sizeof buf, "%.*s", n, d.text.data()); break;
  }
  return std::string(label) + ": " + buf + ", node " + std::to_string(d.node);
}

// A waypoint file name confined to the waypoint directory.
bool valid_file_name(const std::string& f) {
  if (f.empty() || f.size() > 64 || f[0] == '.') return false;
  return std::all_of(f.begin(), f.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
  });
}

// Supplementary groups of a live process: /proc/PID/status "Groups:". nullopt if unreadable.
std::optional<std::vector<gid_t>> proc_groups(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  if (!in) return std::nullopt;
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("Groups:", 0) != 0) continue;
    std::istringstream ls(line.substr(7));
    std::vector<gid_t> g;
    long v = 0;
    while (ls >> v) g.push_back(static_cast<gid_t>(v));
    return g;
  }
  return std::nullopt;
}

// The groups of a user by the group database (fallback when /proc is not readable).
// The process name of pid (/proc/PID/comm), "" if it is gone.
std::string proc_comm(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/comm");
  std::string name;
  std::getline(f, name);
  return name;
}

bool user_in_group(uid_t uid, gid_t primary, gid_t wanted) {
  std::vector<char> buf(16384);
  passwd pw{}, *res = nullptr;
  if (::getpwuid_r(uid, &pw, buf.data(), buf.size(), &res) != 0 || res == nullptr) return false;
  int ng = 64;
  std::vector<gid_t> groups(static_cast<size_t>(ng));
  if (::getgrouplist(pw.pw_name, primary, groups.data(), &ng) < 0) {
    groups.resize(static_cast<size_t>(ng));
    if (::getgrouplist(pw.pw_name, primary, groups.data(), &ng) < 0) return false;
  }
  groups.resize(static_cast<size_t>(ng));
  return std::find(groups.begin(), groups.end(), wanted) != groups.end();
}

}  // namespace

// What both server threads see (guarded by mu; held only to copy in or out).
struct PendantServer::Shared {
  // rt::PiMutex: the SCHED_OTHER status thread holding it while the SCHED_FIFO pendant thread
  // waits runs at the pendant's priority, so a status client never delays the pendant by more
  // than a copy under the lock.
  rt::PiMutex mu;
  std::deque<json> events;                         // the last kEventsKept cycle events
  std::vector<std::array<double, kJ>> waypoints;   // the waypoint list
  std::vector<std::string> status_event_lines;     // cycle_event lines for status.sock subscribers
  std::string drives_note;                         // see set_drives_note
  bool cycle_paused = false;
  std::vector<std::string> warnings;
  int status_wake_fd = -1;                         // the status thread's eventfd (new event lines)
  // The last clients that asked for the enabling device (enable, mode): status names the
  // holder by pid, uid and process name, not by the server's client number.
  struct Peer {
    std::uint64_t id = 0;
    long pid = 0;
    unsigned uid = 0;
    std::string name;
  };
  std::array<Peer, 4> enabling_peers;
  std::size_t next_peer = 0;
  std::atomic<std::uint64_t> pendant_clients{0}, status_clients{0};
  std::atomic<std::uint64_t> requests{0};  // request lines handled on both sockets (status "served")
  std::atomic<std::uint64_t> refused_connections{0}, idle_timeouts{0};  // both sockets
};

// --- the server --------------------------------------------------------------------------

class PendantServer::Impl {
 public:
  // pendant_role: serves pendant.sock and owns the cycle's rings; else status.sock, read-only.
  Impl(ControlCycle& cycle, const model::Model& model, RecorderControl* rec, PendantConfig cfg, bool pendant_role,
       PendantServer::Shared& shared)
      : cycle_(cycle), model_(model), recorder_(rec), cfg_(std::move(cfg)), n_(model.joints()), pendant_role_(pendant_role),
        shared_(shared) {
    for (int j = static_cast<int>(cfg_.joint_names.size()); j < n_; ++j) cfg_.joint_names.push_back("J" + std::to_string(j + 1));
    for (int j = static_cast<int>(cfg_.node_ids.size()); j < n_; ++j) cfg_.node_ids.push_back(j + 1);
  }
  ~Impl() { stop(); }

  bool start(std::string* error);
  void stop();
  Counters counters() const noexcept {
    Counters c;
    c.accepted = accepted_.load(std::memory_order_relaxed);
    c.dropped_clients = dropped_clients_.load(std::memory_order_relaxed);
    c.telemetry_lines_dropped = telemetry_dropped_.load(std::memory_order_relaxed);
    c.busy_replies = busy_.load(std::memory_order_relaxed);
    c.permission_refusals = denied_.load(std::memory_order_relaxed);
    c.clients = nclients_.load(std::memory_order_relaxed);
    c.requests = requests_.load(std::memory_order_relaxed);
    c.refused_connections = refused_connections_.load(std::memory_order_relaxed);
    c.idle_timeouts = idle_timeouts_.load(std::memory_order_relaxed);
    c.pendant_realtime = realtime_.load(std::memory_order_relaxed);
    return c;
  }

 private:
  struct Client {
    int fd = -1;
    std::uint64_t id = 0;  // never 0 (0 = nobody in Status::enabling_client)
    bool on_pendant = false, may_control = false;
    uid_t uid = 0;
    gid_t gid = 0;
    pid_t pid = 0;
    std::string in;    // received, not yet handled (complete lines and a partial one)
    bool discarding = false;
    bool eof = false;  // the client closed its side: handle what is buffered, then close
    std::string out;
    std::size_t pending = 0;
    double rate_hz = 0.0;
    std::int64_t next_telemetry_ns = 0;
    bool enabled_ever = false;
    bool dead = false;
    std::int64_t last_request_ns = 0;  // accept time, then the last request line
    std::uint64_t telemetry_dropped = 0;
  };
  struct Pending {
    std::uint64_t client = 0;  // 0: internal (release of a vanished client)
    json id;
    CommandKind kind = CommandKind::set_mode;
    std::int64_t deadline_ns = 0;
    bool answered = false;  // busy already sent; a late reply only frees resources
    double duration_s = 0.0;
  };
  struct Listener {
    int fd = -1;
    std::string path;
    ino_t ino = 0;
    dev_t dev = 0;
  };

  bool make_listener(const std::string& path, mode_t mode, bool set_group, Listener& l, std::string* error);
  void close_listeners();
  void run();
  void accept_on(const Listener& l, bool pendant);
  void drop_idle(std::int64_t now);
  void set_realtime();
  std::vector<std::array<double, kJ>> waypoints() const;
  void set_waypoints(std::vector<std::array<double, kJ>> w);
  // "" when the cycle runs; else why commands for it are refused now.
  std::string cycle_paused_note() const;
  void read_client(Client& c);
  void handle_buffered(Client& c);
  bool has_buffered_line(const Client& c) const {
    return !c.dead && c.pending < cfg_.max_pending_per_client && c.in.find('\n') != std::string::npos;
  }
  void flush(Client& c);
  void close_client(Client& c, const char* why);
  void handle_line(Client& c, std::string_view line);
  void dispatch(Client& c, const json& id, const json& req, const proto::CommandInfo& info);
  void send_line(Client& c, const std::string& s);
  void reply_ok(Client& c, const json& id, json result = json::object());
  void reply_error(Client& c, const json& id, proto::Error e, std::string_view message);
  void submit(Client* c, const json& id, Command cmd, double duration_s = 0.0);
  void drain_cycle();
  void on_reply(const CommandReply& r);
  void expire_pending(std::int64_t now);
  void push_telemetry(std::int64_t now);
  int poll_timeout_ms(std::int64_t now) const;
  Client* find_client(std::uint64_t id);
  void note_enabling_peer(const Client& c);
  bool load_status(Status& st) const { return cycle_.status().load(st); }
  json status_json(const Status& st) const;  // without age_ms (see status_line)
  // `{"age_ms":..,<head>,...status...}`: the status body is built once per poll round and
  // cycle snapshot and shared by every status reply and telemetry line of that round (a
  // flood of status requests costs a string copy each, not a JSON build).
  std::string status_line(const Status& st, std::int64_t now, const std::string& head);
  json event_json(const Event& e) const;
  json waypoints_json() const;
  void reply_starting(Client& c, const json& id);     // status before the cycle's first one
  void events_since(std::size_t n, json& out) const;  // the last n events of the history
  void cmd_set(Client& c, const json& id, const json& req);
  void cmd_record(Client& c, const json& id, const json& req);
  void cmd_waypoint(Client& c, const json& id, const json& req);
  void cmd_play(Client& c, const json& id, const json& req);
  void cmd_identify(Client& c, const json& id, const json& req);
  bool may_control(uid_t uid, gid_t gid, pid_t pid) const;
  // At most kLogBurst lines per second (refusals, events, dropped clients) reach the journal;
  // the rest are counted and the count is logged (a flood must not flood the journal too).
  bool log_allowed() {
    static constexpr int kLogBurst = 20;
    const std::int64_t now = mono_ns();
    if (now - log_window_ns_ >= 1'000'000'000) {
      if (log_suppressed_ > 0) std::fprintf(stderr, "%sforcefreed: pendant: %d journal lines suppressed (over %d a second)\n", journal_prefix(5), log_suppressed_, kLogBurst);
      log_window_ns_ = now;
      log_count_ = 0;
      log_suppressed_ = 0;
    }
    if (log_count_ < kLogBurst) {
      ++log_count_;
      return true;
    }
    ++log_suppressed_;
    return false;
  }
  std::int64_t log_window_ns_ = 0;
  int log_count_ = 0, log_suppressed_ = 0;

  ControlCycle& cycle_;
  const model::Model& model_;
  RecorderControl* recorder_;
  PendantConfig cfg_;
  int n_;

  bool pendant_role_;
  PendantServer::Shared& shared_;
  Listener listener_;
  int wake_fd_ = -1;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  bool running_ = false;

  std::vector<std::unique_ptr<Client>> clients_;
  std::uint64_t next_client_id_ = 1;
  std::uint64_t recorder_failures_ = 0;  // RecorderControl::failures() already reported
  std::uint32_t seq_ = 0;
  std::uint64_t round_ = 0;  // poll rounds of run()
  std::string status_body_;
  std::uint64_t body_round_ = 0, body_cycle_ = 0;
  std::map<std::uint32_t, Pending> pending_;
  std::deque<Command> deferred_;  // internal commands the full ring did not take yet

  std::atomic<std::uint64_t> accepted_{0}, dropped_clients_{0}, telemetry_dropped_{0}, busy_{0}, denied_{0}, nclients_{0}, requests_{0};
  std::atomic<std::uint64_t> refused_connections_{0}, idle_timeouts_{0};
  std::atomic<bool> realtime_{false};
};

bool PendantServer::Impl::make_listener(const std::string& path, mode_t mode, bool set_group, Listener& l, std::string* error) {
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  if (path.empty() || tmp.size() >= sizeof addr.sun_path) {
    *error = "socket path '" + path + "' is empty or too long";
    return false;
  }
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0) {
    if (!S_ISSOCK(st.st_mode)) {
      *error = path + " exists and is not a socket; not removing it";
      return false;
    }
    // A live daemon answers connect(); a stale socket refuses it.
    const int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (probe < 0) {
      *error = sys_error("socket");
      return false;
    }
    std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
    const int rc = ::connect(probe, reinterpret_cast<const sockaddr*>(&addr), sizeof addr);
    const int err = errno;
    ::close(probe);
    if (rc == 0 || err == EAGAIN || err == EINPROGRESS) {
      *error = "another daemon is listening on " + path;
      return false;
    }
    if (err != ECONNREFUSED) {
      errno = err;
      *error = sys_error("probing " + path);
      return false;
    }
    if (::unlink(path.c_str()) != 0) {
      *error = sys_error("removing stale socket " + path);
      return false;
    }
  } else if (errno != ENOENT) {
    *error = sys_error("lstat " + path);
    return false;
  }
  if (::unlink(tmp.c_str()) != 0 && errno != ENOENT) {
    *error = sys_error("unlink " + tmp);
    return false;
  }
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) {
    *error = sys_error("socket");
    return false;
  }
  // Bind under a temporary name, set mode and group, then rename: the final path never
  // exists with the wrong permissions.
  std::memset(addr.sun_path, 0, sizeof addr.sun_path);
  std::memcpy(addr.sun_path, tmp.c_str(), tmp.size() + 1);
  auto fail = [&](const std::string& what) {
    *error = sys_error(what);
    ::close(fd);
    ::unlink(tmp.c_str());
    return false;
  };
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) return fail("bind " + tmp);
  if (::chmod(tmp.c_str(), mode) != 0) return fail("chmod " + tmp);
  if (set_group && ::chown(tmp.c_str(), static_cast<uid_t>(-1), cfg_.control_gid) != 0)
    return fail("chown " + tmp + " to gid " + std::to_string(cfg_.control_gid));
  if (::listen(fd, 64) != 0) return fail("listen " + tmp);
  if (::rename(tmp.c_str(), path.c_str()) != 0) return fail("rename " + tmp + " to " + path);
  if (::stat(path.c_str(), &st) != 0) return fail("stat " + path);
  l.fd = fd;
  l.path = path;
  l.ino = st.st_ino;
  l.dev = st.st_dev;
  return true;
}

void PendantServer::Impl::close_listeners() {
  for (Listener* l : {&listener_}) {
    if (l->fd < 0) continue;
    ::close(l->fd);
    l->fd = -1;
    // Remove the file only if it is still ours (not a successor daemon's).
    struct stat st {};
    if (::stat(l->path.c_str(), &st) == 0 && st.st_ino == l->ino && st.st_dev == l->dev && ::unlink(l->path.c_str()) != 0)
      std::fprintf(stderr, "%sforcefreed: pendant: %s\n", journal_prefix(4), sys_error("unlink " + l->path).c_str());
  }
}

bool PendantServer::Impl::start(std::string* error) {
  std::string dummy;
  if (!error) error = &dummy;
  if (running_) {
    *error = "already started";
    return false;
  }
  if (pendant_role_ ? !make_listener(cfg_.pendant_socket, 0660, cfg_.control_gid != static_cast<gid_t>(-1), listener_, error)
                    : !make_listener(cfg_.status_socket, 0666, false, listener_, error))
    return false;
  wake_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (wake_fd_ < 0) {
    *error = sys_error("eventfd");
    close_listeners();
    return false;
  }
  if (!pendant_role_) {
    std::lock_guard lock(shared_.mu);
    shared_.status_wake_fd = wake_fd_;
  }
  stop_.store(false, std::memory_order_relaxed);
  try {
    thread_ = std::thread([this] {
      if (pendant_role_) set_realtime();
      run();
    });
  } catch (const std::exception& e) {
    *error = std::string("server thread: ") + e.what();
    ::close(wake_fd_);
    wake_fd_ = -1;
    close_listeners();
    return false;
  }
  running_ = true;
  return true;
}

void PendantServer::Impl::stop() {
  if (!running_) return;
  stop_.store(true, std::memory_order_release);
  const std::uint64_t one = 1;
  if (::write(wake_fd_, &one, sizeof one) != static_cast<ssize_t>(sizeof one))
    std::fprintf(stderr, "%sforcefreed: pendant: %s\n", journal_prefix(3), sys_error("eventfd write").c_str());
  thread_.join();
  running_ = false;
  if (!pendant_role_) {
    std::lock_guard lock(shared_.mu);
    shared_.status_wake_fd = -1;
  }
  ::close(wake_fd_);
  wake_fd_ = -1;
  close_listeners();
}

bool PendantServer::Impl::may_control(uid_t uid, gid_t gid, pid_t pid) const {
  if (uid == 0 || uid == ::geteuid()) return true;
  const gid_t want = cfg_.control_gid;
  if (want == static_cast<gid_t>(-1)) return false;
  if (gid == want) return true;
  if (auto g = proc_groups(pid)) return std::find(g->begin(), g->end(), want) != g->end();
  return user_in_group(uid, gid, want);
}

void PendantServer::Impl::note_enabling_peer(const Client& c) {
  {
    std::lock_guard lock(shared_.mu);
    for (const auto& p : shared_.enabling_peers)
      if (p.id == c.id) return;  // known: keepalives at 50 Hz cost one lookup
  }
  std::string name = proc_comm(c.pid);  // outside the lock
  std::lock_guard lock(shared_.mu);
  shared_.enabling_peers[shared_.next_peer++ % shared_.enabling_peers.size()] = {c.id, static_cast<long>(c.pid), c.uid, std::move(name)};
}

PendantServer::Impl::Client* PendantServer::Impl::find_client(std::uint64_t id) {
  for (auto& c : clients_)
    if (c->id == id && !c->dead) return c.get();
  return nullptr;
}

void PendantServer::Impl::accept_on(const Listener& l, bool pendant) {
  for (int k = 0; k < 16; ++k) {  // bounded per round
    const int fd = ::accept4(l.fd, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) {
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR && errno != ECONNABORTED)
        std::fprintf(stderr, "%sforcefreed: pendant: %s\n", journal_prefix(4), sys_error("accept on " + l.path).c_str());
      return;
    }
    ucred cr{};
    socklen_t len = sizeof cr;
    if (::getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &cr, &len) != 0) {
      std::fprintf(stderr, "%sforcefreed: pendant: %s\n", journal_prefix(4), sys_error("SO_PEERCRED").c_str());
      ::close(fd);
      continue;
    }
    // Each socket has its own limit; on the pendant socket the last reserved_control_slots
    // are kept for clients that may control (an operator gets in to press estop).
    const bool control = may_control(cr.uid, cr.gid, cr.pid);
    const std::size_t live = static_cast<std::size_t>(std::count_if(clients_.begin(), clients_.end(), [](const auto& x) { return !x->dead; }));
    const std::size_t limit = pendant ? cfg_.max_pendant_clients : cfg_.max_status_clients;
    const std::size_t reserved = pendant ? std::min(cfg_.reserved_control_slots, limit) : 0;
    if (live >= limit || (!control && live >= limit - reserved)) {
      refused_connections_.fetch_add(1, std::memory_order_relaxed);
      shared_.refused_connections.fetch_add(1, std::memory_order_relaxed);
      const std::string msg = "too many clients on " + l.path + " (" + std::to_string(live) + " connected, limit " +
                              std::to_string(control ? limit : limit - reserved) + "; read-only clients are dropped after " +
                              std::to_string(cfg_.idle_timeout.count()) + " ms idle)";
      const std::string full = dump(json{{"id", nullptr}, {"ok", false}, {"error", {{"code", "busy"}, {"message", msg}}}}) + "\n";
      if (::send(fd, full.data(), full.size(), MSG_NOSIGNAL | MSG_DONTWAIT) < 0) {
      }  // best effort: the client is refused either way
      ::close(fd);
      if (log_allowed())
        std::fprintf(stderr, "%sforcefreed: pendant: refused a connection from uid %u pid %d: %s\n", journal_prefix(4), cr.uid, static_cast<int>(cr.pid),
                     msg.c_str());
      continue;
    }
    auto c = std::make_unique<Client>();
    c->last_request_ns = mono_ns();
    c->fd = fd;
    c->id = next_client_id_++;
    c->on_pendant = pendant;
    c->uid = cr.uid;
    c->gid = cr.gid;
    c->pid = cr.pid;
    c->may_control = control;
    clients_.push_back(std::move(c));
    accepted_.fetch_add(1, std::memory_order_relaxed);
  }
}

// A client that cannot control, with no request for idle_timeout and no subscription, gives
// its slot back (a read-only client must not hold one for ever; see pendant_server.hpp).
void PendantServer::Impl::drop_idle(std::int64_t now) {
  const std::int64_t limit_ns = std::chrono::nanoseconds(cfg_.idle_timeout).count();
  for (auto& c : clients_) {
    if (c->dead || (pendant_role_ && c->may_control) || c->rate_hz > 0.0 || c->pending > 0 || c->enabled_ever) continue;
    if (now - c->last_request_ns < limit_ns) continue;
    idle_timeouts_.fetch_add(1, std::memory_order_relaxed);
    shared_.idle_timeouts.fetch_add(1, std::memory_order_relaxed);
    close_client(*c, "idle (no request, no subscription)");
  }
}

// SCHED_FIFO for the pendant thread (best effort: without RLIMIT_RTPRIO it stays SCHED_OTHER
// and says so once).
void PendantServer::Impl::set_realtime() {
  if (cfg_.pendant_rt_priority <= 0) return;
  sched_param sp{};
  sp.sched_priority = cfg_.pendant_rt_priority;
  const int rc = ::pthread_setschedparam(::pthread_self(), SCHED_FIFO, &sp);
  if (rc == 0) {
    realtime_.store(true, std::memory_order_relaxed);
  } else {
    std::fprintf(stderr, "%sforcefreed: pendant: WARNING: SCHED_FIFO %d for the pendant thread: %s; keepalives may be late under load\n", journal_prefix(4),
                 cfg_.pendant_rt_priority, std::strerror(rc));
  }
}

std::vector<std::array<double, kJ>> PendantServer::Impl::waypoints() const {
  std::lock_guard lock(shared_.mu);
  return shared_.waypoints;
}
void PendantServer::Impl::set_waypoints(std::vector<std::array<double, kJ>> w) {
  std::lock_guard lock(shared_.mu);
  shared_.waypoints = std::move(w);
}
std::string PendantServer::Impl::cycle_paused_note() const {
  std::lock_guard lock(shared_.mu);
  return shared_.cycle_paused ? (shared_.drives_note.empty() ? std::string("the control cycle is not running") : shared_.drives_note)
                              : std::string();
}

void PendantServer::Impl::close_client(Client& c, const char* why) {
  if (c.dead) return;
  c.dead = true;
  if (why) {
    if (log_allowed())
      std::fprintf(stderr, "%sforcefreed: pendant: dropping client %llu (uid %u pid %d): %s\n", journal_prefix(5),
                 static_cast<unsigned long long>(c.id), c.uid, static_cast<int>(c.pid), why);
    dropped_clients_.fetch_add(1, std::memory_order_relaxed);
  }
  if (::close(c.fd) != 0) std::fprintf(stderr, "%sforcefreed: pendant: %s\n", journal_prefix(4), sys_error("close").c_str());
  c.fd = -1;
  if (c.enabled_ever) {  // a vanished pendant releases the enabling device at once
    Command r;
    r.kind = CommandKind::release;
    r.client = c.id;
    deferred_.push_back(r);
  }
}

void PendantServer::Impl::send_line(Client& c, const std::string& s) {
  if (c.dead) return;
  if (c.out.size() + s.size() + 1 > cfg_.max_output_bytes) {
    close_client(c, "output buffer full (the client does not read)");
    return;
  }
  c.out += s;
  c.out += '\n';
  flush(c);
}

void PendantServer::Impl::flush(Client& c) {
  while (!c.dead && !c.out.empty()) {
    const ssize_t w = ::send(c.fd, c.out.data(), c.out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (w < 0) {
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) return;
      close_client(c, errno == EPIPE || errno == ECONNRESET ? nullptr : "send failed");
      return;
    }
    c.out.erase(0, static_cast<size_t>(w));
  }
}

void PendantServer::Impl::reply_ok(Client& c, const json& id, json result) {
  json r = json::object();
  r["id"] = id;
  r["ok"] = true;
  for (auto it = result.begin(); it != result.end(); ++it) r[it.key()] = it.value();
  send_line(c, dump(r));
}

void PendantServer::Impl::reply_error(Client& c, const json& id, proto::Error e, std::string_view message) {
  if (e == proto::Error::busy) busy_.fetch_add(1, std::memory_order_relaxed);
  json r = {{"id", id}, {"ok", false}, {"error", {{"code", proto::error_name(e)}, {"message", message}}}};
  send_line(c, dump(r));
}

// Fairness under a flood (many clients, each at its maximum rate): per round a client gets
// one recv of at most kReadChunk bytes and at most kLinesPerRound requests handled; the rest
// waits in its buffer and socket (back-pressure on the sender). A round therefore costs at
// most clients x kLinesPerRound requests, and the enabling keepalive is answered every round.
void PendantServer::Impl::read_client(Client& c) {
  if (!c.eof && c.in.size() < kReadChunk) {
    char buf[kReadChunk];
    ssize_t r = 0;
    do r = ::recv(c.fd, buf, sizeof buf, MSG_DONTWAIT);
    while (r < 0 && errno == EINTR);
    if (r < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
      close_client(c, errno == ECONNRESET ? nullptr : "recv failed");
      return;
    }
    if (r == 0) c.eof = true;
    if (r > 0) c.in.append(buf, static_cast<size_t>(r));
  }
  handle_buffered(c);
}

void PendantServer::Impl::handle_buffered(Client& c) {
  std::size_t pos = 0;
  for (int handled = 0; !c.dead && handled < kLinesPerRound && c.pending < cfg_.max_pending_per_client;) {
    const std::size_t nl = c.in.find('\n', pos);
    if (nl == std::string::npos) break;
    std::string_view line(c.in.data() + pos, nl - pos);
    pos = nl + 1;
    if (c.discarding) {  // the tail of a line already answered with line_too_long
      c.discarding = false;
      continue;
    }
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.size() > proto::kMaxLineBytes) {
      reply_error(c, nullptr, proto::Error::line_too_long, proto::error_info(proto::Error::line_too_long).text);
      ++handled;
    } else if (!line.empty()) {
      handle_line(c, line);
      ++handled;
    }
  }
  if (c.dead) return;
  c.in.erase(0, pos);
  // An unfinished line already over the limit: answer once, then drop bytes up to its end.
  if (c.in.find('\n') == std::string::npos && (c.discarding || c.in.size() > proto::kMaxLineBytes + 1)) {
    if (!c.discarding)
      reply_error(c, nullptr, proto::Error::line_too_long, proto::error_info(proto::Error::line_too_long).text);
    c.discarding = true;
    c.in.clear();
  }
  if (c.eof && !has_buffered_line(c)) close_client(c, nullptr);
}

void PendantServer::Impl::handle_line(Client& c, std::string_view line) {
  requests_.fetch_add(1, std::memory_order_relaxed);
  shared_.requests.fetch_add(1, std::memory_order_relaxed);
  c.last_request_ns = mono_ns();
  const proto::RequestHead h = proto::parse_request(line, c.on_pendant, c.may_control);
  if (h.error == proto::Error::permission_denied) {
    denied_.fetch_add(1, std::memory_order_relaxed);
    if (log_allowed())
      std::fprintf(stderr, "%sforcefreed: pendant: refused '%s' from uid %u gid %u pid %d on the %s socket: %s\n",
                   journal_prefix(4), std::string(h.info->name).c_str(), c.uid, c.gid, static_cast<int>(c.pid),
                   c.on_pendant ? "pendant" : "status", h.message.c_str());
  }
  if (h.error) {
    reply_error(c, h.id, *h.error, h.message);
    return;
  }
  const json& id = h.id;
  const json& req = h.req;
  const proto::CommandInfo* info = h.info;
  try {
    dispatch(c, id, req, *info);
  } catch (const ArgError& e) {
    reply_error(c, id, proto::Error::bad_argument, e.message);
  } catch (const Refusal& e) {
    reply_error(c, id, proto::Error::refused, e.message);
  } catch (const std::exception& e) {
    reply_error(c, id, proto::Error::internal, e.what());
  }
}

void PendantServer::Impl::submit(Client* c, const json& id, Command cmd, double duration_s) {
  if (c && c->pending >= cfg_.max_pending_per_client) {
    delete cmd.trajectory;
    reply_error(*c, id, proto::Error::busy, "too many requests in flight on this connection");
    return;
  }
  if (const std::string paused = cycle_paused_note(); !paused.empty()) {  // no cycle to answer
    delete cmd.trajectory;
    if (c) reply_error(*c, id, proto::Error::refused, "the control cycle is not running: " + paused);
    return;
  }
  cmd.seq = ++seq_;
  cmd.client = c ? c->id : cmd.client;
  const std::int64_t now = mono_ns();
  cmd.expires_ns = now + std::chrono::nanoseconds(cfg_.reply_timeout).count();
  if (!cycle_.commands().push(cmd)) {
    delete cmd.trajectory;  // never reached the cycle
    if (c) reply_error(*c, id, proto::Error::busy, "the control cycle's command ring is full");
    return;
  }
  Pending p;
  p.client = c ? c->id : 0;
  p.id = id;
  p.kind = cmd.kind;
  // busy only once the cycle can no longer act on it: expiry plus a reply's way back.
  p.deadline_ns = cmd.expires_ns + kReplyGrace_ns;
  p.answered = c == nullptr;
  p.duration_s = duration_s;
  pending_[cmd.seq] = std::move(p);
  if (c) ++c->pending;
}

void PendantServer::Impl::dispatch(Client& c, const json& id, const json& req, const proto::CommandInfo& info) {
  const std::string_view name = info.name;
  Command cmd;
  if (name == "status") {
    allow_keys(req, {});
    Status st;
    if (!load_status(st)) {
      reply_starting(c, id);
      return;
    }
    send_line(c, status_line(st, mono_ns(), "\"id\":" + dump(id) + ",\"ok\":true"));
  } else if (name == "version") {
    allow_keys(req, {});
    reply_ok(c, id, {{"version", FF_VERSION}, {"protocol", proto::kVersion}, {"robot", model_.name()}, {"joints", n_}});
  } else if (name == "events") {
    allow_keys(req, {"n"});
    const double n = number_or(req, "n", 50);
    if (!(n >= 1 && n <= static_cast<double>(proto::kEventsKept))) throw ArgError{"n must be in 1..256"};
    json a = json::array();
    events_since(static_cast<std::size_t>(n), a);
    reply_ok(c, id, {{"events", a}});
  } else if (name == "subscribe") {
    allow_keys(req, {"rate_hz"});
    const double r = number_or(req, "rate_hz", proto::kDefaultSubscribeRate_Hz);
    if (!(r > 0.0 && r <= proto::kMaxSubscribeRate_Hz)) throw ArgError{"rate_hz must be in (0, 100]"};
    c.rate_hz = r;
    c.next_telemetry_ns = mono_ns();
    reply_ok(c, id, {{"rate_hz", r}});
  } else if (name == "unsubscribe") {
    allow_keys(req, {});
    c.rate_hz = 0.0;
    reply_ok(c, id, {{"telemetry_dropped", c.telemetry_dropped}});
  } else if (name == "estop") {
    allow_keys(req, {});
    // Its own wait-free path, never a ring slot or an in-flight count: never `busy`; the next
    // cycle faults (kFaultEstop) until reset.
    cycle_.request_estop();
    reply_ok(c, id, {});
  } else if (name == "mode") {
    allow_keys(req, {"mode"});
    const std::string m = string_arg(req, "mode");
    if (m != "disabled" && m != "hold" && m != "teach")
      throw ArgError{"mode must be disabled, hold or teach (play and identify bring their own trajectory)"};
    cmd.kind = CommandKind::set_mode;
    parse_mode(m, cmd.mode);
    submit(&c, id, cmd);
  } else if (name == "set") {
    cmd_set(c, id, req);
  } else if (name == "reset") {
    allow_keys(req, {});
    cmd.kind = CommandKind::reset;
    submit(&c, id, cmd);
  } else if (name == "enable") {
    allow_keys(req, {});
    note_enabling_peer(c);
    cmd.kind = CommandKind::keepalive;
    submit(&c, id, cmd);
  } else if (name == "release") {
    allow_keys(req, {});
    cmd.kind = CommandKind::release;
    submit(&c, id, cmd);
  } else if (name == "record") {
    cmd_record(c, id, req);
  } else if (name == "waypoint") {
    cmd_waypoint(c, id, req);
  } else if (name == "play") {
    cmd_play(c, id, req);
  } else if (name == "identify") {
    cmd_identify(c, id, req);
  } else if (name == "reload") {
    // Synchronous on this thread like record: load + build (ms) and the cycle's answer (a cycle).
    allow_keys(req, {});
    if (!cfg_.reload) throw Refusal{"this daemon cannot reload its configuration"};
    std::string message;
    const bool ok = cfg_.reload->reload(&message);
    if (log_allowed()) std::fprintf(stderr, "forcefreed: reload (uid %u): %s\n", c.uid, message.c_str());
    if (!ok) throw Refusal{message};
    reply_ok(c, id, {{"message", message}});
  } else {
    reply_error(c, id, proto::Error::internal, "command in the table but not implemented");
  }
}

void PendantServer::Impl::cmd_set(Client& c, const json& id, const json& req) {
  allow_keys(req, {"k", "speed_scale", "static_friction", "lock"});
  if (req.size() != 3) throw ArgError{"set takes exactly one of k, speed_scale, static_friction, lock"};
  Command cmd;
  if (req.contains("k")) {
    cmd.kind = CommandKind::set_k;
    cmd.value = number(req["k"], "k");
  } else if (req.contains("speed_scale")) {
    cmd.kind = CommandKind::set_speed_scale;
    cmd.value = number(req["speed_scale"], "speed_scale");
  } else if (req.contains("static_friction")) {
    const json& a = req["static_friction"];
    if (!a.is_object() || !a.contains("joint") || !a.contains("method") || a.size() != 2)
      throw ArgError{R"(static_friction must be {"joint": J|"all", "method": "sign|sigmoid|dither"})"};
    cmd.kind = CommandKind::set_static_friction;
    cmd.joint = a["joint"] == "all" ? -1 : joint_arg(a["joint"], n_, "static_friction.joint");
    const auto& names = proto::kStaticFrictionNames;
    const auto it = a["method"].is_string() ? std::find(names.begin(), names.end(), a["method"].get<std::string>()) : names.end();
    if (it == names.end()) throw ArgError{"static_friction.method must be sign, sigmoid or dither"};
    cmd.ivalue = static_cast<std::int32_t>(it - names.begin());
  } else {
    const json& a = req["lock"];
    if (!a.is_object() || !a.contains("joint") || !a.contains("locked") || !a["locked"].is_boolean() || a.size() != 2)
      throw ArgError{R"(lock must be {"joint": J, "locked": true|false})"};
    cmd.kind = CommandKind::lock_joint;
    cmd.joint = joint_arg(a["joint"], n_, "lock.joint");
    cmd.ivalue = a["locked"].get<bool>() ? 1 : 0;
  }
  submit(&c, id, cmd);
}

void PendantServer::Impl::cmd_record(Client& c, const json& id, const json& req) {
  allow_keys(req, {"action"});
  const std::string action = string_arg(req, "action");
  if (action != "start" && action != "stop") throw ArgError{"action must be start or stop"};
  if (!recorder_) throw Refusal{"this daemon has no recorder"};
  std::string s;
  const bool ok = action == "start" ? recorder_->start(&s) : recorder_->stop(&s);
  if (!ok) throw Refusal{s.empty() ? "the recorder refused" : s};
  const RecorderStats st = recorder_->stats();
  reply_ok(c, id, {{"path", s}, {"recording", st.recording}, {"rows", st.rows}, {"dropped", st.dropped}});
}

void PendantServer::Impl::events_since(std::size_t n, json& a) const {
  std::lock_guard lock(shared_.mu);
  const std::size_t k = std::min(shared_.events.size(), n);
  for (std::size_t i = shared_.events.size() - k; i < shared_.events.size(); ++i) a.push_back(shared_.events[i]);
}

// `status` before the cycle published its first snapshot (forcefreed waiting for drives).
void PendantServer::Impl::reply_starting(Client& c, const json& id) {
  std::string note;
  std::vector<std::string> warnings;
  {
    std::lock_guard lock(shared_.mu);
    note = shared_.drives_note;
    warnings = shared_.warnings;
  }
  reply_ok(c, id, {{"mode", "starting"},
                   {"drives_note", note.empty() ? json(nullptr) : json(note)},
                   {"warnings", warnings},
                   {"served", shared_.requests.load(std::memory_order_relaxed)}});
}

json PendantServer::Impl::waypoints_json() const {
  json a = json::array();
  const std::vector<std::array<double, kJ>> waypoints_ = waypoints();
  for (std::size_t i = 0; i < waypoints_.size(); ++i) {
    json q = json::array(), d = json::array();
    for (int j = 0; j < n_; ++j) {
      q.push_back(waypoints_[i][j]);
      d.push_back(waypoints_[i][j] * kRadToDeg);
    }
    a.push_back({{"index", i + 1}, {"q_rad", q}, {"q_deg", d}});
  }
  return a;
}

void PendantServer::Impl::cmd_waypoint(Client& c, const json& id, const json& req) {
  allow_keys(req, {"action", "file"});
  const std::string action = string_arg(req, "action");
  if (action == "add") {
    Command cmd;
    cmd.kind = CommandKind::capture_pose;
    submit(&c, id, cmd);
  } else if (action == "list") {
    reply_ok(c, id, {{"waypoints", waypoints_json()}});
  } else if (action == "clear") {
    set_waypoints({});
    reply_ok(c, id, {{"count", 0}});
  } else if (action == "save" || action == "load") {
    std::string file = string_arg(req, "file");
    if (!valid_file_name(file)) throw ArgError{"file must be a plain name of [A-Za-z0-9._-], not starting with '.'"};
    if (file.find('.') == std::string::npos) file += ".json";
    if (cfg_.waypoint_dir.empty()) throw Refusal{"this daemon has no waypoint directory"};
    const std::string path = cfg_.waypoint_dir + "/" + file;
    if (action == "save") {
      json doc = {{"format", "forcefree waypoints v1"}, {"unit", "rad"}, {"joints", n_}, {"robot", model_.name()}};
      json pts = json::array();
      const std::vector<std::array<double, kJ>> waypoints_ = waypoints();
      for (const auto& w : waypoints_) pts.push_back(std::vector<double>(w.begin(), w.begin() + n_));
      doc["waypoints"] = pts;
      const std::string tmp = path + ".tmp";
      {
        std::ofstream out(tmp, std::ios::trunc);
        out << doc.dump(1) << "\n";
        out.close();
        if (!out) throw Refusal{"cannot write " + tmp};
      }
      if (::rename(tmp.c_str(), path.c_str()) != 0) throw Refusal{sys_error("rename to " + path)};
      reply_ok(c, id, {{"file", file}, {"path", path}, {"count", waypoints_.size()}});
    } else {
      std::ifstream in(path);
      if (!in) throw Refusal{"cannot open " + path};
      std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      if (text.size() > 1024 * 1024) throw Refusal{path + " is larger than 1 MiB"};
      const json doc = json::parse(text, nullptr, false);
      if (doc.is_discarded() || !doc.is_object() || !doc.contains("waypoints") || !doc["waypoints"].is_array())
        throw Refusal{path + " is not a waypoint file (expected {\"waypoints\": [[q_rad..]..]})"};
      std::vector<std::array<double, kJ>> pts;
      for (const json& p : doc["waypoints"]) {
        if (!p.is_array() || static_cast<int>(p.size()) != n_) throw Refusal{path + ": every waypoint needs " + std::to_string(n_) + " joint positions"};
        std::array<double, kJ> q{};
        for (int j = 0; j < n_; ++j) {
          if (!p[static_cast<size_t>(j)].is_number()) throw Refusal{path + ": joint positions must be numbers"};
          q[j] = p[static_cast<size_t>(j)].get<double>();
          const model::JointModel& jm = model_.joint(j);
          if (!(q[j] >= jm.pos_min_rad && q[j] <= jm.pos_max_rad))
            throw Refusal{path + ": waypoint " + std::to_string(pts.size() + 1) + " puts joint " + std::to_string(j + 1) + " outside its limits"};
        }
        pts.push_back(q);
      }
      const std::size_t count = pts.size();
      set_waypoints(std::move(pts));
      reply_ok(c, id, {{"file", file}, {"count", count}});
    }
  } else {
    throw ArgError{"action must be add, list, clear, save or load"};
  }
}

void PendantServer::Impl::cmd_play(Client& c, const json& id, const json& req) {
  allow_keys(req, {"speed_scale"});
  const double scale = number_or(req, "speed_scale", 1.0);
  if (!(scale > 0.0 && scale <= 1.0)) throw ArgError{"speed_scale must be in (0, 1]"};
  const std::vector<std::array<double, kJ>> waypoints_ = waypoints();
  if (waypoints_.empty()) throw Refusal{"no waypoints (waypoint add, or waypoint load FILE)"};
  Status st;
  if (!load_status(st)) throw Refusal{"the control cycle has not published a pose yet"};
  std::vector<model::VecJ> pts;
  model::VecJ q(n_);
  for (int j = 0; j < n_; ++j) q[j] = st.last.q[j];
  pts.push_back(q);
  for (const auto& w : waypoints_) {
    for (int j = 0; j < n_; ++j) {
      const model::JointModel& jm = model_.joint(j);
      if (!(w[j] >= jm.pos_min_rad && w[j] <= jm.pos_max_rad)) throw Refusal{"a waypoint lies outside joint " + std::to_string(j + 1) + "'s limits"};
      q[j] = w[j];
    }
    pts.push_back(q);
  }
  std::vector<model::MotionLimits> lim(static_cast<size_t>(n_));
  for (int j = 0; j < n_; ++j) {
    lim[static_cast<size_t>(j)].speed_rad_s = std::min(model_.joint(j).speed_max_rad_s, cfg_.playback_speed_limit_rad_s);
    lim[static_cast<size_t>(j)].accel_rad_s2 = cfg_.playback_accel_rad_s2;
    lim[static_cast<size_t>(j)].jerk_rad_s3 = cfg_.playback_jerk_rad_s3;
  }
  auto t = std::make_unique<PathTrajectory>(std::move(pts), lim, scale, n_);
  Command cmd;
  cmd.kind = CommandKind::play;
  const double T = t->duration_s();
  cmd.trajectory = t.release();  // the cycle owns it now; it comes back in CommandReply::retired
  submit(&c, id, cmd, T);
}

void PendantServer::Impl::cmd_identify(Client& c, const json& id, const json& req) {
  const std::string exp = string_arg(req, "experiment");
  if (exp == "steps") allow_keys(req, {"experiment", "joints", "range_rad", "speeds_rad_s", "accel_rad_s2"});
  else if (exp == "sine") allow_keys(req, {"experiment", "joints", "amplitude_rad", "growth_rad_s", "omega_rad_s", "duration_s"});
  else if (exp == "chirp") allow_keys(req, {"experiment", "joints", "amplitude_rad", "omega0_rad_s", "sweep_rad_s2", "duration_s"});
  else throw ArgError{"experiment must be steps, sine or chirp"};
  if (!req.contains("joints") || !req["joints"].is_array() || req["joints"].empty()) throw ArgError{"joints must be a non-empty array of joint numbers"};
  std::vector<bool> chosen(static_cast<size_t>(n_), false);
  for (const json& j : req["joints"]) {
    const int k = joint_arg(j, n_, "joints[]");
    if (chosen[static_cast<size_t>(k)]) throw ArgError{"joint " + std::to_string(k + 1) + " given twice"};
    chosen[static_cast<size_t>(k)] = true;
  }
  Status st;
  if (!load_status(st)) throw Refusal{"the control cycle has not published a pose yet"};
  double duration = number_or(req, "duration_s", 20.0);
  if (exp != "steps" && !(duration > 0.0 && duration <= 600.0)) throw ArgError{"duration_s must be in (0, 600]"};
  // Oscillations end where the oscillating velocity is zero (phase (k + 1/2) pi), so the
  // hold that follows takes over at (nearly) rest: duration_s is rounded up to that point.
  constexpr double kPi = 3.14159265358979323846;
  auto end_at_rest = [&](double w0, double B) {
    const double phase = (w0 + B * duration) * duration;
    const double target = (std::ceil(phase / kPi - 0.5 - 1e-9) + 0.5) * kPi;
    return B > 0.0 ? (-w0 + std::sqrt(w0 * w0 + 4.0 * B * target)) / (2.0 * B) : target / w0;
  };

  std::vector<ExperimentTrajectory::Joint> joints;
  double T = exp == "steps" ? 0.0 : duration;
  for (int j = 0; j < n_; ++j) {
    const double q0 = st.last.q[j];
    if (!chosen[static_cast<size_t>(j)]) {
      joints.emplace_back(ExperimentTrajectory::Hold{q0});
      continue;
    }
    const model::JointModel& jm = model_.joint(j);
    const double up = jm.pos_max_rad - cfg_.identify_margin_rad - q0, down = q0 - (jm.pos_min_rad + cfg_.identify_margin_rad);
    const double vmax = cfg_.identify_speed_ratio * jm.speed_max_rad_s;
    const std::string J = "joint " + std::to_string(j + 1);
    if (exp == "steps") {
      const double room = std::max(up, down);
      const double range = std::min(number_or(req, "range_rad", 0.5), room);
      if (!(range >= 0.05)) throw Refusal{J + " has less than 0.05 rad between its pose and the limit margin"};
      std::vector<double> speeds{0.1, 0.2, 0.4};
      if (req.contains("speeds_rad_s")) {
        if (!req["speeds_rad_s"].is_array() || req["speeds_rad_s"].empty() || req["speeds_rad_s"].size() > 32)
          throw ArgError{"speeds_rad_s must be an array of 1..32 speeds"};
        speeds.clear();
        for (const json& v : req["speeds_rad_s"]) speeds.push_back(number(v, "speeds_rad_s[]"));
      }
      for (double v : speeds)
        if (!(v > 0.0 && v <= vmax)) throw ArgError{"speeds_rad_s for " + J + " must be in (0, " + std::to_string(vmax) + "]"};
      const double acc = number_or(req, "accel_rad_s2", 1.0);
      if (!(acc > 0.0 && acc <= 20.0)) throw ArgError{"accel_rad_s2 must be in (0, 20]"};
      ExperimentTrajectory::Steps s{model::ConstantVelocitySteps(q0, q0 + range, speeds, acc), q0, up >= down ? 1.0 : -1.0};
      T = std::max(T, s.steps.duration_s());
      joints.emplace_back(std::move(s));
    } else {
      const double room = std::min(up, down);
      const double amp = std::min(number_or(req, "amplitude_rad", exp == "sine" ? 0.3 : 0.2), room);
      if (!(amp >= 0.01)) throw Refusal{J + " is within the limit margin: no room for an oscillation"};
      if (exp == "sine") {
        const double growth = number_or(req, "growth_rad_s", 0.05), w = number_or(req, "omega_rad_s", 2.0);
        if (!(growth > 0.0) || !(w > 0.0)) throw ArgError{"growth_rad_s and omega_rad_s must be > 0"};
        duration = T = end_at_rest(w, 0.0);
        if (amp * w + growth > vmax) throw ArgError{J + ": amplitude_rad * omega_rad_s exceeds the speed limit " + std::to_string(vmax) + " rad/s"};
        joints.emplace_back(model::GrowingSine{q0, 0.0, growth, w, amp});
      } else {
        const double w0 = number_or(req, "omega0_rad_s", 1.0), B = number_or(req, "sweep_rad_s2", 0.1);
        if (!(w0 > 0.0) || !(B >= 0.0)) throw ArgError{"omega0_rad_s must be > 0, sweep_rad_s2 >= 0"};
        duration = T = end_at_rest(w0, B);
        if (amp * (w0 + 2.0 * B * duration) > vmax)
          throw ArgError{J + ": amplitude_rad * (omega0 + 2 sweep duration) exceeds the speed limit " + std::to_string(vmax) + " rad/s"};
        joints.emplace_back(model::Chirp{q0, amp, w0, B});
      }
    }
  }
  auto t = std::make_unique<ExperimentTrajectory>(std::move(joints), T);
  Command cmd;
  cmd.kind = CommandKind::identify;
  cmd.trajectory = t.release();  // owned by the cycle until it comes back in `retired`
  submit(&c, id, cmd, T);
}

std::string PendantServer::Impl::status_line(const Status& st, std::int64_t now, const std::string& head) {
  if (body_round_ != round_ || body_cycle_ != st.last.seq || status_body_.size() < 2) {
    status_body_ = dump(status_json(st));
    body_round_ = round_;
    body_cycle_ = st.last.seq;
  }
  std::string line = "{\"age_ms\":" + dump(static_cast<double>(now - st.last.t_ns) * 1e-6) + "," + head +
                     ",\"served\":" + std::to_string(shared_.requests.load(std::memory_order_relaxed)) + ",";
  line.append(status_body_, 1);  // the body's members and its closing brace
  return line;
}

json PendantServer::Impl::status_json(const Status& st) const {
  const TelemetrySample& s = st.last;
  json drives = json::array();
  for (int j = 0; j < n_ && j < s.joints; ++j) {
    const model::JointModel& jm = model_.joint(j);
    const std::uint16_t f = s.flags[j];
    const std::uint8_t sf = st.static_friction[j];
    drives.push_back({
        {"joint", j + 1},
        {"name", cfg_.joint_names[static_cast<size_t>(j)]},
        {"node", cfg_.node_ids[static_cast<size_t>(j)]},
        {"state", s.drive_state[j]},
        {"enabled", (f & kJointEnabled) != 0},
        {"fresh", (f & kJointFresh) != 0},
        {"locked", (f & kJointLocked) != 0},
        {"recovery", (f & kJointRecovery) != 0},
        {"drive_fault", (f & kJointDriveFault) != 0},
        {"missed_cycles", st.consecutive_missed[j]},
        {"q_rad", s.q[j]},
        {"dq_rad_s", s.dq[j]},
        {"current_A", s.current_A[j]},
        {"current_model_A", s.current_model_A[j]},
        {"temp_C", s.temp_C[j]},
        {"tau_cmd_Nm", s.tau_cmd_Nm[j]},
        {"tau_ext_est_Nm", s.tau_ext_est_Nm[j]},
        {"tau_ext_band_Nm", s.tau_ext_band_Nm[j]},
        {"flags", bit_names(f, proto::kJointFlagNames)},
        {"static_friction", sf < proto::kStaticFrictionNames.size() ? proto::kStaticFrictionNames[sf] : "?"},
        {"limits", {{"q_min_rad", st.pos_min_rad[j]}, {"q_max_rad", st.pos_max_rad[j]}, {"dq_max_rad_s", jm.speed_max_rad_s}}},
    });
  }
  json r = {
      {"mode", mode_name(s.mode)},
      {"cycle", s.seq},
      {"t_ns", s.t_ns},
      {"fault_causes", bit_names(st.fault_causes, proto::kFaultNames)},
      {"fault_latched", bit_names(st.fault_latched, proto::kFaultNames)},
      {"fault_reason", st.fault_reason.empty() ? json(nullptr) : json(std::string(st.fault_reason))},
      {"fault_emcy", st.fault_emcy.kind == DriveEventKind::none ? json(nullptr) : drive_json(st.fault_emcy)},
      {"k", st.k},
      {"speed_scale", st.speed_scale},
      {"locked", joint_list(st.locked_mask, n_)},
      {"recovery", joint_list(st.recovery_mask, n_)},
      {"sensing_hold", st.sensing_hold},
      {"enabling", {{"held", st.enabling_client != 0}, {"client", st.enabling_client},
                    {"age_ms", st.enabling_client ? static_cast<double>(s.t_ns - st.last_keepalive_ns) * 1e-6 : 0.0}}},
      {"trajectory", {{"t_s", st.trajectory_t_s}, {"duration_s", st.trajectory_duration_s}}},
      {"gravity", {{"verdict", gravity_verdict_name(st.gravity.verdict)},
                   {"joint", st.gravity.joint >= 0 ? json(st.gravity.joint + 1) : json(nullptr)},
                   {"tau_meas_Nm", st.gravity.tau_meas_Nm}, {"tau_model_Nm", st.gravity.tau_model_Nm},
                   {"band_Nm", st.gravity.band_Nm}}},
      {"waypoints", waypoints().size()},
      {"drives", drives},
      {"wrench", {{"point", "flange"},
                  {"F_N", {s.wrench_est[0], s.wrench_est[1], s.wrench_est[2]}},
                  {"M_Nm", {s.wrench_est[3], s.wrench_est[4], s.wrench_est[5]}},
                  {"F_band_N", {s.wrench_band[0], s.wrench_band[1], s.wrench_band[2]}},
                  {"M_band_Nm", {s.wrench_band[3], s.wrench_band[4], s.wrench_band[5]}},
                  {"condition", std::isfinite(s.wrench_condition) ? json(s.wrench_condition) : json(nullptr)}}},
      {"contact", st.contact.kind == ContactKind::none ? json(nullptr) : [&] {
         json c = contact_json(st.contact);
         c["cycle"] = st.contact_cycle;
         return c;
       }()},
      {"rt", {{"ok", st.rt_ok}, {"overruns", st.overruns}, {"missed_deadlines", st.missed_deadlines},
              {"telemetry_dropped", cycle_.telemetry().dropped()}, {"events_dropped", cycle_.events().dropped()},
              {"commands_dropped", cycle_.commands().dropped()}, {"replies_dropped", cycle_.replies().dropped()}}},
      {"server", {{"clients", shared_.pendant_clients.load(std::memory_order_relaxed) + shared_.status_clients.load(std::memory_order_relaxed)},
                  {"pendant_clients", shared_.pendant_clients.load(std::memory_order_relaxed)},
                  {"status_clients", shared_.status_clients.load(std::memory_order_relaxed)},
                  {"max_pendant_clients", cfg_.max_pendant_clients},
                  {"max_status_clients", cfg_.max_status_clients},
                  {"telemetry_lines_dropped", telemetry_dropped_.load(std::memory_order_relaxed)},
                  {"dropped_clients", dropped_clients_.load(std::memory_order_relaxed)},
                  {"refused_connections", shared_.refused_connections.load(std::memory_order_relaxed)},
                  {"idle_timeouts", shared_.idle_timeouts.load(std::memory_order_relaxed)}}},
  };
  {
    std::lock_guard lock(shared_.mu);
    r["drives_note"] = shared_.drives_note.empty() ? json(nullptr) : json(shared_.drives_note);
    for (const auto& p : shared_.enabling_peers)
      if (st.enabling_client != 0 && p.id == st.enabling_client)
        r["enabling"]["peer"] = {{"pid", p.pid}, {"uid", p.uid}, {"name", p.name}};
    r["warnings"] = shared_.warnings;
  }
  if (recorder_) {
    const RecorderStats rs = recorder_->stats();
    r["recorder"] = {{"recording", rs.recording}, {"path", rs.path},          {"rows", rs.rows},
                     {"dropped", rs.dropped},     {"bytes", rs.bytes},        {"gaps", rs.gaps},
                     {"flight_logs", rs.flight_logs}, {"last_flight_log", rs.last_flight_log}, {"error", rs.error},
                     {"failed", rs.failed},       {"failures", rs.failures}, {"free_bytes", rs.free_bytes}};
  } else {
    r["recorder"] = nullptr;
  }
  return r;
}

json PendantServer::Impl::event_json(const Event& e) const {
  const auto k = static_cast<std::size_t>(e.kind);
  json j = {{"cycle", e.cycle},
            {"t_ns", e.t_ns},
            {"kind", k < proto::kEventKindNames.size() ? proto::kEventKindNames[k] : "?"},
            {"mode", mode_name(e.to)},
            {"reason", e.drive.kind != DriveEventKind::none      ? drive_reason(e.reason, e.drive)
                       : e.contact.kind != ContactKind::none ? contact_reason(e.reason, e.contact)
                                                             : gravity_reason(e.reason, e.gravity)}};
  if (e.drive.kind != DriveEventKind::none) j["drive"] = drive_json(e.drive);
  if (e.contact.kind != ContactKind::none) j["contact"] = contact_json(e.contact);
  if (e.gravity.joint >= 0)
    j["gravity"] = {{"verdict", gravity_verdict_name(e.gravity.verdict)}, {"joint", e.gravity.joint + 1},
                    {"tau_meas_Nm", e.gravity.tau_meas_Nm}, {"tau_model_Nm", e.gravity.tau_model_Nm}, {"band_Nm", e.gravity.band_Nm}};
  if (e.kind == EventKind::mode_changed) {
    j["from"] = mode_name(e.from);
    j["to"] = mode_name(e.to);
  }
  if (e.kind == EventKind::fault || e.kind == EventKind::mode_changed) j["fault_causes"] = bit_names(e.code, proto::kFaultNames);
  else j["code"] = e.code;
  j["joint"] = e.joint >= 0 ? json(e.joint + 1) : json(nullptr);
  return j;
}

void PendantServer::Impl::on_reply(const CommandReply& r) {
  delete r.retired;  // a trajectory the cycle gave back (refused, or replaced by a new one)
  auto it = pending_.find(r.seq);
  if (it == pending_.end()) return;
  Pending p = std::move(it->second);
  pending_.erase(it);
  Client* c = find_client(p.client);
  if (c && c->pending > 0) --c->pending;
  if (p.answered || !c) return;
  if (!r.ok) {
    reply_error(*c, p.id, proto::Error::refused, r.reason.empty() ? "refused" : gravity_reason(r.reason, r.gravity));
    return;
  }
  json res = json::object();
  switch (p.kind) {
    case CommandKind::set_mode: res["transition"] = std::string(r.reason); break;
    case CommandKind::keepalive:
      c->enabled_ever = true;
      res["holder"] = true;
      break;
    case CommandKind::capture_pose: {
      std::array<double, kJ> q{};
      std::copy(r.q.begin(), r.q.end(), q.begin());
      std::size_t index = 0;
      {
        std::lock_guard lock(shared_.mu);
        shared_.waypoints.push_back(q);
        index = shared_.waypoints.size();
      }
      res["index"] = index;
      res["q_rad"] = std::vector<double>(q.begin(), q.begin() + n_);
      break;
    }
    case CommandKind::play:
    case CommandKind::identify: res["duration_s"] = p.duration_s; break;
    default: break;
  }
  reply_ok(*c, p.id, std::move(res));
}

void PendantServer::Impl::drain_cycle() {
  if (!pendant_role_) {  // the status thread: cycle events the pendant thread handed over
    std::vector<std::string> lines;
    {
      std::lock_guard lock(shared_.mu);
      lines.swap(shared_.status_event_lines);
    }
    for (const std::string& s : lines)
      for (auto& c : clients_)
        if (!c->dead && c->rate_hz > 0.0 && c->out.size() < cfg_.telemetry_backlog_bytes) send_line(*c, s);
    return;
  }
  CommandReply r;
  while (cycle_.replies().pop(r)) on_reply(r);
  std::vector<json> found;
  if (recorder_ && recorder_->failures() != recorder_failures_) {  // a recording ended on a write error
    recorder_failures_ = recorder_->failures();
    const RecorderStats rs = recorder_->stats();
    Status st;
    const bool have = load_status(st);
    found.push_back({{"cycle", have ? st.last.seq : 0}, {"t_ns", mono_ns()}, {"kind", "recorder_failed"},
                     {"mode", have ? std::string(mode_name(st.last.mode)) : std::string("starting")}, {"reason", rs.error},
                     {"code", rs.failures}, {"joint", nullptr}});
  }
  Event e;
  while (true) {
    json j;
    if (!found.empty()) {
      j = std::move(found.back());
      found.pop_back();
    } else if (cycle_.events().pop(e)) {
      j = event_json(e);
    } else {
      break;
    }
    if (cfg_.log_events && j["kind"] != "recorder_failed" && (e.kind == EventKind::fault || log_allowed()))  // a fault always
      std::fprintf(stderr, "%sforcefreed: event %s: %s\n", journal_prefix(event_priority(e.kind)), j["kind"].get<std::string>().c_str(),
                   j["reason"].get<std::string>().c_str());
    json line = j;
    line["event"] = "cycle_event";
    const std::string s = dump(line);
    for (auto& c : clients_)
      if (!c->dead && c->rate_hz > 0.0 && c->out.size() < cfg_.telemetry_backlog_bytes) send_line(*c, s);
    std::lock_guard lock(shared_.mu);
    shared_.events.push_back(std::move(j));
    if (shared_.events.size() > proto::kEventsKept) shared_.events.pop_front();
    if (shared_.status_clients.load(std::memory_order_relaxed) > 0 && shared_.status_event_lines.size() < proto::kEventsKept)
      shared_.status_event_lines.push_back(s);
    if (shared_.status_wake_fd >= 0) {  // under the lock: stop() closes it under the lock too
      const std::uint64_t one = 1;
      if (::write(shared_.status_wake_fd, &one, sizeof one) < 0) {
      }  // EAGAIN: already signalled
    }
  }
  while (!deferred_.empty()) {
    const Command cmd = deferred_.front();
    Command copy = cmd;
    copy.seq = ++seq_;
    if (!cycle_.commands().push(copy)) break;  // retried next round
    deferred_.pop_front();
    Pending p;
    p.answered = true;
    p.kind = copy.kind;
    p.deadline_ns = mono_ns() + std::chrono::nanoseconds(cfg_.reply_timeout).count();
    pending_[copy.seq] = std::move(p);
  }
}

void PendantServer::Impl::expire_pending(std::int64_t now) {
  for (auto it = pending_.begin(); it != pending_.end();) {
    Pending& p = it->second;
    if (now < p.deadline_ns) {
      ++it;
      continue;
    }
    if (!p.answered) {
      p.answered = true;
      if (Client* c = find_client(p.client))
        reply_error(*c, p.id, proto::Error::busy, "the control cycle did not answer in time");
    }
    // Keep the entry a while for a late reply (it may return a trajectory), then forget it.
    if (now - p.deadline_ns > 10'000'000'000LL) {
      if (Client* c = find_client(p.client); c && c->pending > 0) --c->pending;
      it = pending_.erase(it);
    } else {
      ++it;
    }
  }
}

void PendantServer::Impl::push_telemetry(std::int64_t now) {
  std::string line;
  for (auto& c : clients_) {
    if (c->dead || c->rate_hz <= 0.0 || now < c->next_telemetry_ns) continue;
    const auto period = static_cast<std::int64_t>(1e9 / c->rate_hz);
    c->next_telemetry_ns += period;
    if (c->next_telemetry_ns < now) c->next_telemetry_ns = now + period;
    if (line.empty()) {
      Status st;
      if (!load_status(st)) return;
      line = status_line(st, now, "\"event\":\"telemetry\"");
    }
    if (c->out.size() + line.size() > cfg_.telemetry_backlog_bytes) {
      ++c->telemetry_dropped;
      telemetry_dropped_.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    send_line(*c, line);
  }
}

int PendantServer::Impl::poll_timeout_ms(std::int64_t now) const {
  std::int64_t t = 20'000'000;  // events are drained at least every 20 ms
  if (!pending_.empty() || !deferred_.empty()) t = 1'000'000;  // replies come through a ring, no fd
  for (const auto& c : clients_) {
    if (!c->dead && c->rate_hz > 0.0) t = std::min(t, c->next_telemetry_ns - now);
    if (has_buffered_line(*c)) t = 0;  // requests left over from the last round
  }
  return static_cast<int>(std::clamp<std::int64_t>((t + 999'999) / 1'000'000, 0, 20));
}

void PendantServer::Impl::run() {
  std::vector<pollfd> fds;
  while (!stop_.load(std::memory_order_acquire)) {
    try {
      ++round_;
      fds.clear();
      fds.push_back({wake_fd_, POLLIN, 0});
      fds.push_back({listener_.fd, POLLIN, 0});
      for (auto& c : clients_) {
        short ev = 0;
        if (c->pending < cfg_.max_pending_per_client) ev |= POLLIN;  // back-pressure
        if (!c->out.empty()) ev |= POLLOUT;
        fds.push_back({c->fd, ev, 0});
      }
      const int rc = ::poll(fds.data(), fds.size(), poll_timeout_ms(mono_ns()));
      if (rc < 0 && errno != EINTR) {
        std::fprintf(stderr, "%sforcefreed: pendant: %s\n", journal_prefix(3), sys_error("poll").c_str());
        ::usleep(10'000);
        continue;
      }
      if (rc > 0 && (fds[0].revents & POLLIN)) {  // stop() or new cycle events for the status thread
        std::uint64_t v = 0;
        if (::read(wake_fd_, &v, sizeof v) < 0) {
        }  // EAGAIN: nothing pending
      }
      if (rc > 0 && (fds[1].revents & POLLIN)) accept_on(listener_, pendant_role_);
      {
        constexpr std::size_t kFixed = 2;  // wake fd, listener
        const std::size_t polled = fds.size() - kFixed;  // clients accepted just now come next round
        for (std::size_t i = 0; i < polled && i < clients_.size(); ++i) {
          Client& c = *clients_[i];
          const short re = rc > 0 ? fds[i + kFixed].revents : 0;
          if (c.dead) continue;
          if (re & POLLNVAL) {
            close_client(c, "invalid fd");
            continue;
          }
          if (re & (POLLIN | POLLHUP | POLLERR)) read_client(c);
          else if (has_buffered_line(c)) handle_buffered(c);
          if (!c.dead && (re & POLLOUT)) flush(c);
        }
      }
      const std::int64_t now = mono_ns();
      drain_cycle();
      expire_pending(now);
      push_telemetry(now);
      drop_idle(now);
      std::erase_if(clients_, [](const std::unique_ptr<Client>& c) { return c->dead; });
      nclients_.store(clients_.size(), std::memory_order_relaxed);
      (pendant_role_ ? shared_.pendant_clients : shared_.status_clients).store(clients_.size(), std::memory_order_relaxed);
    } catch (const std::exception& e) {  // e.g. bad_alloc: log and keep serving
      std::fprintf(stderr, "%sforcefreed: pendant: %s\n", journal_prefix(3), e.what());
    }
  }
  // Shutting down: release held enabling devices, then close.
  for (auto& c : clients_) close_client(*c, nullptr);
  drain_cycle();
  clients_.clear();
  nclients_.store(0, std::memory_order_relaxed);
  (pendant_role_ ? shared_.pendant_clients : shared_.status_clients).store(0, std::memory_order_relaxed);
}

// --- public wrapper ----------------------------------------------------------------------

PendantServer::PendantServer(ControlCycle& cycle, const model::Model& model, RecorderControl* recorder, PendantConfig config)
    : shared_(std::make_unique<Shared>()),
      pendant_(std::make_unique<Impl>(cycle, model, recorder, config, true, *shared_)),
      status_(std::make_unique<Impl>(cycle, model, recorder, std::move(config), false, *shared_)) {}
PendantServer::~PendantServer() {
  stop();
}
bool PendantServer::start(std::string* error) {
  if (!pendant_->start(error)) return false;
  if (!status_->start(error)) {
    pendant_->stop();
    return false;
  }
  return true;
}
void PendantServer::stop() {
  status_->stop();
  pendant_->stop();
}
PendantServer::Counters PendantServer::counters() const noexcept {
  Counters a = pendant_->counters();
  const Counters b = status_->counters();
  a.accepted += b.accepted;
  a.dropped_clients += b.dropped_clients;
  a.telemetry_lines_dropped += b.telemetry_lines_dropped;
  a.busy_replies += b.busy_replies;
  a.permission_refusals += b.permission_refusals;
  a.clients += b.clients;
  a.requests += b.requests;
  a.refused_connections += b.refused_connections;
  a.idle_timeouts += b.idle_timeouts;
  return a;
}
void PendantServer::set_drives_note(const std::string& note, bool cycle_paused) {
  std::lock_guard lock(shared_->mu);
  shared_->drives_note = note;
  shared_->cycle_paused = cycle_paused && !note.empty();
}
void PendantServer::set_warnings(std::vector<std::string> warnings) {
  std::lock_guard lock(shared_->mu);
  shared_->warnings = std::move(warnings);
}

}  // namespace ff::daemon
