// The teaching benchmark (issue 10 item 6): forcefreed and ffsim as processes, as an operator
// runs them, on the demo plant (config/plants/demo.yaml) with the true friction scaled per
// joint (truth friction_scale, generated plant files), against the shipped robot file
// config/robots/industrial-6kg-1400mm.yaml. The hand is ffsim's external joint torque
// (`ffsim ctl torque/ramp`), locks are `ffctl lock`, teach is `ffctl teach` (the enabling
// keepalive), and every figure is computed from ffsim's truth log (simulation truth at each
// plant step, on simulated time).
//
//   build/bench/bench_teach [--short] [--cases LIST] [--joints 1,2,..] [--only LIST] [--strict]
//     --cases    nominal,-15,-10,+10,+15,k1.0,off   (default all; friction scale and k)
//     --only     drag,flap,fall,limit,start         (default all)
//     --short    nominal friction, k 0.9, joints 1 and 2, pose 1: the CTest version. Exit 1 if a
//                figure is missing or an invariant fails (see `check` lines): hold does not
//                move, no drift at rest at nominal friction, no lockstep violation counted.
//     --assert-targets  also fail on the targets of issue 10 item 7 (CTest runs --short with it)
//     --strict   run ffsim with --strict-lockstep: a trial with a lockstep violation fails
//
// Cases: friction scale s (true fc, fv, fb, ft = s x the model's) with k = 0.9; at s = 1 also
// k = 1.0 and "off" = friction compensation off. There is no pendant setting for "off" (k must
// be in (0, 1]), so "off" runs the daemon on a generated copy of the robot file whose friction
// sets are all zero (no Coulomb, viscous or dither term; gravity, limits and damping unchanged).
//
// Figures, one line each, `NAME jN|poseN: VALUE [case]`:
//   drag_ratio jN          the other joints locked, an external torque on jN ramped from 0 to
//                          1.5 x its true Coulomb torque over 75 s until jN has moved 0.5 deg
//                          (2 %/s: a faster ramp reads higher, 20 %/s about +0.015 on J2);
//                          the torque at its breakaway (the last row within 0.01 deg of its
//                          start) / true Coulomb torque (fc x Kt x s at 40 degC)
//   lurch_peak_deg_s jN    peak |dq| of jN in the 0.5 s after that breakaway
//   flap_stop_s jN         a torque of 1.3 x Coulomb drives jN (others locked) until |dq| >= 27
//                          deg/s (at most 3 s), then the hand lets go: the time until |dq| stays
//                          below 0.5 deg/s; reversals = sign changes of dq above 0.5 deg/s after
//   lock_dev_deg jN        during that drag, the largest deviation of a locked joint
//   fall_drift_deg poseN   10 s of teach with no hand at five poses: the largest joint drift
//   limit_overshoot_deg jN jN 20 deg inside its upper limit, others locked, 2 x Coulomb pushing
//                          towards it for 4 s: max q - q_max (negative: stopped before it)
//   recovered jN           after that push (fault or not) reset/hold/teach and a push back bring
//                          jN inside its range without a restart, AND the same from a start 3 deg
//                          beyond the upper limit
// Plus `lockstep_violations` per trial group (ffsim's count, emulator.hpp "Strict lockstep").
// Table V of paper 000 and today's figures: README "Teaching quality".
//
// Not Google Benchmark: a long wall-clock run (about 4 min per case). Runs ffsim SCHED_FIFO 70
// and forcefreed SCHED_FIFO 80 when root (else --no-rt), fault budgets relaxed like tests/hil.
// The flap hand lets go inside ffsim, on simulated time (`ffsim ctl torque J NM --until-speed
// 27 --for 3`), so machine load cannot change where it lets go; the figures are computed on
// simulated time from the truth log.
#include "config/plant_loader.hpp"
#include "log/log_v1.hpp"
#include "process.hpp"

#include <nlohmann/json.hpp>

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace std::chrono_literals;
using json = nlohmann::json;
using ff::hil::Process;
using ff::hil::RunResult;

const std::string kSrc = FF_SOURCE_DIR;
constexpr double kDeg = 180.0 / M_PI;

struct Case {
  std::string name;      // nominal, -15, ..., k1.0, off
  double scale = 1.0;    // true friction / model friction
  double k = 0.9;
  bool comp_off = false;
  std::string label() const {
    char b[96];
    std::snprintf(b, sizeof b, "[friction %+.0f%%, %s]", (scale - 1.0) * 100.0,
                  comp_off ? "compensation off" : (k == 1.0 ? "k 1.0" : "k 0.9"));
    return b;
  }
};

