// ffctl: the teach-pendant client of forcefreed. Speaks only the socket protocol of
// daemon/pendant_protocol.hpp (docs/design.md: ffctl talks to the daemon only through it).
// Exit codes: 0 ok, 1 runtime failure (daemon not reachable, no answer), 2 invalid
// arguments, 3 refused (state machine or permissions; the reason is printed).
#include "daemon/modes.hpp"
#include "daemon/pendant_protocol.hpp"
#include "forcefree/version.hpp"

#include <nlohmann/json.hpp>

#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace {

using json = nlohmann::json;
namespace proto = ff::daemon::protocol;

std::atomic<bool> g_interrupted{false};
void on_signal(int) { g_interrupted.store(true, std::memory_order_relaxed); }

std::int64_t mono_ms() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000 + ts.tv_nsec / 1'000'000;
}

struct Usage {
  std::string message;
};  // invalid arguments: exit 2

void usage(std::FILE* to) {
  std::fputs(
      "usage: ffctl [--socket PATH] [--json] CMD [ARGS]\n"
      "       ffctl --help | --version\n"
      "  --socket PATH  daemon socket (default /run/forcefree/pendant.sock; read-only commands\n"
      "                 fall back to /run/forcefree/status.sock)\n"
      "  --json         print the daemon's raw JSON replies\n"
      "commands:\n"
      "  status                          mode, faults, settings, every drive\n"
      "  watch [--once] [--rate HZ]      live joint table (Ctrl-C exits)\n"
      "  teach                           hold the enabling device, teach mode, live table;\n"
      "                                  Ctrl-C releases and returns to hold\n"
      "  mode hold|teach|disabled\n"
      "  set k VALUE | set speed-scale VALUE | set static-friction J|all sign|sigmoid|dither\n"
      "  lock J | unlock J               hold joint J while teaching (J from 1)\n"
      "  estop | reset\n"
      "  enable | release                one enabling keepalive / release it\n"
      "  record start|stop\n"
      "  waypoint add|list|clear | waypoint save|load FILE\n"
      "  play [--speed S]                current pose -> waypoints, S in (0, 1]\n"
      "  identify steps|sine|chirp --joints 1,4,6 [--range RAD] [--speeds V,V..] [--accel A]\n"
      "           [--amplitude RAD] [--growth RAD_S] [--omega RAD_S] [--omega0 RAD_S]\n"
      "           [--sweep RAD_S2] [--duration S]\n"
      "  reload                          re-read the daemon's robot file (disabled/hold only)\n"
      "  events [N]                      the last N events of the control cycle\n"
      "  version\n"
      "  raw JSON                        send one request object as is (id added)\n"
      "exit codes: 0 ok, 1 runtime failure, 2 invalid arguments, 3 refused\n",
      to);
}

double parse_number(const std::string& s, const char* what) {
  double v = 0.0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || !std::isfinite(v))
    throw Usage{std::string(what) + ": '" + s + "' is not a number"};
  return v;
}

int parse_joint(const std::string& s) {
  int v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || v < 1 || v > 8)
    throw Usage{"'" + s + "' is not a joint number (1..8)"};
  return v;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string part;
  while (std::getline(ss, part, sep)) out.push_back(part);
  return out;
}

// --- connection ------------------------------------------------------------------------

