#pragma once
// CAN bus interface of forcefree (docs/design.md "Shape": buses socketcan:IFACE[,IFACE...] and sim:NAME).
//
// Frame layout is the kernel's `struct can_frame` (linux/can.h): can_id with the EFF/RTR/ERR
// flags in bits 31..29, len 0..8, data[8]. Only classic CAN 2.0 frames are carried.
//
// Threading contract: one CanBus object is used by ONE thread at a time (the RT cycle, or the
// non-RT startup/shutdown code before/after the cycle runs). send()/receive() are RT-safe:
// noexcept, allocation-free, lock-free; the only blocking is the bus syscall (write/ppoll for
// socketcan, futex for sim) bounded by the caller's deadline. counters() may be called from any
// thread (relaxed atomics). open_bus()/set_filters() are configuration: they may fail and
// allocate, never call them from the cycle.
#include <linux/can.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace ff::drivers {

using Clock = std::chrono::steady_clock;  // CLOCK_MONOTONIC on Linux/libstdc++

enum class SendStatus : std::uint8_t {
  Ok,
  WouldBlock,  // TX queue full (EAGAIN/ENOBUFS); frame dropped, counted in tx_errors
  Down,        // interface down (ENETDOWN); counted in down_events
  BadFrame,    // len > 8 or otherwise not a classic frame; counted in bad_frames
  Error,       // any other syscall error; counted in errors
};

enum class RecvStatus : std::uint8_t {
  Ok,       // a frame was stored into the caller's can_frame
  Timeout,  // deadline reached without a frame (a past deadline = non-blocking poll)
  Down,     // interface down (ENETDOWN)
  Error,    // syscall error; counted in errors
};

[[nodiscard]] constexpr std::string_view to_string(SendStatus s) noexcept {
  switch (s) {
    case SendStatus::Ok: return "ok";
    case SendStatus::WouldBlock: return "would_block";
    case SendStatus::Down: return "down";
    case SendStatus::BadFrame: return "bad_frame";
    case SendStatus::Error: return "error";
  }
  return "?";
}
[[nodiscard]] constexpr std::string_view to_string(RecvStatus s) noexcept {
  switch (s) {
    case RecvStatus::Ok: return "ok";
    case RecvStatus::Timeout: return "timeout";
    case RecvStatus::Down: return "down";
    case RecvStatus::Error: return "error";
  }
  return "?";
}

// Snapshot of a bus's counters (plain values). All counts since open.
struct BusCounters {
  std::uint64_t sent = 0;
  std::uint64_t received = 0;    // frames delivered to the caller (after filters)
  std::uint64_t dropped = 0;     // frames lost before we read them (SO_RXQ_OVFL / sim ring overrun)
  std::uint64_t errors = 0;      // syscall errors + CAN error frames (linux/can/error.h)
  std::uint64_t bad_frames = 0;  // wrong read size vs CAN_MTU, len > 8, FD frames, bad sends
  std::uint64_t tx_errors = 0;   // sends refused for a full TX queue
  std::uint64_t down_events = 0; // ENETDOWN seen
  // Error-frame classes decoded from can_id/data of CAN_ERR_FLAG frames (linux/can/error.h).
  std::uint64_t err_tx_timeout = 0;
  std::uint64_t err_lost_arbitration = 0;
  std::uint64_t err_controller = 0;      // CAN_ERR_CRTL (any)
  std::uint64_t err_warning = 0;         // CAN_ERR_CRTL_{RX,TX}_WARNING
  std::uint64_t err_passive = 0;         // CAN_ERR_CRTL_{RX,TX}_PASSIVE
  std::uint64_t err_rx_overflow = 0;     // CAN_ERR_CRTL_RX_OVERFLOW (controller FIFO)
  std::uint64_t err_protocol = 0;        // CAN_ERR_PROT
  std::uint64_t err_transceiver = 0;     // CAN_ERR_TRX
  std::uint64_t err_no_ack = 0;          // CAN_ERR_ACK
  std::uint64_t err_bus_off = 0;         // CAN_ERR_BUSOFF
  std::uint64_t err_bus_error = 0;       // CAN_ERR_BUSERROR
  std::uint64_t err_restarted = 0;       // CAN_ERR_RESTARTED
};