std::string read_text(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}
void write_text(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

// demo.yaml with friction_scale on every truth joint and an absolute robot_file.
std::string plant_file(const std::string& dir, double scale) {
  std::string t = read_text(kSrc + "/config/plants/demo.yaml");
  t = std::regex_replace(t, std::regex("robot_file: \\.\\./robots/"), "robot_file: " + kSrc + "/config/robots/");
  char s[32];
  std::snprintf(s, sizeof s, "%.4f", scale);
  t = std::regex_replace(t, std::regex("- \\{name: (J[0-9]),"), std::string("- {name: $1, friction_scale: ") + s + ",");
  const std::string path = dir + "/plant-" + s + ".yaml";
  write_text(path, t);
  return path;
}

// The shipped robot file with every friction set zero (compensation off).
std::string robot_without_friction(const std::string& dir) {
  std::string t = read_text(kSrc + "/config/robots/industrial-6kg-1400mm.yaml");
  t = std::regex_replace(t, std::regex("fc: [-0-9.e]+, fv: [-0-9.e]+, fb: [-0-9.e]+, ft: [-0-9.e]+"), "fc: 0, fv: 0, fb: 0, ft: 0");
  const std::string path = dir + "/robot-no-friction.yaml";
  write_text(path, t);
  return path;
}

struct Truth {
  std::vector<double> fc_Nm, q_min, q_max;  // true Coulomb torque at 40 degC, limits [rad]
};

Truth truth_of(const std::string& plant) {
  const auto r = ff::config::load_plant_file(plant);
  if (!r.plant) throw std::runtime_error("plant " + plant + " does not load");
  Truth t;
  for (const auto& j : r.plant->truth.joints) {
    double fc = j.friction.sets.empty() ? 0.0 : j.friction.sets.front().fc;
    if (j.friction.effort_unit == ff::model::EffortUnit::current_A) fc *= j.kt_joint_Nm_per_A;
    t.fc_Nm.push_back(fc);
    t.q_min.push_back(j.pos_min_rad);
    t.q_max.push_back(j.pos_max_rad);
  }
  return t;
}

std::string fmt(double v, int prec = 3) {
  if (!std::isfinite(v)) return "nan";
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", prec, v);
  return b;
}

// One ffsim + forcefreed pair on a private sim bus in a temporary directory.
class Rig {
 public:
  Rig(const std::string& plant, const std::string& robot, const std::vector<double>& initial_deg, bool strict) {
    bus_ = "sim:bteach-" + std::to_string(::getpid()) + "-" + std::to_string(serial()++);
    std::vector<std::string> sim;
    if (::geteuid() == 0) sim = {"/usr/bin/chrt", "-f", "70"};
    sim.insert(sim.end(), {FFSIM_EXE, "--plant", plant, "--bus", bus_, "--ctl", dir_.path() + "/ffsim.sock", "--watchdog-ms", "200"});
    if (strict) sim.push_back("--strict-lockstep");
    if (!initial_deg.empty()) {
      std::string q;
      for (double d : initial_deg) q += (q.empty() ? "" : ",") + fmt(d, 4);
      sim.insert(sim.end(), {"--initial-deg", q});
    }
    ffsim_ = std::make_unique<Process>(sim);
    if (!ffsim_->wait_for("ffsim: ready")) throw std::runtime_error("ffsim did not start: " + ffsim_->output());
    std::vector<std::string> d = {FORCEFREED_EXE, "--config", robot, "--bus", bus_, "--socket", dir_.path() + "/pendant.sock",
                                  "--log-dir", dir_.path() + "/logs", "--max-missed", "200", "--overrun-budget", "1000"};
    if (::geteuid() != 0) d.push_back("--no-rt");
    daemon_ = std::make_unique<Process>(d);
    if (!daemon_->wait_for("forcefreed: ready")) throw std::runtime_error("forcefreed did not start: " + daemon_->output());
  }
  ~Rig() {
    teach_stop();
    daemon_->stop();
    ffsim_->stop();
  }
  RunResult ffctl(std::vector<std::string> a) {
    a.insert(a.begin(), {FFCTL_EXE, "--socket", dir_.path() + "/pendant.sock"});
    return ff::hil::run(a);
  }
  RunResult sim(std::vector<std::string> a) {
    a.insert(a.begin(), {FFSIM_EXE, "ctl", "--ctl", dir_.path() + "/ffsim.sock"});
    return ff::hil::run(a);
  }
  json status() { return json::parse(ffctl({"--json", "status"}).out, nullptr, false); }
  std::string mode() {
    const json s = status();
    return s.is_object() ? s.value("mode", "?") : "?";
  }
  json sim_state() { return json::parse(sim({"state"}).out, nullptr, false); }
  // The mode, and in fault the latched causes ("fault: speed_limit,..").
  std::string mode_detail() {
    const json s = status();
    if (!s.is_object()) return "?";
    std::string m = s.value("mode", "?");
    if (m == "fault" && s.contains("fault_latched")) {
      std::string c;
      for (const auto& x : s["fault_latched"]) c += (c.empty() ? "" : ",") + (x.is_string() ? x.get<std::string>() : x.dump());
      m += ": " + c;
    }
    return m;
  }
  bool wait_mode(const std::string& m, std::chrono::milliseconds timeout = 5s) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      if (mode() == m) return true;
      std::this_thread::sleep_for(20ms);
    }
    return false;
  }
  bool hold() {
    if (ffctl({"mode", "hold"}).rc != 0) return false;
    if (!wait_mode("hold", 15s)) return false;
    std::this_thread::sleep_for(300ms);
    return true;
  }
  // ffctl teach holds the enabling keepalive; on a loaded host its start can take seconds,
  // so wait long and try once more.
  bool teach_start() {
    for (int attempt = 0; attempt < 2; ++attempt) {
      teach_stop();
      teach_ = std::make_unique<Process>(std::vector<std::string>{FFCTL_EXE, "--socket", dir_.path() + "/pendant.sock", "teach"});
      if (wait_mode("teach", 15s)) return true;
    }
    return false;
  }
  void teach_stop() {
    if (!teach_) return;
    ::kill(teach_->pid(), SIGINT);
    teach_->stop();
    teach_.reset();
  }
  bool lock(int j, bool on) { return ffctl({on ? "lock" : "unlock", std::to_string(j)}).rc == 0; }
  void torque(int j, double nm) { (void)sim({"torque", std::to_string(j), fmt(nm, 4)}); }
  // A push that ffsim itself lets go of on simulated time (|dq| >= until_deg_s or after for_s).
  void push_until(int j, double nm, double until_deg_s, double for_s) {
    (void)sim({"torque", std::to_string(j), fmt(nm, 4), "--until-speed", fmt(until_deg_s, 3), "--for", fmt(for_s, 3)});
  }
  // Waits (wall clock at most `timeout`) until ffsim has let go of joint j's push.
  bool wait_let_go(int j, std::chrono::seconds timeout) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      const json s = sim_state();
      if (s.is_object() && s.contains("let_go") && !s["let_go"][static_cast<std::size_t>(j - 1)].value("armed", true)) return true;
      std::this_thread::sleep_for(20ms);
    }
    return false;
  }
  void truth_start(const std::string& name) {
    log_path_ = dir_.path() + "/" + name + ".csv";
    (void)sim({"truth-log", "start", log_path_});
  }
  ff::log::Log truth_stop() {
    (void)sim({"truth-log", "stop"});
    return ff::log::read_log_v1(log_path_);
  }
  // Sim-time position and speed of joint j (1-based) now.
  bool joint(int j, double& t_s, double& q, double& dq) {
    const json s = sim_state();
    if (!s.is_object() || !s.value("ok", false)) return false;
    t_s = s["t_s"].get<double>();
    q = s["q_rad"][static_cast<std::size_t>(j - 1)].get<double>();
    dq = s["dq_rad_s"][static_cast<std::size_t>(j - 1)].get<double>();
    return true;
  }
  // Waits for `seconds` of simulated time (polls ffsim).
  void sim_sleep(double seconds) {
    double t0 = 0, q = 0, dq = 0, t = 0;
    if (!joint(1, t0, q, dq)) return;
    const auto wall_limit = std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 20000) + 5000);
    do {
      std::this_thread::sleep_for(20ms);
      if (!joint(1, t, q, dq)) return;
    } while (t - t0 < seconds && std::chrono::steady_clock::now() < wall_limit);
  }
  std::uint64_t lockstep_violations() {
    const json j = json::parse(sim({"lockstep"}).out, nullptr, false);
    return j.is_object() ? j.value("violations", std::uint64_t{0}) : 0;
  }
  std::string lockstep_first() {
    const json j = json::parse(sim({"lockstep"}).out, nullptr, false);
    return j.is_object() ? j.value("first", std::string()) : "ffsim gone";
  }
  bool ffsim_running() { return ffsim_->running(); }

 private:
  static int& serial() {
    static int s = 0;
    return s;
  }
  ff::hil::TempDir dir_;
  std::string bus_, log_path_;
  std::unique_ptr<Process> ffsim_, daemon_, teach_;
};