class Conn {
 public:
  ~Conn() {
    if (fd_ >= 0) close(fd_);
  }
  bool open(const std::string& path, std::string* err) {
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    if (path.size() >= sizeof a.sun_path) {
      *err = "socket path too long";
      return false;
    }
    std::memcpy(a.sun_path, path.c_str(), path.size() + 1);
    fd_ = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd_ < 0) {
      *err = std::strerror(errno);
      return false;
    }
    if (connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      *err = std::strerror(errno);
      close(fd_);
      fd_ = -1;
      return false;
    }
    path_ = path;
    return true;
  }
  const std::string& path() const { return path_; }
  int fd() const { return fd_; }

  // Sends a request with a fresh id; returns the id or -1 if the daemon went away.
  int send(json req) {
    const int id = next_id_++;
    req["id"] = id;
    const std::string s = req.dump() + "\n";
    std::size_t off = 0;
    while (off < s.size()) {
      const ssize_t w = ::send(fd_, s.data() + off, s.size() - off, MSG_NOSIGNAL);
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) return -1;
      off += static_cast<size_t>(w);
    }
    return id;
  }
  // The next line within timeout_ms; nullopt on timeout, interruption or when closed.
  std::optional<json> next(int timeout_ms) {
    const std::int64_t end = mono_ms() + timeout_ms;
    for (;;) {
      const std::size_t nl = buf_.find('\n');
      if (nl != std::string::npos) {
        json j = json::parse(buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(nl), nullptr, false);
        buf_.erase(0, nl + 1);
        if (j.is_object()) return j;
        continue;
      }
      const std::int64_t left = end - mono_ms();
      if (left <= 0 || closed_ || g_interrupted.load()) return std::nullopt;
      pollfd p{fd_, POLLIN, 0};
      const int rc = poll(&p, 1, static_cast<int>(left));
      if (rc < 0 && errno != EINTR) {
        closed_ = true;
        return std::nullopt;
      }
      if (rc <= 0) continue;
      char b[65536];
      const ssize_t r = recv(fd_, b, sizeof b, 0);
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) {
        closed_ = true;
        return std::nullopt;
      }
      buf_.append(b, static_cast<size_t>(r));
    }
  }
  bool closed() const { return closed_; }
  // Sends and waits for the reply with that id; pushed lines go to `latest`.
  std::optional<json> call(const json& req, int timeout_ms = 3000) {
    const int id = send(req);
    if (id < 0) {  // the daemon closed first: it may have said why (a refused connection)
      auto j = next(200);
      closed_ = true;
      if (j && j->contains("id") && (*j)["id"].is_null() && !j->value("ok", true)) return j;
      return std::nullopt;
    }
    const std::int64_t end = mono_ms() + timeout_ms;
    while (mono_ms() < end) {
      auto j = next(static_cast<int>(end - mono_ms()));
      if (!j) return std::nullopt;
      if (j->contains("event")) {
        if ((*j)["event"] == "telemetry") latest = std::move(*j);
        continue;
      }
      if ((*j)["id"] == id) return j;
      // id null + error: the daemon refused the connection itself (e.g. too many clients on
      // this socket) and closes it: report that, not "connection closed".
      if ((*j)["id"].is_null() && !j->value("ok", true)) return j;
    }
    return std::nullopt;
  }
  std::optional<json> latest;

 private:
  int fd_ = -1;
  std::string path_;
  std::string buf_;
  int next_id_ = 1;
  bool closed_ = false;
};

int unreachable(const std::string& path, const std::string& err) {
  std::fprintf(stderr, "ffctl: cannot reach forcefreed at %s: %s (is it running? systemctl status forcefreed)\n",
               path.c_str(), err.c_str());
  return proto::kExitRuntime;
}

int no_answer(const Conn& c) {
  if (g_interrupted.load()) return proto::kExitRuntime;
  if (c.closed())
    std::fprintf(stderr, "ffctl: forcefreed at %s closed the connection without an answer (it stopped, or dropped this client: "
                         "journalctl -u forcefreed)\n", c.path().c_str());
  else
    std::fprintf(stderr, "ffctl: no answer from forcefreed at %s within the timeout (systemctl status forcefreed)\n", c.path().c_str());
  return proto::kExitRuntime;
}

// Exit code and message for an error reply.
int report_error(const json& r) {
  const json& e = r["error"];
  const std::string code = e.value("code", "internal"), msg = e.value("message", "");
  std::fprintf(stderr, "ffctl: %s: %s\n", code.c_str(), msg.c_str());
  proto::Error ec = proto::Error::internal;
  proto::parse_error_name(code, ec);
  if (ec == proto::Error::permission_denied)
    std::fprintf(stderr, "hint: commands that move the arm need root or the daemon's control group (forcefreed --group, default "
                         "'forcefree': sudo usermod -aG forcefree $USER, then log in again), on %s\n",
                 std::string(proto::kDefaultPendantSocket).c_str());
  switch (ec) {
    case proto::Error::refused:
    case proto::Error::permission_denied: return proto::kExitRefused;
    case proto::Error::bad_argument:
    case proto::Error::unknown_command: return proto::kExitInvalid;
    default: return proto::kExitRuntime;
  }
}

// --- rendering ---------------------------------------------------------------------------

