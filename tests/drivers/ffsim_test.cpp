// The master (in this process, as forcefreed builds it) against ffsim (the real binary, in a
// child process) on a private sim bus: start-up, lockstep dynamics compared with an in-process
// PlantSim run, silent drives, the drive-side watchdog, EMCY, SDO, the ctl interface and CLI.
#include <gtest/gtest.h>

#include <numbers>

#include <nlohmann/json.hpp>

#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>

#include "ffsim_rig.hpp"
#include "log/log_v1.hpp"
#include "model/plant.hpp"
#include "model/rnea.hpp"

using namespace ff;
using namespace std::chrono_literals;
using drivers::cia402::State;
using nlohmann::json;

namespace {

std::vector<drivers::MasterEvent> drain(drivers::Master& m) {
  std::vector<drivers::MasterEvent> ev;
  drivers::MasterEvent e;
  while (m.pop_event(e)) ev.push_back(e);
  return ev;
}

std::string run_cli(const std::string& args, int& rc) {
  const std::string cmd = fftest::ffsim_exe() + " " + args + " 2>&1";
  std::FILE* p = ::popen(cmd.c_str(), "r");
  if (p == nullptr) {
    rc = -1;
    return {};
  }
  std::string out;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int st = ::pclose(p);
  rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

// Cycles until every drive's TPDO1 is fresh and pred(drive index, actual) holds, at most n.
template <class P>
int cycle_until(fftest::FfsimRig& rig, drivers::Actuals& out, drivers::Targets& in, P pred, int n = 200) {
  for (int k = 1; k <= n; ++k) {
    (void)rig.cycle(out, in);
    bool all = true;
    for (std::size_t i = 0; i < rig.master().drive_count(); ++i)
      all = all && out.drive[i].freshness == drivers::Freshness::Fresh && pred(i, out.drive[i]);
    if (all) return k;
  }
  return -1;
}

TEST(Ffsim, all_six_drives_start_disabled_then_reach_operation_enabled_holding_gravity) {
  fftest::FfsimRig rig;
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  drivers::Actuals out{};
  drivers::Targets in{};
  ASSERT_GT(cycle_until(rig, out, in, [](std::size_t, const drivers::DriveActual& a) { return a.state == State::SwitchOnDisabled; }), 0);
  // Gravity feed-forward from the controller's model (= the truth in demo.yaml).
  std::string e;
  auto model = model::Model::build(rig.plant.model, &e);
  ASSERT_TRUE(model) << e;
  model::Workspace ws(*model);
  model::VecJ q0 = model::VecJ::Zero(6);
  rig.master().set_power(drivers::Power::enable);
  int enabled_at = -1;
  for (int k = 0; k < 300; ++k) {
    (void)rig.cycle(out, in, [&](const drivers::Actuals& a, drivers::Targets& t) {
      model::VecJ q(6);
      for (int j = 0; j < 6; ++j) q[j] = a.drive[static_cast<std::size_t>(j)].q_rad;
      model::gravity_torque(*model, ws, q);
      for (int j = 0; j < 6; ++j) t.drive[static_cast<std::size_t>(j)].tau_Nm = ws.tau[j];
    });
    bool all = true;
    for (std::size_t i = 0; i < 6; ++i) all = all && out.drive[i].state == State::OperationEnabled;
    if (all && enabled_at < 0) {
      enabled_at = k;
      for (int j = 0; j < 6; ++j) q0[j] = out.drive[static_cast<std::size_t>(j)].q_rad;
    }
    if (enabled_at >= 0 && k > enabled_at + 100) break;
  }
  ASSERT_GE(enabled_at, 0);
  EXPECT_LE(enabled_at, 20);
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_EQ(out.drive[i].state, State::OperationEnabled) << i;
    EXPECT_NEAR(out.drive[i].q_rad, q0[static_cast<int>(i)], 0.02) << "joint " << i + 1 << " sagged under gravity";
  }
  const json st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  ASSERT_TRUE(st["ok"].get<bool>());
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(st["drives"][i]["state"], "operation_enabled");
    EXPECT_EQ(st["drives"][i]["nmt"], "operational");
    EXPECT_FALSE(st["brakes"][i].get<bool>());
  }
  EXPECT_EQ(rig.master().counters().malformed_frames, 0U);
  ASSERT_TRUE(rig.io->shut_down(rig.error)) << rig.error;
}