struct Bench {
  std::vector<Case> cases;
  std::vector<int> joints{1, 2, 3, 4, 5, 6};
  std::vector<int> poses{1, 2, 3, 4, 5};
  std::set<std::string> only{"drag", "flap", "fall", "limit", "start"};
  bool short_run = false, strict = false, assert_targets = false;
  ff::hil::TempDir dir;
  std::string robot_off;
  int missing = 0, failed_checks = 0, target_misses = 0;

  void figure(const std::string& name, const std::string& who, const std::string& value, const Case& c, const std::string& note = "") {
    std::printf("%s %s: %s %s%s%s\n", name.c_str(), who.c_str(), value.c_str(), c.label().c_str(), note.empty() ? "" : " ", note.c_str());
    std::fflush(stdout);
    if (value == "nan" || value == "missing") ++missing;
    std::string cell = value;
    if (note.find("moved with no hand") != std::string::npos) cell += " (no hand)";
    if (note.find("mode fault") != std::string::npos) cell += " F";
    auto& rows = tables[name];
    if (std::find(rows.order.begin(), rows.order.end(), who) == rows.order.end()) rows.order.push_back(who);
    rows.cells[who][c.name] = cell;
  }
  // Every figure again as markdown tables (the README's layout): one per figure name, a row
  // per joint or pose, a column per case; F = the trial ended in fault.
  void print_tables() const {
    for (const char* name : {"drag_ratio", "lurch_peak_deg_s", "flap_stop_s", "lock_dev_deg", "fall_drift_deg",
                             "limit_overshoot_deg", "recovered"}) {
      const auto it = tables.find(name);
      if (it == tables.end()) continue;
      std::printf("\n| %s |", name);
      for (const Case& c : cases) std::printf(" %s |", c.name.c_str());
      std::printf("\n|---|");
      for (std::size_t i = 0; i < cases.size(); ++i) std::printf("---|");
      std::printf("\n");
      for (const std::string& who : it->second.order) {
        std::printf("| %s |", who.c_str());
        const auto& row = it->second.cells.at(who);
        for (const Case& c : cases) {
          const auto cell = row.find(c.name);
          std::printf(" %s |", cell == row.end() ? "" : cell->second.c_str());
        }
        std::printf("\n");
      }
    }
  }
  struct Table {
    std::vector<std::string> order;
    std::map<std::string, std::map<std::string, std::string>> cells;
  };
  std::map<std::string, Table> tables;
  void check(bool ok, const std::string& what) {
    std::printf("check %s: %s\n", what.c_str(), ok ? "ok" : "FAILED");
    std::fflush(stdout);
    if (!ok) ++failed_checks;
  }
  void target(bool met, const std::string& what) {
    std::printf("target %s: %s\n", what.c_str(), met ? "met" : "missed");
    if (!met) ++target_misses;
  }