std::string join(const json& a, const char* sep = ",") {
  std::string s;
  for (const json& v : a) {
    if (!s.empty()) s += sep;
    s += v.is_string() ? v.get<std::string>() : v.dump();
  }
  return s;
}

double num(const json& j, const char* k) { return j.contains(k) && j[k].is_number() ? j[k].get<double>() : std::nan(""); }

// The daemon's notes for the operator: drives it waits for or lost, start-up warnings.
std::string notes(const json& s) {
  std::string o;
  if (s.contains("drives_note") && s["drives_note"].is_string()) o += "drives: " + s["drives_note"].get<std::string>() + "\n";
  for (const json& w : s.value("warnings", json::array()))
    if (w.is_string()) o += "WARNING: " + w.get<std::string>() + "\n";
  return o;
}

// The estimated flange wrench (status "wrench", daemon/PROTOCOL.md): force and moment with
// their +- band and the Jacobian's condition number, e.g.
//   wrench F    0.3  -34.1    1.0 N  +-  2.1   1.8   0.9   M   0.1  -0.2   0.0 Nm  +-  0.3   0.3   0.2   cond 42
// and the latest contact detection, if any.
std::string wrench_lines(const json& s) {
  if (!s.contains("wrench") || !s["wrench"].is_object()) return "";
  const json& w = s["wrench"];
  auto at = [&](const char* k, std::size_t i) {
    return w.contains(k) && w[k].is_array() && w[k].size() > i && w[k][i].is_number() ? w[k][i].get<double>() : std::nan("");
  };
  char line[320];
  const json& c = w.value("condition", json());
  char cond[32];
  if (c.is_number()) std::snprintf(cond, sizeof cond, "%.0f", c.get<double>());
  else std::snprintf(cond, sizeof cond, "inf (singular)");
  std::snprintf(line, sizeof line,
                "wrench F %7.1f %7.1f %7.1f N  +- %5.1f %5.1f %5.1f   M %6.2f %6.2f %6.2f Nm  +- %5.2f %5.2f %5.2f   cond %s\n",
                at("F_N", 0), at("F_N", 1), at("F_N", 2), at("F_band_N", 0), at("F_band_N", 1), at("F_band_N", 2),
                at("M_Nm", 0), at("M_Nm", 1), at("M_Nm", 2), at("M_band_Nm", 0), at("M_band_Nm", 1), at("M_band_Nm", 2),
                cond);
  std::string o = line;
  if (s.contains("contact") && s["contact"].is_object()) {
    const json& k = s["contact"];
    std::snprintf(line, sizeof line, "last contact (cycle %llu): %s, |F| %.1f +- %.1f N, J%d %.1f +- %.1f Nm, threshold %.1f\n",
                  static_cast<unsigned long long>(k.value("cycle", 0ull)), k.value("kind", "?").c_str(), num(k, "force_N"),
                  num(k, "force_band_N"), k["joint"].is_number() ? k["joint"].get<int>() : 0, num(k, "tau_ext_Nm"),
                  num(k, "tau_band_Nm"), num(k, "threshold"));
    o += line;
  }
  return o;
}

// Who holds the enabling device: "NAME (pid P, uid U)" from the daemon's peer record, else the
// server's client number.
std::string holder(const json& en) {
  if (en.contains("peer") && en["peer"].is_object()) {
    const json& p = en["peer"];
    return p.value("name", std::string("?")) + " (pid " + std::to_string(p.value("pid", 0L)) + ", uid " +
           std::to_string(p.value("uid", 0u)) + ")";
  }
  return "client " + std::to_string(en.value("client", 0ull));
}