// Exact under any host load: the master cycles in lockstep (cycle_lockstep: every cycle
// computes on the TPDOs of its own SYNC), ffsim checks the other half (every set-point acts
// exactly once, at the next SYNC) and its count of lockstep violations must stay 0. The
// drive watchdog is 5 s here: this master is not real-time and may be descheduled for long.
TEST(Ffsim, constant_torque_on_joint_1_moves_it_exactly_as_the_in_process_plant) {
  fftest::FfsimRig rig({"--watchdog-ms", "5000"});
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  drivers::Actuals out{};
  drivers::Targets in{};
  // J1 (vertical axis, no gravity torque) alone; the others stay braked.
  const double tau = 150.0;  // above J1's breakaway (fc = 0.821 A x 76 Nm/A ~ 62 Nm)
  // 0.3 s of torque whatever the period (the VM runs 20 ms cycles).
  const int M = std::max(5, static_cast<int>(std::chrono::milliseconds(300) / rig.period));
  rig.master().set_power(0, drivers::Power::enable);
  int sent = 0, extra = 0;
  int not_fresh = 0;
  for (int k = 0; k < 1000 && extra < 20; ++k) {
    (void)rig.cycle_lockstep(out, in, [&](const drivers::Actuals& a, drivers::Targets& t) {
      for (std::size_t i = 0; i < 6; ++i) not_fresh += a.drive[i].freshness == drivers::Freshness::Fresh ? 0 : 1;
      if (sent < M && a.drive[0].state == State::OperationEnabled) {
        t.drive[0].tau_Nm = tau;
        ++sent;
      } else if (sent >= M) {
        rig.master().set_power(0, drivers::Power::disable);  // targets are forced to zero now
        t.drive[0].tau_Nm = 0;
        ++extra;
      }
    });
  }
  ASSERT_EQ(sent, M);
  EXPECT_EQ(not_fresh, 0) << "the master computed on an old measurement";
  const json st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  ASSERT_TRUE(st["ok"].get<bool>()) << st.dump();
  // ffsim's side of the lockstep: every set-point of J1 acted once, at the next SYNC.
  EXPECT_EQ(st["lockstep"]["violations"].get<std::uint64_t>(), 0U) << st["lockstep"].dump();
  EXPECT_GE(st["lockstep"]["checked"].get<std::uint64_t>(), static_cast<std::uint64_t>(M)) << st["lockstep"].dump();
  EXPECT_EQ(st["drives"][0]["state"], "switch_on_disabled");
  EXPECT_TRUE(st["brakes"][0].get<bool>());

  // The same inputs in-process: brake released for one period with zero current (the master
  // sends the torque from the cycle it sees Operation enabled; it acts at the next SYNC),
  // then M periods of the torque, quantised to per-mille as on the bus, then braked.
  std::optional<model::Model> model, truth;
  std::string e;
  ASSERT_TRUE(config::build_plant(rig.plant, model, truth, &e)) << e;
  model::PlantSim p(*truth, rig.plant.options);
  for (int j = 0; j < 6; ++j) p.set_brake(j, true);
  const auto& jd = rig.plant.model.joints[0];
  auto sc = drivers::cia402::Scaling::make({jd.encoder_counts_per_rev, jd.gear_ratio, jd.polarity, jd.kt_joint_Nm_per_A, jd.rated_current_A}, e);
  ASSERT_TRUE(sc) << e;
  const double i_cmd = sc->i_A(sc->torque_permille(tau));
  const auto T = std::chrono::duration_cast<std::chrono::nanoseconds>(rig.period);
  p.set_brake(0, false);
  p.step(T);
  p.set_current_command(0, i_cmd);
  double q_free = 0, dq_free = 0;
  for (int k = 0; k < M; ++k) p.step(T);
  q_free = p.state().q_rad[0];
  dq_free = p.state().dq_rad_s[0];
  p.set_current_command(0, 0.0);
  p.set_brake(0, true);
  for (int k = 0; k < 5; ++k) p.step(T);
  ASSERT_GT(std::abs(q_free), 0.01) << "the torque should have moved J1";
  EXPECT_GT(std::abs(dq_free), 0.1);
  EXPECT_NEAR(st["q_rad"][0].get<double>(), p.state().q_rad[0], 1e-12 + 1e-9 * std::abs(q_free));
  for (int j = 1; j < 6; ++j) EXPECT_EQ(st["q_rad"][j].get<double>(), 0.0) << "braked joint " << j + 1 << " moved";
  // The master's reading is the encoder-quantised truth.
  const double quantum = 2 * 3.14159265358979 / (jd.encoder_counts_per_rev * jd.gear_ratio);
  EXPECT_NEAR(out.drive[0].q_rad, p.state().q_rad[0], quantum);
}

// ffsim's lockstep check (emulator.hpp "Strict lockstep"): a master that skips a cycle's
// RPDO, or sends it before this SYNC's TPDOs were on the bus (ffsim stopped by SIGSTOP between
// the SYNC and the RPDO: deterministic), is counted; with --strict-lockstep ffsim exits 3.
TEST(Ffsim, lockstep_violations_are_counted_and_strict_mode_exits_3) {
  for (const bool strict : {false, true}) {
    std::vector<std::string> extra{"--watchdog-ms", "5000"};
    if (strict) extra.push_back("--strict-lockstep");
    fftest::FfsimRig rig(extra);
    ASSERT_TRUE(rig.io) << rig.error;
    ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
    drivers::Actuals out{};
    drivers::Targets in{};
    auto none = [](const drivers::Actuals&, drivers::Targets&) {};
    rig.master().set_power(0, drivers::Power::enable);
    for (int k = 0; k < 200 && out.drive[0].state != State::OperationEnabled; ++k) (void)rig.cycle_lockstep(out, in, none);
    ASSERT_EQ(out.drive[0].state, State::OperationEnabled);
    for (int k = 0; k < 10; ++k) (void)rig.cycle_lockstep(out, in, none);
    json ls = json::parse(rig.ctl_json(R"({"cmd":"lockstep"})"));
    ASSERT_TRUE(ls["ok"].get<bool>()) << ls.dump();
    EXPECT_EQ(ls["violations"].get<std::uint64_t>(), 0U) << ls.dump();
    EXPECT_GE(ls["checked"].get<std::uint64_t>(), 10U);
    // A cycle without RPDOs: J1's set-point of that cycle is missing at the next SYNC.
    (void)rig.master().collect(out, drivers::Clock::now() + std::chrono::seconds(5));
    std::this_thread::sleep_for(rig.period);
    (void)rig.cycle_lockstep(out, in, none);
    if (strict) {
      EXPECT_EQ(rig.proc.stop(), 3) << "--strict-lockstep must exit 3 at the first violation";
      continue;
    }
    for (int k = 0; k < 3; ++k) (void)rig.cycle_lockstep(out, in, none);
    ls = json::parse(rig.ctl_json(R"({"cmd":"lockstep"})"));
    EXPECT_EQ(ls["rpdo_missing"].get<std::uint64_t>(), 1U) << ls.dump();
    EXPECT_EQ(ls["rpdo_overwritten"].get<std::uint64_t>(), 0U) << ls.dump();
    EXPECT_NE(ls["first"].get<std::string>().find("no RPDO1"), std::string::npos) << ls.dump();
    // SYNC and RPDO on the bus before ffsim could answer the SYNC: computed on old data.
    ASSERT_EQ(::kill(rig.proc.pid(), SIGSTOP), 0);
    (void)rig.master().collect(out, drivers::Clock::now());
    (void)rig.master().send_targets(in);
    std::this_thread::sleep_for(rig.period);
    ASSERT_EQ(::kill(rig.proc.pid(), SIGCONT), 0);
    for (int k = 0; k < 3; ++k) (void)rig.cycle_lockstep(out, in, none);
    ls = json::parse(rig.ctl_json(R"({"cmd":"lockstep"})"));
    EXPECT_EQ(ls["stale_inputs"].get<std::uint64_t>(), 1U) << ls.dump();
    EXPECT_EQ(ls["violations"].get<std::uint64_t>(), 2U) << ls.dump();
    EXPECT_EQ(ls["frames_dropped"].get<std::uint64_t>(), 0U) << ls.dump();
  }
}

