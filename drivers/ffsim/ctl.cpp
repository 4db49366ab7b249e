#include "drivers/ffsim/ctl.hpp"

#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>

namespace ff::ffsim {
namespace {

using nlohmann::json;

std::string sys_error(const char* what) { return std::string(what) + ": " + std::strerror(errno); }

bool make_addr(const std::string& path, sockaddr_un& addr, std::string& error) {
  addr = {};
  addr.sun_family = AF_UNIX;
  if (path.empty() || path.size() >= sizeof addr.sun_path) {
    error = "ctl socket path '" + path + "' is empty or longer than " + std::to_string(sizeof addr.sun_path - 1) + " bytes";
    return false;
  }
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  return true;
}

bool write_all(int fd, const std::string& s) {
  std::size_t off = 0;
  while (off < s.size()) {
    const ssize_t w = ::send(fd, s.data() + off, s.size() - off, MSG_NOSIGNAL);
    if (w < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    off += static_cast<std::size_t>(w);
  }
  return true;
}

bool parse_number(const std::string& s, double& out) {
  const char* b = s.data();
  const char* e = b + s.size();
  const auto r = std::from_chars(b, e, out);
  return r.ec == std::errc{} && r.ptr == e && std::isfinite(out);
}

bool parse_int(const std::string& s, long& out) {
  int base = 10;
  std::size_t off = 0;
  if (s.size() > 2 && s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) {
    base = 16;
    off = 2;
  }
  const char* b = s.data() + off;
  const char* e = s.data() + s.size();
  const auto r = std::from_chars(b, e, out, base);
  return r.ec == std::errc{} && r.ptr == e && b != e;
}

bool parse_vec3(const std::string& s, json& out) {
  out = json::array();
  std::size_t start = 0;
  for (int i = 0; i < 3; ++i) {
    const std::size_t comma = s.find(',', start);
    if ((i < 2) != (comma != std::string::npos)) return false;
    double v = 0;
    if (!parse_number(s.substr(start, i < 2 ? comma - start : std::string::npos), v)) return false;
    out.push_back(v);
    start = comma + 1;
  }
  return true;
}

}  // namespace

std::string default_ctl_path(std::string_view bus) {
  std::string name(bus);
  if (name.starts_with("sim:")) name = name.substr(4);
  else if (name.starts_with("socketcan:")) name = name.substr(10);
  for (char& c : name) {
    if (c == ',' || c == '/' || c == ':') c = '-';
  }
  return "/tmp/ffsim-" + name + ".sock";
}

std::unique_ptr<CtlServer> CtlServer::start(const std::string& path, Handler handler, std::string& error) {
  sockaddr_un addr{};
  if (!make_addr(path, addr, error)) return nullptr;
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) {
    error = sys_error("socket(AF_UNIX)");
    return nullptr;
  }
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    if (errno != EADDRINUSE) {
      error = sys_error(("bind " + path).c_str());
      ::close(fd);
      return nullptr;
    }
    // Someone listening there? Then it is not ours to take.
    const int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    const bool live = probe >= 0 && ::connect(probe, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0;
    if (probe >= 0) ::close(probe);
    if (live) {
      error = "ctl socket " + path + " is served by another process (another ffsim on this bus?)";
      ::close(fd);
      return nullptr;
    }
    if (::unlink(path.c_str()) != 0 || ::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
      error = sys_error(("bind " + path + " (after removing the stale socket)").c_str());
      ::close(fd);
      return nullptr;
    }
  }
  if (::listen(fd, 8) != 0) {
    error = sys_error("listen");
    ::close(fd);
    ::unlink(path.c_str());
    return nullptr;
  }
  auto s = std::unique_ptr<CtlServer>(new CtlServer());
  s->path_ = path;
  s->handler_ = std::move(handler);
  s->listen_fd_ = fd;
  s->thread_ = std::thread([p = s.get()] { p->run(); });
  return s;
}

CtlServer::~CtlServer() {
  stop_.store(true, std::memory_order_relaxed);
  if (thread_.joinable()) thread_.join();
  if (listen_fd_ >= 0) {
    ::close(listen_fd_);
    ::unlink(path_.c_str());
  }
}

void CtlServer::run() noexcept {
  struct Client {
    int fd;
    std::string buf;
  };
  std::vector<Client> clients;
  constexpr std::size_t kMaxClients = 16, kMaxLine = 64 * 1024;
  std::vector<pollfd> fds;
  while (!stop_.load(std::memory_order_relaxed)) {
    fds.clear();
    fds.push_back({listen_fd_, POLLIN, 0});
    for (const auto& c : clients) fds.push_back({c.fd, POLLIN, 0});
    const int r = ::poll(fds.data(), fds.size(), 100);
    if (r < 0) {
      if (errno == EINTR) continue;
      break;  // cannot happen with valid fds; leave rather than spin
    }
    if (r == 0) continue;
    if ((fds[0].revents & POLLIN) != 0) {
      const int c = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
      if (c >= 0) {
        if (clients.size() < kMaxClients) {
          clients.push_back({c, {}});
        } else {
          (void)write_all(c, R"({"ok":false,"error":"too many ctl clients"})" "\n");
          ::close(c);
        }
      }
    }
    for (std::size_t i = fds.size() - 1; i >= 1; --i) {
      if ((fds[i].revents & (POLLIN | POLLHUP | POLLERR)) == 0) continue;
      Client& c = clients[i - 1];
      char tmp[4096];
      const ssize_t n = ::recv(c.fd, tmp, sizeof tmp, 0);
      bool drop = n <= 0 && !(n < 0 && errno == EINTR);
      if (n > 0) {
        c.buf.append(tmp, static_cast<std::size_t>(n));
        std::size_t nl;
        while (!drop && (nl = c.buf.find('\n')) != std::string::npos) {
          std::string line = c.buf.substr(0, nl);
          c.buf.erase(0, nl + 1);
          if (!line.empty() && line.back() == '\r') line.pop_back();
          if (line.empty()) continue;
          std::string reply;
          try {
            reply = handler_(line);
          } catch (const std::exception& e) {
            reply = json{{"ok", false}, {"error", std::string("internal error: ") + e.what()}}.dump();
          }
          if (!write_all(c.fd, reply + "\n")) drop = true;
        }
        if (c.buf.size() > kMaxLine) {
          (void)write_all(c.fd, R"({"ok":false,"error":"request line too long"})" "\n");
          drop = true;
        }
      }
      if (drop) {
        ::close(c.fd);
        clients.erase(clients.begin() + static_cast<std::ptrdiff_t>(i - 1));
      }
    }
  }
  for (auto& c : clients) ::close(c.fd);
}

bool ctl_request(const std::string& path, const std::string& request, std::string& reply, std::string& error,
                 std::chrono::milliseconds timeout) {
  sockaddr_un addr{};
  if (!make_addr(path, addr, error)) return false;
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) {
    error = sys_error("socket(AF_UNIX)");
    return false;
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    error = sys_error(("connect " + path + " (is ffsim running with this --ctl/--bus?)").c_str());
    return false;
  }
  if (!write_all(fd, request + "\n")) {
    error = sys_error("send");
    return false;
  }
  const auto until = std::chrono::steady_clock::now() + timeout;
  std::string buf;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - std::chrono::steady_clock::now()).count();
    if (left <= 0) {
      error = "no reply from " + path + " within " + std::to_string(timeout.count()) + " ms";
      return false;
    }
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(left));
    if (r < 0) {
      if (errno == EINTR) continue;
      error = sys_error("poll");
      return false;
    }
    if (r == 0) continue;
    char tmp[4096];
    const ssize_t n = ::recv(fd, tmp, sizeof tmp, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      error = sys_error("recv");
      return false;
    }
    if (n == 0) {
      error = "ffsim closed the ctl connection without a reply";
      return false;
    }
    buf.append(tmp, static_cast<std::size_t>(n));
    const auto nl = buf.find('\n');
    if (nl != std::string::npos) {
      reply = buf.substr(0, nl);
      return true;
    }
  }
}

