// ffsim's control interface: a Unix stream socket (ffsim --ctl PATH, default
// /tmp/ffsim-<bus>.sock) carrying line-delimited JSON, one request object per line, one reply
// object per line ({"ok":true,...} or {"ok":false,"error":"..."}).
//
// Requests (joints 1-based, SI units, base frame):
//   {"cmd":"torque","joint":J,"Nm":X}                    external torque at joint J (held)
//   {"cmd":"ramp","joint":J,"Nm":X,"seconds":S}          ramp it from its value to X (sim time)
//   {"cmd":"wrench","F":[fx,fy,fz],"T":[tx,ty,tz]}        wrench at the flange
//   {"cmd":"hand","target":[x,y,z] | "offset":[dx,dy,dz],
//    "stiffness":N_per_m,"damping":N_s_per_m,"max_force":N}  spring pulling the TCP (the hand);
//                                                       omitted: the previous hand's values, first
//                                                       500 N/m, 20 N s/m, 200 N; offset: from the
//                                                       TCP now
//   {"cmd":"wall","point":[x,y,z] | "offset":[dx,dy,dz],"normal":[nx,ny,nz],
//    "stiffness":N_per_m,"damping":N_s_per_m}           a wall: the plane through point (offset:
//                                                       from the flange now) with the normal to
//                                                       the free side; penetrated by d, it pushes
//                                                       the flange out with max(0, k d - c n.v) n
//                                                       (emulator.hpp "Wall", W1) through the
//                                                       flange-wrench path; defaults 1e4 N/m,
//                                                       100 N s/m; {"cmd":"wall","off":true}
//   {"cmd":"release"}                                   every external force off (the wall too)
//   {"cmd":"ambient","C":X}
//   {"cmd":"silent","node":N,"on":bool}                 the node stops answering entirely
//   {"cmd":"emcy","node":N,"code":C}                    send an EMCY and go to Fault
//   {"cmd":"sdo-mute","node":N,"on":bool}
//   {"cmd":"state"}                                     true state: t_s, steps, syncs, q_rad, dq_rad_s,
//                                                       ddq_rad_s2, current_A, tau_motor_Nm,
//                                                       tau_friction_Nm, tau_ext_Nm, temperature_C,
//                                                       stuck, brakes, tcp_m, flange_m, hand,
//                                                       wall{active, point_m, normal, stiffness,
//                                                       damping, penetration_m, force_N[3],
//                                                       max_penetration_m, max_force_N}, truth_log,
//                                                       drives[{joint,name,node,bus,nmt,state,
//                                                       statusword,mode,silent,sdo_mute,last_emcy,
//                                                       watchdog_trips,current_command_A}], lockstep
//   {"cmd":"lockstep"}                                  {violations, checked, rpdo_missing,
//                                                       rpdo_overwritten, stale_inputs,
//                                                       frames_dropped, first, strict, steps}
//                                                       (emulator.hpp "Strict lockstep")
//   {"cmd":"truth-log","action":"start","file":F} | {"cmd":"truth-log","action":"stop"}
// The CLI `ffsim ctl [--ctl PATH | --bus BUS] CMD ARGS...` builds these from words
// (ctl_args_to_json) and prints the reply.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

namespace ff::ffsim {

// "/tmp/ffsim-<name>.sock": the bus spec without its "sim:"/"socketcan:" prefix, ',' -> '-'.
std::string default_ctl_path(std::string_view bus);

class CtlServer {
 public:
  using Handler = std::function<std::string(const std::string& request)>;
  // Binds (a stale socket file nobody listens on is replaced; a live one is an error) and
  // serves on a thread of its own. nullptr + error on failure.
  static std::unique_ptr<CtlServer> start(const std::string& path, Handler handler, std::string& error);
  ~CtlServer();
  CtlServer(const CtlServer&) = delete;
  CtlServer& operator=(const CtlServer&) = delete;
  [[nodiscard]] const std::string& path() const noexcept { return path_; }

 private:
  CtlServer() = default;
  void run() noexcept;
  std::string path_;
  Handler handler_;
  int listen_fd_ = -1;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// One request, one reply line (without the newline). false + error on connect/IO/timeout.
bool ctl_request(const std::string& path, const std::string& request, std::string& reply, std::string& error,
                 std::chrono::milliseconds timeout = std::chrono::milliseconds(2000));

// CLI words -> request JSON. false + error (with usage) on bad words.
bool ctl_args_to_json(const std::vector<std::string>& args, std::string& request, std::string& error);
std::string ctl_usage();

}  // namespace ff::ffsim