TEST(Ffsim, silent_drive_is_detected_within_three_cycles_and_its_watchdog_brakes_it) {
  fftest::FfsimRig rig;
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  drivers::Actuals out{};
  drivers::Targets in{};
  rig.master().set_power(3, drivers::Power::enable);  // J4
  ASSERT_GT(cycle_until(rig, out, in, [](std::size_t i, const drivers::DriveActual& a) { return i != 3 || a.state == State::OperationEnabled; }), 0);
  ASSERT_EQ(json::parse(rig.ctl_json(R"({"cmd":"silent","node":4,"on":true})"))["ok"], true);
  int cycles = 0;
  drivers::CycleResult r = drivers::CycleResult::Ok;
  while (r != drivers::CycleResult::CommLost && cycles < 10) {
    r = rig.cycle(out, in);
    ++cycles;
  }
  EXPECT_EQ(r, drivers::CycleResult::CommLost);
  EXPECT_LE(cycles, 3);
  EXPECT_TRUE(rig.master().health(3).lost);
  // The silent drive hears nothing either: its watchdog faults it and engages the brake.
  json st;
  for (int k = 0; k < 200; ++k) {
    std::this_thread::sleep_for(10ms);
    st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
    if (st["drives"][3]["state"] == "fault") break;
  }
  EXPECT_EQ(st["drives"][3]["state"], "fault");
  EXPECT_TRUE(st["brakes"][3].get<bool>());
  EXPECT_TRUE(st["drives"][3]["silent"].get<bool>());
}

TEST(Ffsim, drives_quick_stop_and_fault_when_sync_stops_and_report_emcy) {
  fftest::FfsimRig rig;
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  drivers::Actuals out{};
  drivers::Targets in{};
  for (std::size_t i : {0U, 3U, 5U}) rig.master().set_power(i, drivers::Power::enable);
  ASSERT_GT(cycle_until(rig, out, in, [](std::size_t i, const drivers::DriveActual& a) {
    return (i != 0 && i != 3 && i != 5) || a.state == State::OperationEnabled;
  }), 0);
  (void)drain(rig.master());
  std::this_thread::sleep_for(500ms);  // the master stops cycling: no SYNC, no RPDO (watchdog 200 ms)
  rig.master().set_power(drivers::Power::disable);
  ASSERT_GT(cycle_until(rig, out, in, [](std::size_t i, const drivers::DriveActual& a) {
    return (i != 0 && i != 3 && i != 5) || a.state == State::Fault;
  }, 20), 0);
  int emcy = 0;
  for (const auto& ev : drain(rig.master())) {
    if (ev.kind == drivers::MasterEvent::Kind::Emcy) {
      EXPECT_EQ(ev.code, 0x8100) << "node " << int(ev.node);
      EXPECT_EQ(ev.vendor[0], 1) << "vendor byte 0: 1 = SYNC timeout";
      EXPECT_NE(ev.error_register & 0x10, 0);
      ++emcy;
    }
  }
  EXPECT_EQ(emcy, 3);
  const json st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  for (int i : {0, 3, 5}) {
    EXPECT_TRUE(st["brakes"][i].get<bool>());
    EXPECT_EQ(st["drives"][i]["watchdog_trips"], 1);
  }
  // Only a new enable request resets the fault (and the drive reports the error reset).
  rig.master().set_power(drivers::Power::enable);
  ASSERT_GT(cycle_until(rig, out, in, [](std::size_t, const drivers::DriveActual& a) { return a.state == State::OperationEnabled; }), 0);
  bool reset_seen = false;
  for (const auto& ev : drain(rig.master()))
    reset_seen = reset_seen || (ev.kind == drivers::MasterEvent::Kind::Emcy && ev.code == 0x0000);
  EXPECT_TRUE(reset_seen);
}