std::string ctl_usage() {
  return "usage: ffsim ctl [--ctl PATH | --bus BUS] CMD ...\n"
         "  torque J NM [--until-speed DEG_S] [--for S]\n"
         "                                   external torque NM at joint J (1-based); let go on\n"
         "                                   simulated time once |dq| >= DEG_S or after S s\n"
         "  ramp J NM SECONDS                ramp joint J's external torque to NM\n"
         "  wrench FX FY FZ TX TY TZ         wrench at the flange, base frame (N, Nm)\n"
         "  hand --target X,Y,Z | --offset DX,DY,DZ [--stiffness N_per_m] [--damping N_s_per_m]\n"
         "       [--max-force N]             spring pulling the TCP towards a point (m)\n"
         "  wall --point X,Y,Z | --offset DX,DY,DZ --normal NX,NY,NZ [--stiffness N_per_m]\n"
         "       [--damping N_s_per_m]       a plane the flange cannot pass without a contact force\n"
         "                                   (offset: from the flange now; normal: to the free side)\n"
         "  wall off                         the wall gone\n"
         "  release                          all external forces off (the wall too)\n"
         "  ambient C                        ambient temperature (degC)\n"
         "  silent NODE on|off               the node stops answering entirely\n"
         "  emcy NODE CODE                   the node sends EMCY CODE (e.g. 0x2310) and faults\n"
         "  sdo-mute NODE on|off             the node ignores SDO requests\n"
         "  state                            true state as JSON\n"
         "  lockstep                         lockstep breaches so far (violations, by kind, the first)\n"
         "  truth-log start FILE | stop      log v1 of the truth (tau_ext{j}_Nm columns)\n";
}