  std::unique_ptr<Rig> rig(const Case& c, const std::string& plant, const std::vector<double>& q0 = {}) {
    auto r = std::make_unique<Rig>(plant, c.comp_off ? robot_off : kSrc + "/config/robots/industrial-6kg-1400mm.yaml", q0, strict);
    if (!c.comp_off && c.k != 0.9 && r->ffctl({"set", "k", fmt(c.k, 3)}).rc != 0) throw std::runtime_error("set k refused");
    return r;
  }
  void lockstep_line(Rig& r, const Case& c, const std::string& group) {
    const std::uint64_t v = r.lockstep_violations();
    std::printf("lockstep_violations %s: %llu %s%s\n", group.c_str(), static_cast<unsigned long long>(v), c.label().c_str(),
                v == 0 ? "" : (" first: " + r.lockstep_first()).c_str());
    if (short_run) check(v == 0 || !strict, "lockstep " + group);
  }

  // Teach with every joint but j locked.
  bool teach_alone(Rig& r, int j) {
    for (int i = 1; i <= 6; ++i)
      if (!r.lock(i, i != j)) return false;
    return r.teach_start();
  }
  void unlock_all(Rig& r) {
    for (int i = 1; i <= 6; ++i) (void)r.lock(i, false);
  }

  void drag(const Case& c, const std::string& plant, const Truth& tr) {
    auto r = rig(c, plant);
    if (!r->hold()) throw std::runtime_error("hold refused: " + r->mode());
    if (short_run) {
      // Hold does not move: a hand of 0.5 x Coulomb on the first joint for 1 s in hold.
      const int j = joints.front();
      r->truth_start("hold");
      r->torque(j, 0.5 * tr.fc_Nm[j - 1]);
      r->sim_sleep(1.0);
      r->torque(j, 0);
      const ff::log::Log l = r->truth_stop();
      double dev = 0;
      for (std::size_t k = 0; k < l.rows; ++k)
        for (int i = 0; i < 6; ++i) dev = std::max(dev, std::abs(l.q_rad[i][k] - l.q_rad[i][0]) * kDeg);
      std::printf("hold_dev_deg j%d: %s %s\n", j, fmt(dev).c_str(), c.label().c_str());
      check(l.rows > 500 && dev < 0.1, "hold does not move under 0.5 x Coulomb on j" + std::to_string(j) + " (< 0.1 deg)");
    }
    for (int j : joints) {
      const double fc = tr.fc_Nm[j - 1];
      if (!teach_alone(*r, j)) {
        figure("drag_ratio", "j" + std::to_string(j), "missing", c, "(teach refused: " + r->mode() + ")");
        continue;
      }
      r->truth_start("drag" + std::to_string(j));
      (void)r->sim({"ramp", std::to_string(j), fmt(1.5 * fc, 4), "75"});
      double t0 = 0, q0 = 0, dq = 0, t = 0, q = 0, t_moved = -1;
      (void)r->joint(j, t0, q0, dq);
      const auto wall = std::chrono::steady_clock::now() + 200s;
      while (std::chrono::steady_clock::now() < wall && r->joint(j, t, q, dq)) {
        if (t_moved < 0 && std::abs(q - q0) * kDeg > 0.5) t_moved = t;
        if ((t_moved >= 0 && t - t_moved > 0.7) || t - t0 > 76.0) break;
        std::this_thread::sleep_for(10ms);
      }
      r->torque(j, 0);
      r->sim_sleep(0.3);
      const std::string mode = r->mode_detail();
      r->teach_stop();
      const ff::log::Log l = r->truth_stop();
      // From the truth log: the first row 0.5 deg away from the start.
      const auto& qj = l.q_rad[j - 1];
      const auto& dqj = l.dq_rad_s[j - 1];
      const auto& tau = l.tau_ext_Nm[j - 1];
      std::size_t kb = l.rows;
      for (std::size_t k = 0; k < l.rows; ++k)
        if (std::abs(qj[k] - qj[0]) * kDeg > 0.5) {
          kb = k;
          break;
        }
      const std::string who = "j" + std::to_string(j);
      if (kb == l.rows) {
        figure("drag_ratio", who, "nan", c, "(did not move up to 1.5 x Coulomb; mode " + mode + ")");
        figure("lurch_peak_deg_s", who, "nan", c);
        continue;
      }
      // Breakaway: the last row still within 0.01 deg of the start before the 0.5 deg mark
      // (the ramp's rise while the inertia covers 0.5 deg is not drag; docs/teaching.md s. 4).
      std::size_t k0 = kb;
      while (k0 > 0 && std::abs(qj[k0] - qj[0]) * kDeg > 0.01) --k0;
      const double ratio = tau[k0] / fc;
      double peak = 0;
      for (std::size_t k = kb; k < l.rows && l.t_s[k] <= l.t_s[kb] + 0.5; ++k) peak = std::max(peak, std::abs(dqj[k]) * kDeg);
      figure("drag_ratio", who, fmt(ratio), c,
             "(" + fmt(tau[k0], 2) + " Nm of " + fmt(fc, 2) + (ratio < 0.02 ? ": moved with no hand" : "") + ", mode " + mode + ")");
      figure("lurch_peak_deg_s", who, fmt(peak, 1), c);
      if (c.name == "nominal") target(ratio <= 0.20, "drag_ratio " + who + " <= 0.20 at nominal");
      if (c.name == "+15") target(ratio <= 0.30, "drag_ratio " + who + " <= 0.30 at +15 %");
      target(peak <= 33.0, "lurch_peak " + who + " <= 33 deg/s " + c.label());
      if (r->mode() == "fault") {
        (void)r->ffctl({"reset"});
        (void)r->wait_mode("disabled");
      }
      unlock_all(*r);
      if (r->mode() != "hold" && !r->hold()) throw std::runtime_error("cannot return to hold after drag j" + std::to_string(j));
    }
    lockstep_line(*r, c, "drag");
  }