TEST(Ffsim, injected_emcy_faults_the_drive_and_sdo_server_answers_per_the_abort_table) {
  fftest::FfsimRig rig;
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  auto& m = rig.master();
  std::uint32_t v = 0;
  std::string err;
  ASSERT_TRUE(m.sdo_read(1, drivers::cia402::obj::kMotorRatedCurrent, 0, v, err)) << err;
  EXPECT_EQ(v, 4000U);  // J2: rated 4.0 A
  ASSERT_TRUE(m.sdo_read(1, drivers::cia402::obj::kMotorRatedTorque, 0, v, err)) << err;
  EXPECT_EQ(v, 304000U);  // 76 Nm/A x 4 A in mNm
  ASSERT_TRUE(m.sdo_read(1, 0x1017, 0, v, err)) << err;
  EXPECT_EQ(v, 100U);
  ASSERT_TRUE(m.sdo_read(1, 0x1A00, 0, v, err)) << err;
  EXPECT_EQ(v, 3U);  // the master's TPDO1 mapping was applied
  EXPECT_FALSE(m.sdo_read(1, 0x1234, 0, v, err));
  EXPECT_NE(err.find("0x06020000"), std::string::npos) << err;
  EXPECT_FALSE(m.sdo_read(1, 0x6041, 1, v, err));
  EXPECT_NE(err.find("0x06090011"), std::string::npos) << err;
  EXPECT_FALSE(m.sdo_write(1, 0x6041, 0, 0, 2, err));
  EXPECT_NE(err.find("0x06010002"), std::string::npos) << err;
  EXPECT_FALSE(m.sdo_write(1, 0x6060, 0, 3, 1, err));  // profile velocity: not emulated
  EXPECT_NE(err.find("0x06090030"), std::string::npos) << err;
  EXPECT_FALSE(m.sdo_write(1, 0x1600, 1, 0x60400010, 4, err));  // RPDO1 is valid: no remapping
  EXPECT_NE(err.find("0x08000022"), std::string::npos) << err;
  EXPECT_FALSE(m.sdo_write(1, 0x6071, 0, 0, 4, err));  // i16 written as 4 bytes
  EXPECT_NE(err.find("0x06070012"), std::string::npos) << err;
  ASSERT_EQ(json::parse(rig.ctl_json(R"({"cmd":"sdo-mute","node":2,"on":true})"))["ok"], true);
  EXPECT_FALSE(m.sdo_read(1, 0x1000, 0, v, err));
  EXPECT_NE(err.find("no answer"), std::string::npos) << err;
  ASSERT_EQ(json::parse(rig.ctl_json(R"({"cmd":"sdo-mute","node":2,"on":false})"))["ok"], true);

  drivers::Actuals out{};
  drivers::Targets in{};
  (void)drain(m);
  ASSERT_EQ(json::parse(rig.ctl_json(R"({"cmd":"emcy","node":5,"code":8976})"))["ok"], true);  // 0x2310
  ASSERT_GT(cycle_until(rig, out, in, [](std::size_t i, const drivers::DriveActual& a) { return i != 4 || a.state == State::Fault; }, 20), 0);
  bool seen = false;
  for (const auto& ev : drain(m))
    if (ev.kind == drivers::MasterEvent::Kind::Emcy && ev.node == 5 && ev.code == 0x2310) seen = (ev.error_register & 0x03) == 0x03;
  EXPECT_TRUE(seen);
}

TEST(Ffsim, ctl_cli_state_parses_and_external_forces_show_in_tau_ext) {
  fftest::FfsimRig rig;
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  int rc = 0;
  std::string out = run_cli("ctl --ctl " + rig.ctl + " torque 2 12.5", rc);
  EXPECT_EQ(rc, 0) << out;
  drivers::Actuals a{};
  drivers::Targets in{};
  for (int k = 0; k < 3; ++k) (void)rig.cycle(a, in);
  out = run_cli("ctl --ctl " + rig.ctl + " state", rc);
  ASSERT_EQ(rc, 0) << out;
  const json st = json::parse(out);
  ASSERT_EQ(st["q_rad"].size(), 6U);
  ASSERT_EQ(st["drives"].size(), 6U);
  EXPECT_NEAR(st["tau_ext_Nm"][1].get<double>(), 12.5, 1e-9);
  EXPECT_GE(st["steps"].get<int>(), 3);
  for (const char* k : {"dq_rad_s", "temperature_C", "stuck", "brakes", "tcp_m"}) EXPECT_TRUE(st.contains(k)) << k;
  out = run_cli("ctl --ctl " + rig.ctl + " hand --offset 0,0,0.1 --stiffness 800", rc);
  EXPECT_EQ(rc, 0) << out;
  for (int k = 0; k < 3; ++k) (void)rig.cycle(a, in);
  const json st2 = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  EXPECT_TRUE(st2["hand"]["active"].get<bool>());
  EXPECT_NEAR(st2["hand"]["target_m"][2].get<double>(), st["tcp_m"][2].get<double>() + 0.1, 1e-9);
  double tau2 = 0;
  for (int j = 0; j < 6; ++j) tau2 += std::abs(st2["tau_ext_Nm"][j].get<double>());
  EXPECT_GT(tau2, 1.0);  // 80 N pull at the TCP
  EXPECT_EQ(run_cli("ctl --ctl " + rig.ctl + " release", rc).find("\"ok\":true") != std::string::npos, true);
  // Refusals and bad words.
  out = run_cli("ctl --ctl " + rig.ctl + " torque 9 1", rc);
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("joint"), std::string::npos) << out;
  out = run_cli("ctl --ctl " + rig.ctl + " torque one 1", rc);
  EXPECT_EQ(rc, 2) << out;
  out = run_cli("ctl --ctl " + rig.ctl + " frobnicate", rc);
  EXPECT_EQ(rc, 2) << out;
  EXPECT_EQ(json::parse(rig.ctl_json("not json"))["ok"], false);
  out = run_cli("ctl --ctl /tmp/nonexistent-ffsim.sock state", rc);
  EXPECT_EQ(rc, 1) << out;
}

