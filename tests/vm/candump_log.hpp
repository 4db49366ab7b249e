// candump logs (`candump -L`: "(1700000000.123456) vcan0 181#2702...") and the checks the
// vcan HIL scenarios run on them (tests/vm/README.md): the frames are decoded with the
// project's own CANopen / CiA 402 code (drivers/canopen.hpp, drivers/cia402.hpp).
//
//   SYNC      every master cycle puts one SYNC on each bus: the 1-byte counter (CiA 301 §7.2.5,
//             1..overflow) runs without a break, and no gap between two SYNCs is longer than
//             the drives' watchdog (a longer one would trip them).
//   PDOs      between two SYNCs of a bus, exactly one RPDO1 (0x200+id) of every node on it (the
//             master sends them once a cycle); every SYNC is answered by a TPDO1 (0x180+id) of
//             every node on the bus (matched in order; the lag, in SYNCs, is reported).
//   heartbeat every node's 0x700+id, the longest gap and the states seen.
//   NMT       the commands on 0x000 in order (enter pre-operational, start, ...).
//   EMCY      0x080+id frames decoded (code, error register).
// Not RT (test code).
#pragma once

#include <linux/can.h>

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace ff::vmtest {

struct LoggedFrame {
  double t_s = 0;     // candump's receive time stamp (CLOCK_REALTIME of the kernel's rx)
  std::string iface;  // vcan0, ...
  can_frame frame{};
};

struct CandumpLog {
  std::vector<LoggedFrame> frames;
  std::uint64_t dropped = 0;           // candump -d "DROPCOUNT" lines: frames the recording lost
  std::vector<std::string> bad_lines;  // neither a frame nor a DROPCOUNT line
};

// Parses the text of `candump -L [-d]`. CAN FD ("##") and error frames are kept as frames with
// their id; remote frames ("R") get CAN_RTR_FLAG.
[[nodiscard]] CandumpLog parse_candump(std::string_view text);
[[nodiscard]] CandumpLog read_candump(const std::string& path);

// Frames of `iface` ("" = every interface) with t in [from_s, to_s].
struct Window {
  double from_s = 0;
  double to_s = 1e300;
};

struct SyncReport {
  std::size_t syncs = 0;
  std::size_t counter_breaks = 0;  // counter != previous % overflow + 1
  double max_gap_s = 0;            // longest time between two SYNCs
  double first_s = 0, last_s = 0;
  std::string first_break;         // where the first break is, for messages
};
[[nodiscard]] SyncReport check_sync(const CandumpLog& log, const std::string& iface, Window w, unsigned overflow);

struct PdoReport {
  std::size_t intervals = 0;          // SYNC-to-SYNC intervals looked at
  std::size_t rpdo_bad_intervals = 0; // intervals where some node had not exactly one RPDO1
  std::size_t syncs = 0;              // SYNCs to be answered
  std::map<int, std::size_t> unanswered;  // node -> SYNCs without its TPDO1
  std::map<int, std::size_t> max_lag;     // node -> most SYNCs that came before its answer
  std::string first_problem;
};
// `nodes`: the node ids on `iface`. SYNCs and RPDOs are taken in the window, their TPDO1
// answers until the end of the log; the last SYNC of the log need not be answered.
[[nodiscard]] PdoReport check_pdos(const CandumpLog& log, const std::string& iface, const std::vector<int>& nodes, Window w);

struct HeartbeatReport {
  std::size_t count = 0;
  double max_gap_s = 0;
  std::vector<std::uint8_t> states;  // distinct states in order of appearance (0x00, 0x7F, 0x05, ...)
};
[[nodiscard]] HeartbeatReport check_heartbeat(const CandumpLog& log, int node, Window w);

struct NmtCommandSeen {
  double t_s = 0;
  std::string iface;
  std::uint8_t command = 0;  // canopen::NmtCommand
  std::uint8_t node = 0;     // 0 = all
};
[[nodiscard]] std::vector<NmtCommandSeen> nmt_commands(const CandumpLog& log, Window w);

struct EmcySeen {
  double t_s = 0;
  int node = 0;
  std::uint16_t code = 0;
  std::uint8_t error_register = 0;
};
[[nodiscard]] std::vector<EmcySeen> emcys(const CandumpLog& log, Window w);

// Time of the last SYNC on `iface` in the window (0 if none).
[[nodiscard]] double last_sync_s(const CandumpLog& log, const std::string& iface, Window w);
// First time a frame with this exact id is seen on `iface` in the window (0 if none).
[[nodiscard]] double first_id_s(const CandumpLog& log, const std::string& iface, canid_t id, Window w);

}  // namespace ff::vmtest