  void flap(const Case& c, const std::string& plant, const Truth& tr) {
    auto r = rig(c, plant);
    if (!r->hold()) throw std::runtime_error("hold refused: " + r->mode());
    for (int j : joints) {
      const std::string who = "j" + std::to_string(j);
      const double fc = tr.fc_Nm[j - 1];
      if (!teach_alone(*r, j)) {
        figure("flap_stop_s", who, "missing", c, "(teach refused: " + r->mode() + ")");
        figure("lock_dev_deg", who, "missing", c);
        continue;
      }
      r->truth_start("flap" + std::to_string(j));
      r->push_until(j, 1.3 * fc, 27.0, 3.0);  // ffsim lets go on simulated time
      if (!r->wait_let_go(j, 60s)) r->torque(j, 0);
      r->sim_sleep(4.0);
      const std::string mode = r->mode_detail();
      r->teach_stop();
      const ff::log::Log l = r->truth_stop();
      const auto& dqj = l.dq_rad_s[j - 1];
      const auto& tau = l.tau_ext_Nm[j - 1];
      std::size_t kr = 0;  // the first row after the hand let go
      for (std::size_t k = 0; k < l.rows; ++k)
        if (tau[k] != 0.0) kr = k + 1;
      if (kr == 0 || kr >= l.rows) {
        figure("flap_stop_s", who, "missing", c, "(no release in the log)");
        continue;
      }
      const double v_rel = std::abs(dqj[kr]) * kDeg;
      double v_drag = 0;  // fastest while the hand pushed
      for (std::size_t k = 0; k < kr; ++k) v_drag = std::max(v_drag, std::abs(dqj[k]) * kDeg);
      std::size_t last_moving = kr;
      int reversals = 0, sign = 0;
      for (std::size_t k = kr; k < l.rows; ++k) {
        const double v = dqj[k] * kDeg;
        if (std::abs(v) >= 0.5) {
          last_moving = k;
          const int s = v > 0 ? 1 : -1;
          if (sign != 0 && s != sign) ++reversals;
          sign = s;
        }
      }
      const bool still = l.t_s.back() - l.t_s[last_moving] < 0.2;  // moving until the end of the log
      const double stop_s = l.t_s[last_moving] - l.t_s[kr];
      double dev = 0;
      for (int i = 0; i < 6; ++i) {
        if (i == j - 1) continue;
        for (std::size_t k = 0; k < l.rows; ++k) dev = std::max(dev, std::abs(l.q_rad[i][k] - l.q_rad[i][0]) * kDeg);
      }
      figure("flap_stop_s", who, still ? "nan" : fmt(stop_s), c,
"(release at " + fmt(v_rel, 1) + " deg/s, pushed to " + fmt(v_drag, 1) + " deg/s, reversals " + std::to_string(reversals) + (still ? ", still moving after 4 s" : "") +
                 ", mode " + mode + ")");
      figure("lock_dev_deg", who, fmt(dev), c, "(dragged at up to " + fmt(v_drag, 1) + " deg/s)");
      if (c.name == "-15") target(!still && stop_s <= 0.5 && reversals == 0, "flap_stop " + who + " <= 0.5 s without reversal at -15 %");
      target(dev <= 0.2, "lock_dev " + who + " <= 0.2 deg " + c.label());
      if (r->mode() == "fault") {
        (void)r->ffctl({"reset"});
        (void)r->wait_mode("disabled");
      }
      unlock_all(*r);
      if (r->mode() != "hold" && !r->hold()) throw std::runtime_error("cannot return to hold after flap j" + std::to_string(j));
    }
    lockstep_line(*r, c, "flap");
  }