std::string table(const json& s) {
  constexpr double d = 57.29577951308232;
  std::ostringstream o;
  char line[256];
  if (s.value("mode", "") == "starting") {  // no cycle yet: forcefreed waits for its drives
    o << "mode starting (the control cycle is not running yet; torque off)\n" << notes(s);
    return o.str();
  }
  const json en = s.value("enabling", json::object());
  std::snprintf(line, sizeof line, "mode %-9s k %.2f  speed %.2f  enabling %s  cycle %llu\n",
                s.value("mode", "?").c_str(), num(s, "k"), num(s, "speed_scale"),
                en.value("held", false) ? ("held by " + holder(en)).c_str() : "free",
                static_cast<unsigned long long>(s.value("cycle", 0ull)));
  o << line;
  if (s.value("sensing_hold", false))
    o << "sensing hold: the joints are dithered about the hold pose (a push shows in the wrench; docs/physics.md X8)\n";
  const std::string fc = join(s.value("fault_causes", json::array())), fl = join(s.value("fault_latched", json::array()));
  o << "faults " << (fc.empty() ? "-" : fc) << "  latched " << (fl.empty() ? "-" : fl) << "\n";
  if (s.contains("fault_reason") && s["fault_reason"].is_string()) o << "fault reason " << s["fault_reason"].get<std::string>() << "\n";
  if (s.contains("fault_emcy") && s["fault_emcy"].is_object()) {
    const json& e = s["fault_emcy"];
    o << "fault EMCY " << e.value("code_hex", "?") << " " << e.value("text", "") << " (joint "
      << (e["joint"].is_number() ? std::to_string(e["joint"].get<int>()) : "?") << ", node " << e.value("node", 0) << ")\n";
  }
  const std::string locked = join(s.value("locked", json::array())), recovery = join(s.value("recovery", json::array()));
  if (!locked.empty() || !recovery.empty())
    o << "locked " << (locked.empty() ? "-" : locked) << "  recovery " << (recovery.empty() ? "-" : recovery)
      << (recovery.empty() ? "" : " (outside its range: teach it back in)") << "\n";
  o << "joint  name        pos[deg]  vel[deg/s]    cur[A]  model[A]  temp[C]  flags\n";
  for (const json& j : s.value("drives", json::array())) {
    std::string flags;
    for (const json& f : j.value("flags", json::array())) {
      const std::string n = f.get<std::string>();
      if (n != "fresh" && n != "enabled") flags += (flags.empty() ? "" : " ") + n;
    }
    if (!j.value("fresh", true)) flags = "STALE " + flags;
    std::snprintf(line, sizeof line, "%5d  %-10.10s %9.2f %11.2f %9.3f %9.3f %8.1f  %s\n", j.value("joint", 0),
                  j.value("name", "").c_str(), num(j, "q_rad") * d, num(j, "dq_rad_s") * d, num(j, "current_A"),
                  num(j, "current_model_A"), num(j, "temp_C"), flags.c_str());
    o << line;
  }
  o << wrench_lines(s);
  o << notes(s);
  return o.str();
}

void print_status(const json& s) {
  std::cout << table(s);
  if (s.value("mode", "") == "starting") return;
  const json rt = s.value("rt", json::object());
  std::cout << "rt " << (rt.value("ok", false) ? "ok" : "NOT real-time") << "  overruns " << rt.value("overruns", 0ull)
            << "  missed " << rt.value("missed_deadlines", 0ull) << "  telemetry dropped "
            << rt.value("telemetry_dropped", 0ull) << "\n";
  const json tr = s.value("trajectory", json::object());
  if (num(tr, "duration_s") > 0) std::printf("trajectory %.1f / %.1f s\n", num(tr, "t_s"), num(tr, "duration_s"));
  if (s.contains("recorder") && s["recorder"].is_object())
    std::cout << "recorder " << (s["recorder"].value("recording", false) ? "recording " : "idle ")
              << s["recorder"].value("path", "") << "\n";
  std::cout << "waypoints " << s.value("waypoints", 0) << "\n";
}