// Options shared by both backends. Defaults give vcan-like behaviour.
struct BusOptions {
  // Deliver this node's own sent frames back to it (CAN_RAW_RECV_OWN_MSGS; default off like the
  // kernel). Other nodes always see our frames (CAN_RAW_LOOPBACK stays on, as on vcan).
  bool receive_own = false;
  // sim only: model frame time at this bit rate [bit/s]; 0 = frames arrive instantly.
  // The first node that creates the segment fixes the rate; others must pass 0 or the same.
  std::uint32_t bitrate_bps = 0;
  // sim only: ring slots (power of two) when this node creates the segment.
  std::uint32_t sim_ring_frames = 4096;
  // sim only: busy-wait this long before sleeping on the futex in receive().
  std::chrono::microseconds sim_spin{20};
  // socketcan only: SO_RCVBUF request [bytes], 0 = kernel default.
  int socketcan_rcvbuf_bytes = 0;
};

// One CAN interface. See the threading contract above.
class CanBus {
 public:
  virtual ~CanBus() = default;
  CanBus(const CanBus&) = delete;
  CanBus& operator=(const CanBus&) = delete;

  // RT-safe. Queue one classic frame for transmission.
  [[nodiscard]] virtual SendStatus send(const can_frame& frame) noexcept = 0;
  // RT-safe. Wait until a frame passes the filters or `deadline` (absolute, steady clock).
  [[nodiscard]] virtual RecvStatus receive(can_frame& frame, Clock::time_point deadline) noexcept = 0;
  // Not RT. Kernel-style filters: a frame passes if any filter matches
  // ((id & mask) == (filter.can_id & mask), inverted with CAN_INV_FILTER). An empty span
  // receives nothing; never calling it receives everything (CAN_RAW default). Max 32 filters.
  [[nodiscard]] virtual bool set_filters(std::span<const can_filter> filters, std::string& error) = 0;
  // Any thread.
  [[nodiscard]] virtual BusCounters counters() const noexcept = 0;
  // Interface name: "vcan0" for socketcan, "sim:NAME" for sim.
  [[nodiscard]] virtual std::string_view name() const noexcept = 0;

  static constexpr std::size_t kMaxFilters = 32;

 protected:
  CanBus() = default;
};

// Open one bus. `name` is "socketcan:IFACE" or "sim:NAME" (exactly one interface).
// Returns nullptr and a human-readable `error` on failure. Not RT.
[[nodiscard]] std::unique_ptr<CanBus> open_bus(std::string_view name, const BusOptions& options,
                                               std::string& error);
// Open every interface of "socketcan:can0,can1,can2" or "sim:a,b,c" (one bus per interface, in
// order). Empty vector + `error` on failure (already opened buses are closed again).
[[nodiscard]] std::vector<std::unique_ptr<CanBus>> open_buses(std::string_view name,
                                                              const BusOptions& options,
                                                              std::string& error);

// Remove the shared-memory segment of "sim:NAME" (or plain NAME), e.g. a stale one with an old
// layout version. Nodes still attached keep working on the orphaned segment. Not RT.
bool unlink_sim_bus(std::string_view name, std::string& error);

// Helpers shared by the backends and the tests.
[[nodiscard]] inline bool filter_matches(const can_filter& f, canid_t id) noexcept {
  const bool match = (id & f.can_mask) == (f.can_id & f.can_mask & ~CAN_INV_FILTER);
  return (f.can_id & CAN_INV_FILTER) != 0U ? !match : match;
}
[[nodiscard]] inline can_frame make_frame(canid_t id, std::span<const std::uint8_t> data) noexcept {
  can_frame f{};
  f.can_id = id;
  f.len = static_cast<std::uint8_t>(data.size() > CAN_MAX_DLEN ? CAN_MAX_DLEN : data.size());
  for (std::size_t i = 0; i < f.len; ++i) f.data[i] = data[i];
  return f;
}

namespace detail {
// Single-writer counter: relaxed load+store (only the owning thread writes; readers anywhere).
inline void bump(std::atomic<std::uint64_t>& c, std::uint64_t n = 1) noexcept {
  c.store(c.load(std::memory_order_relaxed) + n, std::memory_order_relaxed);
}
// Atomic counter block backing BusCounters.
struct AtomicBusCounters {
  std::atomic<std::uint64_t> sent{0}, received{0}, dropped{0}, errors{0}, bad_frames{0},
      tx_errors{0}, down_events{0}, err_tx_timeout{0}, err_lost_arbitration{0}, err_controller{0},
      err_warning{0}, err_passive{0}, err_rx_overflow{0}, err_protocol{0}, err_transceiver{0},
      err_no_ack{0}, err_bus_off{0}, err_bus_error{0}, err_restarted{0};
  [[nodiscard]] BusCounters snapshot() const noexcept;
};
// Decode a CAN error frame (CAN_ERR_FLAG set; linux/can/error.h) into the counters.
void count_error_frame(AtomicBusCounters& c, const can_frame& f) noexcept;
}  // namespace detail

}  // namespace ff::drivers