  void fall(const Case& c, const std::string& plant) {
    static const double kPoses[5][6] = {{0, 0, 0, 0, 0, 0},
                                        {30, 30, -30, 45, 30, 90},
                                        {-60, 60, -90, -90, -45, -180},
                                        {90, -30, 30, 120, 60, 45},
                                        {-120, 100, -150, -30, -90, 270}};
    for (int p : poses) {
      const std::string who = "pose" + std::to_string(p);
      auto r = rig(c, plant, std::vector<double>(kPoses[p - 1], kPoses[p - 1] + 6));
      if (!r->hold()) {
        figure("fall_drift_deg", who, "missing", c, "(hold refused: " + r->mode_detail() + ")");
        continue;
      }
      // The gravity probe (daemon/gravity_check.hpp) moves the arm 1 deg before the first teach
      // of an enable; it is a deliberate motion, not a fall: a first teach runs it, then hold.
      if (!r->teach_start()) {
        figure("fall_drift_deg", who, "missing", c, "(teach refused: " + r->mode_detail() + ")");
        continue;
      }
      r->teach_stop();
      if (!r->wait_mode("hold", 15s)) {
        figure("fall_drift_deg", who, "missing", c, "(no hold after the probe: " + r->mode_detail() + ")");
        continue;
      }
      r->truth_start("fall" + std::to_string(p));  // from hold: the entry into teach counts too
      if (!r->teach_start()) {
        (void)r->truth_stop();
        figure("fall_drift_deg", who, "missing", c, "(teach refused: " + r->mode_detail() + ")");
        continue;
      }
      r->sim_sleep(10.0);
      const std::string mode = r->mode_detail();
      r->teach_stop();
      const ff::log::Log l = r->truth_stop();
      double drift = 0;
      int worst = 0;
      for (int i = 0; i < 6; ++i)
        for (std::size_t k = 0; k < l.rows; ++k) {
          const double d = std::abs(l.q_rad[i][k] - l.q_rad[i][0]) * kDeg;
          if (d > drift) {
            drift = d;
            worst = i + 1;
          }
        }
      const double span = l.rows > 1 ? l.t_s.back() - l.t_s.front() : 0;
      figure("fall_drift_deg", who, l.rows > 1 ? fmt(drift) : "missing", c,
             "(worst J" + std::to_string(worst) + ", " + fmt(span, 1) + " s of teach, mode " + mode + ")");
      target(drift < 0.2, "fall_drift " + who + " < 0.2 deg " + c.label());
      if (short_run && c.name == "nominal") check(span > 9.0 && drift < 1.0, "no drift at rest at nominal friction, " + who + " (< 1 deg in 10 s)");
      lockstep_line(*r, c, "fall " + who);
    }
  }