// An event's t_ns (the daemon's CLOCK_MONOTONIC, same machine) as local wall-clock time
// "YYYY-MM-DD HH:MM:SS.mmm": now on CLOCK_REALTIME minus the event's age on CLOCK_MONOTONIC.
std::string wall_clock(std::int64_t t_ns) {
  timespec mono{}, real{};
  clock_gettime(CLOCK_MONOTONIC, &mono);
  clock_gettime(CLOCK_REALTIME, &real);
  const std::int64_t now_mono = static_cast<std::int64_t>(mono.tv_sec) * 1'000'000'000 + mono.tv_nsec;
  const std::int64_t now_real = static_cast<std::int64_t>(real.tv_sec) * 1'000'000'000 + real.tv_nsec;
  const std::int64_t w = now_real - (now_mono - t_ns);
  const time_t sec = static_cast<time_t>(w / 1'000'000'000);
  tm local{};
  localtime_r(&sec, &local);
  char b[48];
  const std::size_t n = std::strftime(b, sizeof b, "%Y-%m-%d %H:%M:%S", &local);
  std::snprintf(b + n, sizeof b - n, ".%03d", static_cast<int>((w / 1'000'000) % 1000));
  return b;
}

void print_reply(const std::string& cmd, const json& r) {
  if (cmd == "status") {
    print_status(r);
  } else if (cmd == "version") {
    std::cout << "forcefreed " << r.value("version", "?") << ", protocol " << r.value("protocol", 0) << ", robot "
              << r.value("robot", "?") << " (" << r.value("joints", 0) << " joints)\n";
  } else if (cmd == "events") {
    for (const json& e : r.value("events", json::array())) {
      std::printf("%s  %10llu  %-15s %-9s %s", wall_clock(e.value("t_ns", std::int64_t{0})).c_str(),
                  static_cast<unsigned long long>(e.value("cycle", 0ull)),
                  e.value("kind", "").c_str(), e.value("mode", "").c_str(), e.value("reason", "").c_str());
      if (e.contains("fault_causes") && !e["fault_causes"].empty()) std::printf(" [%s]", join(e["fault_causes"]).c_str());
      if (e.contains("joint") && e["joint"].is_number()) std::printf(" (joint %d)", e["joint"].get<int>());
      std::printf("\n");
    }
  } else if (cmd == "waypoint" && r.contains("waypoints")) {
    for (const json& w : r["waypoints"]) {
      std::printf("%3d ", w.value("index", 0));
      for (const json& v : w["q_deg"]) std::printf(" %8.2f", v.get<double>());
      std::printf("  [deg]\n");
    }
    if (r["waypoints"].empty()) std::puts("no waypoints");
  } else if (cmd == "waypoint" && r.contains("index")) {
    std::printf("waypoint %d added\n", r["index"].get<int>());
  } else if ((cmd == "play" || cmd == "identify") && r.contains("duration_s")) {
    std::printf("%s started, %.1f s\n", cmd == "play" ? "playback" : "identification", r["duration_s"].get<double>());
  } else if (cmd == "reload") {
    std::cout << "reloaded: " << r.value("message", "") << "\n";
  } else if (cmd == "record") {
    std::cout << (r.value("recording", false) ? "recording to " : "recorded ") << r.value("path", "") << "\n";
  } else {
    std::cout << "ok\n";
  }
}

// --- commands ------------------------------------------------------------------------------

// Builds the request for a one-shot command. Throws Usage.
json build_request(const std::string& cmd, const std::vector<std::string>& a) {
  auto need = [&](std::size_t n) {
    if (a.size() != n) throw Usage{cmd + ": expected " + std::to_string(n) + " argument(s)"};
  };
  json r = {{"cmd", cmd}};
  if (cmd == "status" || cmd == "version" || cmd == "estop" || cmd == "reset" || cmd == "enable" || cmd == "release" ||
      cmd == "reload") {
    need(0);
  } else if (cmd == "events") {
    if (a.size() > 1) throw Usage{"events [N]"};
    if (!a.empty()) r["n"] = parse_number(a[0], "N");
  } else if (cmd == "mode") {
    need(1);
    if (a[0] != "hold" && a[0] != "teach" && a[0] != "disabled") throw Usage{"mode hold|teach|disabled"};
    r["mode"] = a[0];
  } else if (cmd == "set") {
    if (a.size() == 2 && a[0] == "k") r["k"] = parse_number(a[1], "k");
    else if (a.size() == 2 && (a[0] == "speed-scale" || a[0] == "speed_scale")) r["speed_scale"] = parse_number(a[1], "speed-scale");
    else if (a.size() == 3 && (a[0] == "static-friction" || a[0] == "static_friction")) {
      if (a[2] != "sign" && a[2] != "sigmoid" && a[2] != "dither") throw Usage{"static-friction method: sign|sigmoid|dither"};
      r["static_friction"] = {{"joint", a[1] == "all" ? json("all") : json(parse_joint(a[1]))}, {"method", a[2]}};
    } else throw Usage{"set k VALUE | set speed-scale VALUE | set static-friction J|all METHOD"};
  } else if (cmd == "lock" || cmd == "unlock") {
    need(1);
    r = {{"cmd", "set"}, {"lock", {{"joint", parse_joint(a[0])}, {"locked", cmd == "lock"}}}};
  } else if (cmd == "record") {
    need(1);
    if (a[0] != "start" && a[0] != "stop") throw Usage{"record start|stop"};
    r["action"] = a[0];
  } else if (cmd == "waypoint") {
    if (a.empty()) throw Usage{"waypoint add|list|clear|save FILE|load FILE"};
    r["action"] = a[0];
    if (a[0] == "save" || a[0] == "load") {
      need(2);
      r["file"] = a[1];
    } else if (a[0] == "add" || a[0] == "list" || a[0] == "clear") {
      need(1);
    } else throw Usage{"waypoint add|list|clear|save FILE|load FILE"};
  } else if (cmd == "play") {
    if (a.size() == 2 && a[0] == "--speed") r["speed_scale"] = parse_number(a[1], "--speed");
    else if (!a.empty()) throw Usage{"play [--speed S]"};
  } else if (cmd == "identify") {
    if (a.empty() || (a[0] != "steps" && a[0] != "sine" && a[0] != "chirp")) throw Usage{"identify steps|sine|chirp --joints J,J.."};
    r["experiment"] = a[0];
    static const std::vector<std::pair<std::string, std::string>> keys = {
        {"--range", "range_rad"},         {"--accel", "accel_rad_s2"},     {"--amplitude", "amplitude_rad"},
        {"--growth", "growth_rad_s"},     {"--omega", "omega_rad_s"},      {"--omega0", "omega0_rad_s"},
        {"--sweep", "sweep_rad_s2"},      {"--duration", "duration_s"}};
    for (std::size_t i = 1; i < a.size(); i += 2) {
      if (i + 1 >= a.size()) throw Usage{a[i] + " needs a value"};
      const std::string& k = a[i];
      const std::string& v = a[i + 1];
      if (k == "--joints") {
        json js = json::array();
        for (const std::string& s : split(v, ',')) js.push_back(parse_joint(s));
        r["joints"] = js;
      } else if (k == "--speeds") {
        json vs = json::array();
        for (const std::string& s : split(v, ',')) vs.push_back(parse_number(s, "--speeds"));
        r["speeds_rad_s"] = vs;
      } else {
        bool found = false;
        for (const auto& [flag, key] : keys)
          if (flag == k) {
            r[key] = parse_number(v, flag.c_str());
            found = true;
          }
        if (!found) throw Usage{"identify: unknown option " + k};
      }
    }
    if (!r.contains("joints")) throw Usage{"identify needs --joints J,J.."};
  } else if (cmd == "raw") {
    need(1);
    r = json::parse(a[0], nullptr, false);
    if (!r.is_object()) throw Usage{"raw: not a JSON object"};
  } else {
    throw Usage{"unknown command '" + cmd + "'"};
  }
  return r;
}

bool read_only(const json& req) {
  const std::string c = req.value("cmd", "");
  const proto::CommandInfo* i = proto::find_command(c);
  if (c == "waypoint") return req.value("action", "") == "list";
  return i && i->access == proto::Access::read_only;
}

// Connects: the given socket, or the pendant socket with the status socket as the fallback
// for read-only work.
int connect_for(Conn& c, const std::string& socket, bool explicit_socket, bool ro) {
  std::string err;
  if (c.open(socket, &err)) return proto::kExitOk;
  if (!explicit_socket && ro) {
    std::string err2;
    if (c.open(std::string(proto::kDefaultStatusSocket), &err2)) return proto::kExitOk;
    return unreachable(socket + " or " + std::string(proto::kDefaultStatusSocket), err + " / " + err2);
  }
  return unreachable(socket, err + (ro || explicit_socket ? "" : "; controlling needs root or the control group 'forcefree' (forcefreed --group)"));
}

constexpr const char* kHome = "\x1b[H\x1b[J";

int watch(Conn& c, bool once, double rate, bool as_json) {
  if (once) {
    auto r = c.call({{"cmd", "status"}});
    if (!r) return no_answer(c);
    if (!r->value("ok", false)) return report_error(*r);
    if (as_json) std::cout << r->dump() << "\n";
    else std::cout << table(*r);
    return proto::kExitOk;
  }
  auto r = c.call({{"cmd", "subscribe"}, {"rate_hz", rate}});
  if (!r) return no_answer(c);
  if (!r->value("ok", false)) return report_error(*r);
  while (!g_interrupted.load()) {
    auto l = c.next(1000);
    if (!l) {
      if (c.closed()) {
        std::fprintf(stderr, "\nffctl: forcefreed went away (%s)\n", c.path().c_str());
        return proto::kExitRuntime;
      }
      continue;
    }
    if (l->value("event", "") != "telemetry") continue;
    if (as_json) std::cout << l->dump() << "\n" << std::flush;
    else std::cout << kHome << table(*l) << std::flush;
  }
  std::cout << "\n";
  return proto::kExitOk;
}

// The keepalive sender under CPU load (issue 10 item 5; daemon/PROTOCOL.md "Pendant
// clients"): forcefreed drops teach to hold when no keepalive arrives for 200 ms, so this
// loop asks for SCHED_FIFO kTeachPriority (below forcefreed's cycle, 80, and its pendant
// thread, 70) and locks its memory, when allowed (root, or RLIMIT_RTPRIO / RLIMIT_MEMLOCK
// from limits.conf for group forcefree). Otherwise it says so once and runs as it is.
constexpr int kTeachPriority = 60;
void request_realtime() {
  sched_param sp{};
  sp.sched_priority = kTeachPriority;
  const int rc = sched_setscheduler(0, SCHED_FIFO, &sp);
  const bool locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
  if (rc != 0 || !locked)
    std::fprintf(stderr, "ffctl: note: keepalives without %s%s%s (%s): under CPU load teach may drop to hold; "
                         "allow RLIMIT_RTPRIO >= %d and RLIMIT_MEMLOCK for this user (see forcefreed's PROTOCOL.md)\n",
                 rc != 0 ? "real-time priority" : "", rc != 0 && !locked ? " and " : "", !locked ? "locked memory" : "",
                 std::strerror(errno), kTeachPriority);
}

// Holds the enabling device at 50 Hz, requests teach, shows the table; Ctrl-C releases.
int teach(Conn& c) {
  request_realtime();
  auto r = c.call({{"cmd", "enable"}});
  if (!r) return no_answer(c);
  if (!r->value("ok", false)) return report_error(*r);
  r = c.call({{"cmd", "mode"}, {"mode", "teach"}});
  // Right after hold the daemon's gravity check has no verdict yet, and the first teach
  // request starts its probe (daemon/gravity_check.hpp, 2 s of motion): keep the enabling
  // device held and ask again, for up to 8 s.
  bool told = false;
  for (int tries = 0; r && !r->value("ok", false) && tries < 160 && !g_interrupted.load(); ++tries) {
    const json& e = (*r)["error"];
    const std::string msg = e.is_object() ? e.value("message", "") : "";
    if (!ff::daemon::teach_retry_reason(msg)) break;
    if (!told && msg.find(ff::daemon::kGravityProbingReason) != std::string::npos) {
      std::fprintf(stderr, "ffctl: gravity probe: the arm moves 1 deg up and down on each joint (2 s), then teach\n");
      told = true;
    }
    ::usleep(50'000);
    r = c.call({{"cmd", "enable"}});
    if (!r || !r->value("ok", false)) break;
    r = c.call({{"cmd", "mode"}, {"mode", "teach"}});
  }
  if (!r) return no_answer(c);
  if (!r->value("ok", false)) {
    const int rc = report_error(*r);
    c.call({{"cmd", "release"}});
    return rc;
  }
  r = c.call({{"cmd", "subscribe"}, {"rate_hz", 15}});
  if (!r) return no_answer(c);
  std::int64_t next_keepalive = mono_ms();
  int exit_code = proto::kExitOk;
  int not_teach = 0;
  while (!g_interrupted.load()) {
    const std::int64_t now = mono_ms();
    if (now >= next_keepalive) {
      if (c.send({{"cmd", "enable"}}) < 0) break;
      next_keepalive += 20;
      if (next_keepalive < now) next_keepalive = now + 20;
    }
    auto l = c.next(static_cast<int>(std::max<std::int64_t>(1, next_keepalive - mono_ms())));
    if (!l) {
      if (c.closed()) break;
      continue;
    }
    if (l->contains("id") && !l->value("ok", true)) {  // a keepalive refused (another pendant)
      std::cout << "\n";
      exit_code = report_error(*l);
      break;
    }
    if (l->value("event", "") != "telemetry") continue;
    std::cout << kHome << table(*l) << "enabling held by ffctl teach; Ctrl-C releases\n" << std::flush;
    const std::string m = l->value("mode", "");
    // Two lines in a row: one snapshot may predate the mode change by a cycle.
    not_teach = m != "teach" ? not_teach + 1 : 0;
    if (not_teach >= 2) {
      std::fprintf(stderr, "\nffctl: teach ended: mode is %s\n", m.c_str());
      exit_code = proto::kExitRefused;
      break;
    }
  }
  if (c.closed()) {
    std::fprintf(stderr, "\nffctl: forcefreed went away (%s)\n", c.path().c_str());
    return proto::kExitRuntime;
  }
  g_interrupted.store(false);  // let the goodbye requests through
  c.call({{"cmd", "release"}}, 1000);
  auto h = c.call({{"cmd", "mode"}, {"mode", "hold"}}, 1000);
  std::cout << "\nreleased; mode " << (h && h->value("ok", false) ? "hold" : "unchanged") << "\n";
  return exit_code;
}

int run(int argc, char** argv) {
  std::string socket(proto::kDefaultPendantSocket);
  bool explicit_socket = false, as_json = false;
  int i = 1;
  for (; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      usage(stdout);
      return proto::kExitOk;
    } else if (a == "--version") {  // this program's; `ffctl version` asks the daemon
      std::cout << "ffctl " << ff::kVersionText << "\n";
      return proto::kExitOk;
    } else if (a == "--json") {
      as_json = true;
    } else if (a == "--socket") {
      if (i + 1 >= argc) throw Usage{"--socket needs a value"};
      socket = argv[++i];
      explicit_socket = true;
    } else if (a.rfind("--", 0) == 0) {
      throw Usage{"unknown option " + a};
    } else {
      break;
    }
  }
  if (i >= argc) throw Usage{"no command given"};
  const std::string cmd = argv[i++];
  std::vector<std::string> args(argv + i, argv + argc);
  for (const std::string& a : args)
    if (a == "--help" || a == "-h") {
      usage(stdout);
      return proto::kExitOk;
    }

  struct sigaction sa {};
  sa.sa_handler = on_signal;  // no SA_RESTART: poll() returns EINTR
  sigemptyset(&sa.sa_mask);
  if (sigaction(SIGINT, &sa, nullptr) != 0 || sigaction(SIGTERM, &sa, nullptr) != 0) {
    std::perror("ffctl: sigaction");
    return proto::kExitRuntime;
  }

  Conn c;
  if (cmd == "watch") {
    bool once = false;
    double rate = 15.0;
    for (std::size_t k = 0; k < args.size(); ++k) {
      if (args[k] == "--once") once = true;
      else if (args[k] == "--rate" && k + 1 < args.size()) rate = parse_number(args[++k], "--rate");
      else throw Usage{"watch [--once] [--rate HZ]"};
    }
    if (!(rate > 0 && rate <= proto::kMaxSubscribeRate_Hz)) throw Usage{"--rate must be in (0, 100]"};
    if (const int rc = connect_for(c, socket, explicit_socket, true)) return rc;
    return watch(c, once, rate, as_json);
  }
  if (cmd == "teach") {
    if (!args.empty()) throw Usage{"teach takes no arguments"};
    if (const int rc = connect_for(c, socket, explicit_socket, false)) return rc;
    return teach(c);
  }
  const json req = build_request(cmd, args);
  if (const int rc = connect_for(c, socket, explicit_socket, read_only(req))) return rc;
  auto r = c.call(req);
  if (!r) return no_answer(c);
  if (as_json) std::cout << r->dump() << "\n";
  if (!r->value("ok", false)) return report_error(*r);
  if (!as_json) print_reply(req.value("cmd", ""), *r);
  return proto::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const Usage& u) {
    // One line and a hint, not the whole usage (issue 12): the error stays visible.
    std::fprintf(stderr, "ffctl: %s\nhint: ffctl --help lists the commands and their arguments\n", u.message.c_str());
    return proto::kExitInvalid;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ffctl: %s\n", e.what());
    return proto::kExitRuntime;
  }
}