TEST(Ffsim, truth_log_is_log_v1_with_tau_ext_columns) {
  fftest::FfsimRig rig;
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  const std::string file = "/tmp/" + rig.name + "-truth.csv";
  ASSERT_EQ(json::parse(rig.ctl_json(json{{"cmd", "truth-log"}, {"action", "start"}, {"file", file}}.dump()))["ok"], true);
  ASSERT_EQ(json::parse(rig.ctl_json(R"({"cmd":"torque","joint":1,"Nm":3})"))["ok"], true);
  drivers::Actuals a{};
  drivers::Targets in{};
  for (int k = 0; k < 20; ++k) (void)rig.cycle(a, in);
  const json stop = json::parse(rig.ctl_json(R"({"cmd":"truth-log","action":"stop"})"));
  ASSERT_EQ(stop["ok"], true) << stop.dump();
  EXPECT_GE(stop["rows"].get<int>(), 19);
  const log::Log l = log::read_log_v1(file);
  EXPECT_EQ(l.joints, 6);
  ASSERT_TRUE(l.has_tau_ext());
  EXPECT_EQ(l.tau_ext_Nm[0].back(), 3.0);
  EXPECT_TRUE(l.has_temp());
  EXPECT_NEAR(l.meta_number("rate_hz"), 500.0, 1e-9);
  std::remove(file.c_str());
}

TEST(Ffsim, csp_mode_tracks_a_position_target_with_the_drive_pd) {
  fftest::FfsimRig rig({}, false);
  ASSERT_TRUE(rig.error.empty()) << rig.error;
  std::vector<drivers::DriveConfig> drives;
  std::string e;
  ASSERT_TRUE(daemon::drive_configs_from_description(rig.plant.model, 1, drives, e)) << e;
  drives[0].mode = drivers::cia402::Mode::CyclicSyncPosition;  // J1 in CSP, the others CST
  drives[0].pdos = drivers::default_pdos(drives[0].mode);
  std::vector<std::unique_ptr<drivers::CanBus>> buses;
  buses.push_back(drivers::open_bus(rig.bus, {}, e));
  ASSERT_TRUE(buses.back()) << e;
  drivers::MasterConfig mc;
  mc.period = rig.period;
  mc.sdo_timeout = 500ms;
  auto m = drivers::Master::configure(std::move(buses), {drivers::BusConfig{0}}, mc, drives, e);
  ASSERT_TRUE(m) << e;
  ASSERT_TRUE(m->startup(e, false)) << e;
  std::uint32_t mode = 0;
  ASSERT_TRUE(m->sdo_read(0, drivers::cia402::obj::kModesDisplay, 0, mode, e)) << e;
  EXPECT_EQ(mode, 8U);
  m->set_power(0, drivers::Power::enable);
  drivers::Targets in{};
  drivers::Actuals out{};
  in.drive[0].q_rad = 0.2;
  const int n = static_cast<int>(std::chrono::milliseconds(1500) / rig.period);
  for (int k = 0; k < n; ++k) {
    const auto t0 = drivers::Clock::now();
    (void)m->collect(out, t0 + rig.period * 3 / 4);
    (void)m->send_targets(in);
    std::this_thread::sleep_until(t0 + rig.period);
  }
  EXPECT_EQ(out.drive[0].state, State::OperationEnabled);
  // Kp = 10 x rated torque per rad (2280 Nm/rad for J1) against ~62 Nm of Coulomb friction:
  // a soft loop, within ~0.03 rad of the target at rest.
  EXPECT_NEAR(out.drive[0].q_rad, 0.2, 0.05);
  const json st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  EXPECT_EQ(st["drives"][0]["mode"], 8);
  EXPECT_NEAR(st["q_rad"][0].get<double>(), 0.2, 0.05);
  for (int j = 1; j < 6; ++j) EXPECT_EQ(st["q_rad"][j].get<double>(), 0.0);
}