  // Pushes joint j back below its upper limit in teach; true if it gets inside.
  bool push_back(Rig& r, int j, const Truth& tr, std::string& how) {
    const std::string m = r.mode();
    if (m == "fault") {
      const RunResult rs = r.ffctl({"reset"});
      how += "reset rc " + std::to_string(rs.rc) + (rs.rc != 0 ? " (" + r.mode_detail() + ")" : "") + "; ";
      if (rs.rc != 0 || !r.wait_mode("disabled")) return false;
    }
    if (r.mode() != "hold" && r.mode() != "teach") {
      if (!r.hold()) {
        how += "hold refused (" + r.mode() + "); ";
        return false;
      }
    }
    if (r.mode() != "teach" && !teach_alone(r, j)) {
      how += "teach refused (" + r.mode() + "); ";
      return false;
    }
    r.torque(j, -1.5 * tr.fc_Nm[j - 1]);
    double t0 = 0, q = 0, dq = 0, t = 0;
    (void)r.joint(j, t0, q, dq);
    const auto wall = std::chrono::steady_clock::now() + 30s;
    while (std::chrono::steady_clock::now() < wall && r.joint(j, t, q, dq) && t - t0 < 4.0) {
      if (q < tr.q_max[j - 1] - 1.0 / kDeg) break;
      std::this_thread::sleep_for(10ms);
    }
    r.torque(j, 0);
    const bool inside = q < tr.q_max[j - 1] && r.mode() == "teach";
    how += inside ? "back inside in teach" : "not back inside (mode " + r.mode_detail() + ", q " + fmt(q * kDeg, 1) + " deg)";
    r.teach_stop();
    return inside;
  }

  void limit(const Case& c, const std::string& plant, const Truth& tr) {
    for (int j : joints) {
      const std::string who = "j" + std::to_string(j);
      std::vector<double> q0(6, 0.0);
      q0[j - 1] = tr.q_max[j - 1] * kDeg - 20.0;
      bool rec_push = false, rec_start = true;
      std::string how_push, how_start;
      if (only.count("limit")) {
        auto r = rig(c, plant, q0);
        if (!r->hold() || !teach_alone(*r, j)) {
          figure("limit_overshoot_deg", who, "missing", c, "(hold/teach refused: " + r->mode() + ")");
        } else {
          r->truth_start("limit" + std::to_string(j));
          r->push_until(j, 2.0 * tr.fc_Nm[j - 1], 1e6, 4.0);  // 4 s of simulated time
          if (!r->wait_let_go(j, 120s)) r->torque(j, 0);
          const std::string mode = r->mode_detail();
          const ff::log::Log l = r->truth_stop();
          double qmax = -1e9, vmax = 0;
          for (std::size_t k = 0; k < l.rows; ++k) {
            qmax = std::max(qmax, l.q_rad[j - 1][k]);
            vmax = std::max(vmax, std::abs(l.dq_rad_s[j - 1][k]) * kDeg);
          }
          const double over = (qmax - tr.q_max[j - 1]) * kDeg;
          figure("limit_overshoot_deg", who, l.rows ? fmt(over, 2) : "missing", c,
                 "(peak speed " + fmt(vmax, 1) + " deg/s, mode after " + mode + ")");
          target(over <= 0.5, "limit_overshoot " + who + " <= 0.5 deg " + c.label());
          rec_push = push_back(*r, j, tr, how_push);
          lockstep_line(*r, c, "limit " + who);
        }
      }
      if (only.count("start")) {
        q0[j - 1] = tr.q_max[j - 1] * kDeg + 3.0;
        auto r = rig(c, plant, q0);
        std::this_thread::sleep_for(500ms);
        const RunResult h = r->ffctl({"mode", "hold"});
        how_start = "hold rc " + std::to_string(h.rc) + " (" + r->mode_detail() + "); ";
        std::this_thread::sleep_for(300ms);
        rec_start = push_back(*r, j, tr, how_start);
      }
      if (only.count("limit") || only.count("start")) {
        const bool rec = (!only.count("limit") || rec_push) && (!only.count("start") || rec_start);
        figure("recovered", who, rec ? "yes" : "no", c,
               "(after the limit push: " + (only.count("limit") ? how_push : std::string("not run")) +
                   "; started 3 deg beyond q_max: " + (only.count("start") ? how_start : std::string("not run")) + ")");
        target(rec, "recovered " + who + " " + c.label());
      }
    }
  }

