#include "candump_log.hpp"

#include "drivers/canopen.hpp"

#include <algorithm>
#include <cstdlib>
#include <deque>
#include <fstream>
#include <sstream>

namespace ff::vmtest {
namespace co = ff::drivers::canopen;
namespace {

int hex_digit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// "181#27020000" / "12345678#00" / "123#R" / "123##1AABB"; false if malformed.
bool parse_frame(std::string_view s, can_frame& f) {
  const auto hash = s.find('#');
  if (hash == std::string_view::npos || hash == 0) return false;
  std::uint32_t id = 0;
  for (std::size_t i = 0; i < hash; ++i) {
    const int d = hex_digit(s[i]);
    if (d < 0) return false;
    id = id * 16 + static_cast<std::uint32_t>(d);
  }
  f = can_frame{};
  f.can_id = hash == 8 ? (id | CAN_EFF_FLAG) : id;
  std::string_view data = s.substr(hash + 1);
  if (!data.empty() && data[0] == 'R') {
    f.can_id |= CAN_RTR_FLAG;
    return true;
  }
  if (!data.empty() && data[0] == '#') data = data.substr(2);  // FD: "##<flags>", data follows
  if (data.size() % 2 != 0) return false;
  const std::size_t n = std::min<std::size_t>(data.size() / 2, CAN_MAX_DLEN);
  for (std::size_t i = 0; i < n; ++i) {
    const int hi = hex_digit(data[2 * i]), lo = hex_digit(data[2 * i + 1]);
    if (hi < 0 || lo < 0) return false;
    f.data[i] = static_cast<std::uint8_t>(hi * 16 + lo);
  }
  f.len = static_cast<std::uint8_t>(n);
  return true;
}

bool in(const Window& w, double t) { return t >= w.from_s && t <= w.to_s; }

std::string at(double t) {
  std::ostringstream o;
  o.precision(6);
  o << std::fixed << t;
  return o.str();
}

}  // namespace

CandumpLog parse_candump(std::string_view text) {
  CandumpLog log;
  std::size_t pos = 0;
  while (pos < text.size()) {
    auto nl = text.find('\n', pos);
    if (nl == std::string_view::npos) nl = text.size();
    const std::string_view line = text.substr(pos, nl - pos);
    pos = nl + 1;
    if (line.empty()) continue;
    if (line.starts_with("DROPCOUNT")) {
      // "DROPCOUNT: dropped 54 CAN frames on 'vcan0' socket (total drops 54)"
      const auto d = line.find("dropped ");
      if (d != std::string_view::npos) log.dropped += std::strtoull(std::string(line.substr(d + 8)).c_str(), nullptr, 10);
      continue;
    }
    LoggedFrame lf;
    const auto close = line.find(") ");
    const auto sp = close == std::string_view::npos ? std::string_view::npos : line.find(' ', close + 2);
    if (line[0] != '(' || sp == std::string_view::npos) {
      log.bad_lines.emplace_back(line);
      continue;
    }
    char* end = nullptr;
    const std::string stamp(line.substr(1, close - 1));
    lf.t_s = std::strtod(stamp.c_str(), &end);
    lf.iface = std::string(line.substr(close + 2, sp - close - 2));
    if (end == stamp.c_str() || !parse_frame(line.substr(sp + 1), lf.frame)) {
      log.bad_lines.emplace_back(line);
      continue;
    }
    log.frames.push_back(std::move(lf));
  }
  return log;
}

CandumpLog read_candump(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return parse_candump(s.str());
}

SyncReport check_sync(const CandumpLog& log, const std::string& iface, Window w, unsigned overflow) {
  SyncReport r;
  int prev_counter = -1;
  double prev_t = 0;
  for (const auto& f : log.frames) {
    if (f.iface != iface || !in(w, f.t_s) || co::classify(f.frame.can_id).kind != co::CobKind::Sync) continue;
    const int counter = f.frame.len >= 1 ? f.frame.data[0] : 0;
    if (r.syncs == 0) {
      r.first_s = f.t_s;
    } else {
      r.max_gap_s = std::max(r.max_gap_s, f.t_s - prev_t);
      const int expected = overflow == 0 || counter == 0 ? 0 : static_cast<int>(prev_counter % static_cast<int>(overflow)) + 1;
      if (counter != expected) {
        if (r.counter_breaks == 0)
          r.first_break = "SYNC counter " + std::to_string(counter) + " after " + std::to_string(prev_counter) + " at " + at(f.t_s);
        ++r.counter_breaks;
      }
    }
    prev_counter = counter;
    prev_t = f.t_s;
    r.last_s = f.t_s;
    ++r.syncs;
  }
  return r;
}

PdoReport check_pdos(const CandumpLog& log, const std::string& iface, const std::vector<int>& nodes, Window w) {
  PdoReport r;
  std::map<int, int> rpdos;                  // node -> RPDO1s since the last SYNC
  std::map<int, std::deque<std::size_t>> open;  // node -> indices of SYNCs not answered yet
  for (int n : nodes) {
    r.unanswered[n] = 0;
    r.max_lag[n] = 0;
  }
  std::size_t sync_index = 0;
  bool seen_sync = false;
  std::map<int, bool> tpdo_since_sync;  // node -> a TPDO1 after the latest SYNC
  for (const auto& f : log.frames) {
    // SYNCs and RPDOs inside the window; TPDO1 answers until the end of the log (a SYNC just
    // before the window's end may be answered after it).
    if (f.iface != iface || f.t_s < w.from_s) continue;
    const co::CobInfo c = co::classify(f.frame.can_id);
    if (f.t_s > w.to_s && !(c.kind == co::CobKind::Tpdo && c.pdo == 0)) continue;
    if (c.kind == co::CobKind::Sync) {
      if (seen_sync) {
        ++r.intervals;
        bool bad = false;
        for (int n : nodes) bad = bad || rpdos[n] != 1;
        if (bad) {
          if (r.rpdo_bad_intervals == 0) {
            r.first_problem = "RPDO1 counts before the SYNC at " + at(f.t_s) + ":";
            for (int n : nodes) r.first_problem += " node " + std::to_string(n) + " x" + std::to_string(rpdos[n]);
          }
          ++r.rpdo_bad_intervals;
        }
      }
      rpdos.clear();
      seen_sync = true;
      ++sync_index;
      ++r.syncs;
      for (int n : nodes) open[n].push_back(sync_index);
      tpdo_since_sync.clear();
    } else if (c.kind == co::CobKind::Rpdo && c.pdo == 0) {
      ++rpdos[c.node];
    } else if (c.kind == co::CobKind::Tpdo && c.pdo == 0) {
      tpdo_since_sync[c.node] = true;
      auto& q = open[c.node];
      if (!q.empty()) {
        // Answers come in order: this TPDO1 answers the oldest open SYNC.
        r.max_lag[c.node] = std::max(r.max_lag[c.node], sync_index - q.front());
        q.pop_front();
      }
    }
  }
  for (int n : nodes) {
    auto& q = open[n];
    // The last SYNC of the window may be answered after it: one open SYNC is not counted when
    // no TPDO1 of the node followed the last SYNC.
    if (!q.empty() && !tpdo_since_sync[n]) q.pop_back();
    r.unanswered[n] = q.size();
    if (!q.empty() && r.first_problem.empty())
      r.first_problem = "node " + std::to_string(n) + ": " + std::to_string(q.size()) + " SYNCs without its TPDO1";
  }
  return r;
}

HeartbeatReport check_heartbeat(const CandumpLog& log, int node, Window w) {
  HeartbeatReport r;
  double prev = 0;
  for (const auto& f : log.frames) {
    if (!in(w, f.t_s) || f.frame.can_id != co::heartbeat_id(static_cast<std::uint8_t>(node))) continue;
    const auto s = co::decode_heartbeat(f.frame);
    if (!s) continue;
    if (r.count > 0) r.max_gap_s = std::max(r.max_gap_s, f.t_s - prev);
    prev = f.t_s;
    ++r.count;
    const auto v = static_cast<std::uint8_t>(*s);
    if (r.states.empty() || r.states.back() != v) r.states.push_back(v);
  }
  return r;
}

std::vector<NmtCommandSeen> nmt_commands(const CandumpLog& log, Window w) {
  std::vector<NmtCommandSeen> out;
  for (const auto& f : log.frames) {
    if (!in(w, f.t_s) || co::classify(f.frame.can_id).kind != co::CobKind::Nmt || f.frame.len != 2) continue;
    out.push_back({f.t_s, f.iface, f.frame.data[0], f.frame.data[1]});
  }
  return out;
}

std::vector<EmcySeen> emcys(const CandumpLog& log, Window w) {
  std::vector<EmcySeen> out;
  for (const auto& f : log.frames) {
    const co::CobInfo c = co::classify(f.frame.can_id);
    if (!in(w, f.t_s) || c.kind != co::CobKind::Emcy) continue;
    const auto e = co::decode_emcy(f.frame);
    if (e) out.push_back({f.t_s, c.node, e->code, e->error_register});
  }
  return out;
}

double last_sync_s(const CandumpLog& log, const std::string& iface, Window w) {
  double t = 0;
  for (const auto& f : log.frames)
    if (f.iface == iface && in(w, f.t_s) && co::classify(f.frame.can_id).kind == co::CobKind::Sync) t = f.t_s;
  return t;
}

double first_id_s(const CandumpLog& log, const std::string& iface, canid_t id, Window w) {
  for (const auto& f : log.frames)
    if (f.iface == iface && in(w, f.t_s) && f.frame.can_id == id) return f.t_s;
  return 0;
}

}  // namespace ff::vmtest