TEST(Ffsim, ctl_ramp_wrench_and_ambient_reach_the_plant) {
  fftest::FfsimRig rig;
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  drivers::Actuals a{};
  drivers::Targets in{};
  const double ramp_s = 20 * std::chrono::duration<double>(rig.period).count();  // 20 cycles
  ASSERT_EQ(json::parse(rig.ctl_json(json{{"cmd", "ramp"}, {"joint", 3}, {"Nm", 10.0}, {"seconds", ramp_s}}.dump()))["ok"], true);
  for (int k = 0; k < 10; ++k) (void)rig.cycle(a, in);
  double mid = json::parse(rig.ctl_json(R"({"cmd":"state"})"))["tau_ext_Nm"][2].get<double>();
  EXPECT_GT(mid, 2.0);
  EXPECT_LT(mid, 8.0);
  for (int k = 0; k < 15; ++k) (void)rig.cycle(a, in);
  EXPECT_NEAR(json::parse(rig.ctl_json(R"({"cmd":"state"})"))["tau_ext_Nm"][2].get<double>(), 10.0, 1e-9);
  ASSERT_EQ(json::parse(rig.ctl_json(R"({"cmd":"release"})"))["ok"], true);
  ASSERT_EQ(json::parse(rig.ctl_json(R"({"cmd":"wrench","F":[0,0,-50],"T":[0,0,0]})"))["ok"], true);
  for (int k = 0; k < 2; ++k) (void)rig.cycle(a, in);
  const json st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  double sum = 0;
  for (int j = 0; j < 6; ++j) sum += std::abs(st["tau_ext_Nm"][j].get<double>());
  EXPECT_GT(sum, 5.0);  // 50 N down at the flange
  EXPECT_EQ(json::parse(rig.ctl_json(R"({"cmd":"wrench","F":[0,0],"T":[0,0,0]})"))["ok"], false);
  ASSERT_EQ(json::parse(rig.ctl_json(R"({"cmd":"ambient","C":80})"))["ok"], true);
  EXPECT_EQ(json::parse(rig.ctl_json(R"({"cmd":"ambient","C":900})"))["ok"], false);
  const double t0 = st["temperature_C"][0].get<double>();
  for (int k = 0; k < 50; ++k) (void)rig.cycle(a, in);
  EXPECT_GT(json::parse(rig.ctl_json(R"({"cmd":"state"})"))["temperature_C"][0].get<double>(), t0);
}

// Issue 11: ctl wall, a spring-damper plane (emulator.hpp "Wall", W1): a flange 5 mm inside
// it is pushed out along the normal with k d, through the flange-wrench path (tau_ext), the
// state reports penetration and force, and off / release remove it.
TEST(Ffsim, ctl_wall_pushes_a_penetrating_flange_out_along_its_normal) {
  fftest::FfsimRig rig;
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  drivers::Actuals a{};
  drivers::Targets in{};
  for (int k = 0; k < 5; ++k) (void)rig.cycle(a, in);
  EXPECT_EQ(json::parse(rig.ctl_json(R"({"cmd":"wall","offset":[0,0,0.005]})"))["ok"], false);  // no normal
  EXPECT_EQ(json::parse(rig.ctl_json(R"({"cmd":"wall","offset":[0,0,0.005],"normal":[0,0,0]})"))["ok"], false);
  EXPECT_EQ(json::parse(rig.ctl_json(R"({"cmd":"wall","offset":[0,0,0.005],"normal":[0,0,1],"stiffness":-1})"))["ok"], false);
  const json set = json::parse(rig.ctl_json(R"({"cmd":"wall","offset":[0,0,0.005],"normal":[0,0,2],"stiffness":10000,"damping":0})"));
  ASSERT_EQ(set["ok"], true) << set.dump();
  EXPECT_NEAR(set["normal"][2].get<double>(), 1.0, 1e-12);  // normalised
  for (int k = 0; k < 3; ++k) (void)rig.cycle(a, in);
  const json st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  const json& w = st["wall"];
  ASSERT_TRUE(w["active"].get<bool>());
  EXPECT_NEAR(w["penetration_m"].get<double>(), 0.005, 5e-4) << w.dump();  // the braked arm barely moves
  EXPECT_NEAR(w["force_N"][2].get<double>(), 10000.0 * w["penetration_m"].get<double>(), 1e-6);
  EXPECT_EQ(w["force_N"][0].get<double>(), 0.0);
  EXPECT_GE(w["max_force_N"].get<double>(), w["force_N"][2].get<double>());
  double sum = 0;
  for (int j = 0; j < 6; ++j) sum += std::abs(st["tau_ext_Nm"][j].get<double>());
  EXPECT_GT(sum, 5.0);  // 50 N up at the flange, through the joints
  ASSERT_EQ(json::parse(rig.ctl_json(R"({"cmd":"wall","off":true})"))["ok"], true);
  for (int k = 0; k < 2; ++k) (void)rig.cycle(a, in);
  const json off = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  EXPECT_FALSE(off["wall"]["active"].get<bool>());
  for (int j = 0; j < 6; ++j) EXPECT_EQ(off["tau_ext_Nm"][j].get<double>(), 0.0);
  // The CLI words build the same request.
  std::string req, err;
  ASSERT_TRUE(ffsim::ctl_args_to_json({"wall", "--offset", "0,0,0.01", "--normal", "0,0,1", "--stiffness", "2e4"}, req, err)) << err;
  const json r = json::parse(req);
  EXPECT_EQ(r["cmd"], "wall");
  EXPECT_EQ(r["stiffness"], 20000.0);
  EXPECT_EQ(r["normal"][2], 1.0);
  EXPECT_TRUE(ffsim::ctl_args_to_json({"wall", "off"}, req, err));
  EXPECT_EQ(json::parse(req)["off"], true);
  EXPECT_FALSE(ffsim::ctl_args_to_json({"wall", "--offset", "0,0,0.01"}, req, err));  // no normal
}