  int run() {
    robot_off = robot_without_friction(dir.path());
    for (const Case& c : cases) {
      const std::string plant = plant_file(dir.path(), c.scale);
      const Truth tr = truth_of(plant);
      std::printf("# case %s: plant %s, true Coulomb torque [Nm]:", c.label().c_str(), plant.c_str());
      for (double f : tr.fc_Nm) std::printf(" %.2f", f);
      std::printf("\n");
      std::fflush(stdout);
      try {
        if (only.count("drag")) drag(c, plant, tr);
        if (only.count("flap")) flap(c, plant, tr);
        if (only.count("fall")) fall(c, plant);
        if (only.count("limit") || only.count("start")) limit(c, plant, tr);
      } catch (const std::exception& e) {
        std::printf("error %s: %s\n", c.label().c_str(), e.what());
        ++missing;
      }
    }
    print_tables();
    std::printf("summary: %d figures missing, %d checks failed, %d targets missed\n", missing, failed_checks, target_misses);
    if (short_run && (missing > 0 || failed_checks > 0)) return 1;
    if (assert_targets && target_misses > 0) return 1;
    return 0;
  }
};

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string w; std::getline(ss, w, ',');)
    if (!w.empty()) out.push_back(w);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  Bench b;
  const std::map<std::string, Case> all = {{"nominal", {"nominal", 1.0, 0.9, false}}, {"-15", {"-15", 0.85, 0.9, false}},
                                           {"-10", {"-10", 0.90, 0.9, false}},        {"+10", {"+10", 1.10, 0.9, false}},
                                           {"+15", {"+15", 1.15, 0.9, false}},        {"k1.0", {"k1.0", 1.0, 1.0, false}},
                                           {"off", {"off", 1.0, 0.9, true}}};
  std::vector<std::string> names = {"nominal", "-15", "-10", "+10", "+15", "k1.0", "off"};
  std::vector<int> joints;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_teach: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--short") {
      b.short_run = true;
    } else if (a == "--strict") {
      b.strict = true;
    } else if (a == "--assert-targets") {
      b.assert_targets = true;
    } else if (a == "--cases") {
      names = split(value());
    } else if (a == "--joints") {
      for (const auto& w : split(value())) joints.push_back(std::atoi(w.c_str()));
    } else if (a == "--only") {
      const auto w = split(value());
      b.only = std::set<std::string>(w.begin(), w.end());
    } else {
      std::fprintf(stderr,
                   "usage: bench_teach [--short] [--strict] [--assert-targets] [--cases nominal,-15,-10,+10,+15,k1.0,off]\n"
                   "                   [--joints 1,2,..] [--only drag,flap,fall,limit,start]\n");
      return a == "--help" ? 0 : 2;
    }
  }
  if (b.short_run) {
    names = {"nominal"};
    if (joints.empty()) joints = {1, 2};
    b.poses = {1};
  }
  if (!joints.empty()) b.joints = joints;
  for (int j : b.joints)
    if (j < 1 || j > 6) {
      std::fprintf(stderr, "bench_teach: joint %d is not 1..6\n", j);
      return 2;
    }
  for (const auto& n : names) {
    const auto it = all.find(n);
    if (it == all.end()) {
      std::fprintf(stderr, "bench_teach: unknown case '%s'\n", n.c_str());
      return 2;
    }
    b.cases.push_back(it->second);
  }
  return b.run();
}