bool ctl_args_to_json(const std::vector<std::string>& a, std::string& request, std::string& error) {
  auto fail = [&](const std::string& why) {
    error = why + "\n" + ctl_usage();
    return false;
  };
  if (a.empty()) return fail("ffsim ctl: missing command");
  const std::string& cmd = a[0];
  json j{{"cmd", cmd}};
  auto need = [&](std::size_t n) { return a.size() == n + 1; };
  auto number = [&](std::size_t i, const char* key) {
    double v = 0;
    if (!parse_number(a[i], v)) return false;
    j[key] = v;
    return true;
  };
  auto integer = [&](std::size_t i, const char* key) {
    long v = 0;
    if (!parse_int(a[i], v)) return false;
    j[key] = v;
    return true;
  };
  auto onoff = [&](std::size_t i) {
    if (a[i] != "on" && a[i] != "off") return false;
    j["on"] = a[i] == "on";
    return true;
  };
  if (cmd == "torque") {
    if (a.size() < 3 || !integer(1, "joint") || !number(2, "Nm")) return fail("ffsim ctl torque: expected J NM");
    for (std::size_t i = 3; i < a.size(); i += 2) {
      const char* key = a[i] == "--until-speed" ? "until_speed_deg_s" : a[i] == "--for" ? "for_s" : nullptr;
      if (key == nullptr) return fail("ffsim ctl torque: unknown option '" + a[i] + "'");
      if (i + 1 >= a.size() || !number(i + 1, key)) return fail("ffsim ctl torque: " + a[i] + " needs a number");
    }
  } else if (cmd == "ramp") {
    if (!need(3) || !integer(1, "joint") || !number(2, "Nm") || !number(3, "seconds")) return fail("ffsim ctl ramp: expected J NM SECONDS");
  } else if (cmd == "wrench") {
    if (!need(6)) return fail("ffsim ctl wrench: expected FX FY FZ TX TY TZ");
    json F = json::array(), T = json::array();
    for (std::size_t i = 1; i <= 6; ++i) {
      double v = 0;
      if (!parse_number(a[i], v)) return fail("ffsim ctl wrench: '" + a[i] + "' is not a number");
      (i <= 3 ? F : T).push_back(v);
    }
    j["F"] = F;
    j["T"] = T;
  } else if (cmd == "hand") {
    for (std::size_t i = 1; i < a.size(); i += 2) {
      if (i + 1 >= a.size()) return fail("ffsim ctl hand: " + a[i] + " needs a value");
      const std::string& k = a[i];
      if (k == "--target" || k == "--offset") {
        json v;
        if (!parse_vec3(a[i + 1], v)) return fail("ffsim ctl hand: " + k + " expects X,Y,Z in metres");
        j[k.substr(2)] = v;
      } else if (k == "--stiffness" || k == "--damping" || k == "--max-force") {
        if (!number(i + 1, k == "--stiffness" ? "stiffness" : k == "--damping" ? "damping" : "max_force"))
          return fail("ffsim ctl hand: " + k + " expects a number");
      } else {
        return fail("ffsim ctl hand: unknown option '" + k + "'");
      }
    }
    if (j.contains("target") == j.contains("offset")) return fail("ffsim ctl hand: give exactly one of --target or --offset");
  } else if (cmd == "wall") {
    if (a.size() == 2 && a[1] == "off") {
      j["off"] = true;
    } else {
      for (std::size_t i = 1; i < a.size(); i += 2) {
        if (i + 1 >= a.size()) return fail("ffsim ctl wall: " + a[i] + " needs a value");
        const std::string& k = a[i];
        if (k == "--point" || k == "--offset" || k == "--normal") {
          json v;
          if (!parse_vec3(a[i + 1], v)) return fail("ffsim ctl wall: " + k + " expects X,Y,Z");
          j[k.substr(2)] = v;
        } else if (k == "--stiffness" || k == "--damping") {
          if (!number(i + 1, k.substr(2).c_str())) return fail("ffsim ctl wall: " + k + " expects a number");
        } else {
          return fail("ffsim ctl wall: unknown option '" + k + "'");
        }
      }
      if (j.contains("point") == j.contains("offset") || !j.contains("normal"))
        return fail("ffsim ctl wall: give --normal and exactly one of --point or --offset (or: wall off)");
    }
  } else if (cmd == "release" || cmd == "state" || cmd == "lockstep") {
    if (!need(0)) return fail("ffsim ctl " + cmd + ": takes no arguments");
  } else if (cmd == "ambient") {
    if (!need(1) || !number(1, "C")) return fail("ffsim ctl ambient: expected C");
  } else if (cmd == "silent" || cmd == "sdo-mute") {
    if (!need(2) || !integer(1, "node") || !onoff(2)) return fail("ffsim ctl " + cmd + ": expected NODE on|off");
  } else if (cmd == "emcy") {
    if (!need(2) || !integer(1, "node") || !integer(2, "code")) return fail("ffsim ctl emcy: expected NODE CODE");
  } else if (cmd == "truth-log") {
    if (a.size() == 3 && a[1] == "start") {
      j["action"] = "start";
      std::error_code ec;
      const auto abs = std::filesystem::absolute(a[2], ec);  // ffsim runs elsewhere
      j["file"] = ec ? a[2] : abs.string();
    } else if (a.size() == 2 && a[1] == "stop") {
      j["action"] = "stop";
    } else {
      return fail("ffsim ctl truth-log: expected start FILE or stop");
    }
  } else {
    return fail("ffsim ctl: unknown command '" + cmd + "'");
  }
  request = j.dump();
  return true;
}

}  // namespace ff::ffsim