// The hand that lets go on simulated time (bench_teach's flap push): the torque is removed
// at the first plant step past the speed, or after the duration, whatever the host's load.
TEST(Ffsim, ctl_torque_lets_go_on_simulated_time_at_a_speed_or_after_a_duration) {
  fftest::FfsimRig rig({"--watchdog-ms", "5000"});
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  drivers::Actuals a{};
  drivers::Targets in{};
  rig.master().set_power(0, drivers::Power::enable);  // J1 unbraked at zero torque
  for (int k = 0; k < 200 && a.drive[0].state != State::OperationEnabled; ++k) (void)rig.cycle(a, in);
  ASSERT_EQ(a.drive[0].state, State::OperationEnabled);
  const double until_deg_s = 5.0;
  ASSERT_EQ(json::parse(rig.ctl_json(json{{"cmd", "torque"}, {"joint", 1}, {"Nm", 150.0}, {"until_speed_deg_s", until_deg_s}}.dump()))["ok"], true);
  json st;
  for (int k = 0; k < 2000; ++k) {
    (void)rig.cycle(a, in);
    st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
    if (!st["let_go"][0]["armed"].get<bool>()) break;
  }
  ASSERT_FALSE(st["let_go"][0]["armed"].get<bool>()) << st.dump();
  const double v_rel = std::abs(st["let_go"][0]["dq_rad_s"].get<double>()) * 180.0 / std::numbers::pi;
  EXPECT_GE(v_rel, until_deg_s);
  EXPECT_LT(v_rel, 2.0 * until_deg_s) << "let go late";  // one plant step past the speed
  (void)rig.cycle(a, in);  // the step after the one that reached the speed has no push
  st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  EXPECT_EQ(st["tau_ext_Nm"][0].get<double>(), 0.0);
  // A duration: J2 is braked, so only the time can end the push.
  const double t0 = st["t_s"].get<double>(), for_s = 10 * std::chrono::duration<double>(rig.period).count();
  ASSERT_EQ(json::parse(rig.ctl_json(json{{"cmd", "torque"}, {"joint", 2}, {"Nm", 5.0}, {"for_s", for_s}}.dump()))["ok"], true);
  for (int k = 0; k < 20; ++k) (void)rig.cycle(a, in);
  st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  EXPECT_FALSE(st["let_go"][1]["armed"].get<bool>());
  EXPECT_EQ(st["tau_ext_Nm"][1].get<double>(), 0.0);
  EXPECT_NEAR(st["let_go"][1]["t_s"].get<double>() - t0, for_s, 2.5 * std::chrono::duration<double>(rig.period).count());
  EXPECT_EQ(json::parse(rig.ctl_json(R"({"cmd":"torque","joint":1,"Nm":1,"for_s":-1})"))["ok"], false);
  int rc = 0;
  const std::string out = run_cli("ctl --ctl " + rig.ctl + " torque 1 1 --until", rc);
  EXPECT_EQ(rc, 2) << out;
}

TEST(Ffsim, heartbeats_and_nmt_reset_node_boot_up_in_pre_operational_with_factory_mapping) {
  fftest::FfsimRig rig;
  ASSERT_TRUE(rig.io) << rig.error;
  ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
  drivers::Actuals a{};
  drivers::Targets in{};
  const int n = static_cast<int>(std::chrono::milliseconds(350) / rig.period);
  for (int k = 0; k < n; ++k) (void)rig.cycle(a, in);
  for (std::size_t i = 0; i < 6; ++i) EXPECT_GE(rig.master().health(i).heartbeats, 2U) << i;  // every 100 ms
  (void)drain(rig.master());
  // NMT reset node 2 from a second node on the bus (the master has no reset call of its own).
  std::string e;
  auto tool = drivers::open_bus(rig.bus.starts_with("sim:") ? rig.bus : "socketcan:vcan0", {}, e);
  ASSERT_TRUE(tool) << e;
  ASSERT_EQ(tool->send(drivers::canopen::nmt_frame(drivers::canopen::NmtCommand::ResetNode, 2)), drivers::SendStatus::Ok);
  bool boot = false;
  for (int k = 0; k < 20 && !boot; ++k) {
    (void)rig.cycle(a, in);
    for (const auto& ev : drain(rig.master()))
      boot = boot || (ev.kind == drivers::MasterEvent::Kind::Heartbeat && ev.node == 2 && ev.code == 0);
  }
  EXPECT_TRUE(boot);
  const json st = json::parse(rig.ctl_json(R"({"cmd":"state"})"));
  EXPECT_EQ(st["drives"][1]["nmt"], "pre_operational");
  EXPECT_EQ(st["drives"][1]["mode"], 0);
  EXPECT_EQ(st["drives"][0]["nmt"], "operational");
  std::uint32_t v = 0;
  ASSERT_TRUE(rig.master().sdo_read(1, 0x1802, 2, v, e)) << e;
  EXPECT_EQ(v, 40U);  // factory TPDO3 transmission type again
}

TEST(FfsimCli, bad_plant_file_exits_2_with_file_line_col) {
  const std::string f = "/tmp/ffsim-bad-" + std::to_string(::getpid()) + ".yaml";
  {
    std::ofstream o(f);
    o << "robot_file: " << FF_SOURCE_DIR << "/config/robots/industrial-6kg-1400mm.yaml\ntruth:\n  seed: banana\n";
  }
  int rc = 0;
  std::string out = run_cli("--plant " + f + " --bus sim:nope", rc);
  EXPECT_EQ(rc, 2) << out;
  EXPECT_EQ(out.rfind(f + ":3:", 0), 0U) << out;
  out = run_cli("--plant " + f + " --check", rc);
  EXPECT_EQ(rc, 2) << out;
  std::remove(f.c_str());
  out = run_cli("--plant " + fftest::demo_plant_path() + " --check", rc);
  EXPECT_EQ(rc, 0) << out;
  out = run_cli("--help", rc);
  EXPECT_EQ(rc, 0);
  EXPECT_NE(out.find("usage: ffsim"), std::string::npos);
  out = run_cli("--plant " + fftest::demo_plant_path() + " --bus can0", rc);
  EXPECT_EQ(rc, 2) << out;
  out = run_cli("--plant " + fftest::demo_plant_path() + " --bus sim:x --period-us 5", rc);
  EXPECT_EQ(rc, 2) << out;
  out = run_cli("--plant " + fftest::demo_plant_path() + " --bus sim:x --capture out.txt", rc);
  EXPECT_EQ(rc, 2) << out;
  out = run_cli("--bogus", rc);
  EXPECT_EQ(rc, 2) << out;
}

TEST(FfsimCli, exits_cleanly_on_sigterm) {
  fftest::FfsimProcess p;
  const std::string name = "ffsim-sig-" + std::to_string(::getpid());
  std::string e;
  ASSERT_TRUE(p.start({"--plant", fftest::demo_plant_path(), "--bus", "sim:" + name, "--ctl", "/tmp/" + name + ".sock"}, e)) << e;
  EXPECT_NE(p.ready_line().find("6 drives"), std::string::npos) << p.ready_line();
  EXPECT_EQ(p.stop(), 0);
  EXPECT_NE(::access(("/tmp/" + name + ".sock").c_str(), F_OK), 0) << "ctl socket left behind";
  (void)drivers::unlink_sim_bus(name, e);
}

}  // namespace

namespace {

bool have_tshark() { return std::system("tshark --version > /dev/null 2>&1") == 0; }

// The start-up and some cycles captured by ffsim (--capture, pcap LINKTYPE_CAN_SOCKETCAN) and
// decoded by Wireshark's CANopen dissector.
TEST(FfsimCapture, tshark_decodes_startup_and_cycles_as_canopen) {
  const std::string pcap = "/tmp/ffsim-cap-" + std::to_string(::getpid()) + ".pcap";
  int cycles = 0;
  {
    fftest::FfsimRig rig({"--capture", pcap});
    ASSERT_TRUE(rig.io) << rig.error;
    ASSERT_TRUE(rig.io->bring_up(rig.error)) << rig.error;
    drivers::Actuals out{};
    drivers::Targets in{};
    rig.master().set_power(0, drivers::Power::enable);
    for (; cycles < 60; ++cycles) (void)rig.cycle(out, in);
    ASSERT_EQ(json::parse(rig.ctl_json(R"({"cmd":"emcy","node":3,"code":17168})"))["ok"], true);  // 0x4310
    for (int k = 0; k < 5; ++k, ++cycles) (void)rig.cycle(out, in);
    ASSERT_EQ(rig.proc.stop(), 0);  // flushes the capture
  }
  if (!have_tshark()) GTEST_SKIP() << "tshark not installed (scripts/install-deps test installs it)";
  const std::string fields = "tshark -r " + pcap +
                             " -d can.subdissector,canopen -T fields -E separator=';' -e canopen.cob_id -e canopen.function_code "
                             "-e canopen.nmt_ctrl.cd -e canopen.sdo.main_idx -e canopen.em.err_code -e canopen.nmt_guard.state 2>/dev/null";
  std::FILE* p = ::popen(fields.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string text;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) text.append(buf, n);
  ::pclose(p);
  int syncs = 0, nmt_start = 0, emcy_4310 = 0, heartbeats = 0;
  std::set<unsigned> tpdo1_nodes, rpdo1_nodes, sdo_idx;
  std::istringstream in(text);
  std::string line;
  int lines = 0;
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ';')) f.push_back(cell);
    f.resize(6);
    if (f[0].empty()) continue;
    ++lines;
    const unsigned id = static_cast<unsigned>(std::stoul(f[0], nullptr, 0));
    if (id == 0x080) ++syncs;
    if (id == 0x000 && f[2] == "0x01") ++nmt_start;  // NMT command specifier 1 = start
    if (id >= 0x181 && id <= 0x186) tpdo1_nodes.insert(id - 0x180);
    if (id >= 0x201 && id <= 0x206) rpdo1_nodes.insert(id - 0x200);
    if (id >= 0x701 && id <= 0x706 && !f[5].empty()) ++heartbeats;  // decoded NMT state
    if (!f[3].empty()) sdo_idx.insert(static_cast<unsigned>(std::stoul(f[3], nullptr, 0)));
    if (id == 0x083 && !f[4].empty() && std::stoul(f[4], nullptr, 0) == 0x4310) ++emcy_4310;
  }
  ASSERT_GT(lines, 100) << text.substr(0, 2000);
  EXPECT_GE(syncs, cycles);
  EXPECT_GE(nmt_start, 1);
  EXPECT_EQ(tpdo1_nodes.size(), 6U);
  EXPECT_EQ(rpdo1_nodes.size(), 6U);
  EXPECT_GE(heartbeats, 6);  // boot-ups at least
  for (unsigned idx : {0x1400U, 0x1600U, 0x1800U, 0x1A00U, 0x6060U, 0x6061U, 0x6075U, 0x6093U}) EXPECT_TRUE(sdo_idx.count(idx)) << std::hex << idx;
  EXPECT_EQ(emcy_4310, 1);
  std::remove(pcap.c_str());
}

}  // namespace
