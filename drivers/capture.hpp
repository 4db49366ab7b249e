#pragma once
// Frame capture for `--capture FILE`: pcap (LINKTYPE_CAN_SOCKETCAN = 227) for *.pcap, candump
// log lines "(1700000000.123456) vcan0 123#DEADBEEF" for *.log.
//
// Threads: tap() is RT-safe for ONE producer thread (the cycle): it copies the frame and a
// CLOCK_REALTIME stamp into an SPSC ring (full ring = frame dropped, counted). A writer thread
// owned by Capture drains the ring to the file. open()/close()/add_interface() are not RT.
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "drivers/can_bus.hpp"
#include "rt/spsc_ring.hpp"

namespace ff::drivers {

enum class CaptureFormat : std::uint8_t { Pcap, CandumpLog };
enum class Direction : std::uint8_t { Rx, Tx };

class Capture {
 public:
  // Format from the extension (.pcap / .log); anything else is an error. Not RT.
  static std::unique_ptr<Capture> open(const std::string& path, std::string& error);
  ~Capture();
  Capture(const Capture&) = delete;
  Capture& operator=(const Capture&) = delete;

  // Not RT, before tapping: name for the candump log's interface column; returns its index.
  std::uint8_t add_interface(std::string_view name);
  // RT-safe, single producer. false if the ring was full (counted in dropped()).
  bool tap(const can_frame& frame, std::uint8_t iface, Direction dir) noexcept;
  // Not RT: drain, flush and close; false + error if any write failed.
  bool close(std::string& error);

  [[nodiscard]] std::uint64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }
  [[nodiscard]] std::uint64_t written() const noexcept { return written_.load(std::memory_order_relaxed); }
  [[nodiscard]] CaptureFormat format() const noexcept { return format_; }

  struct Record {
    can_frame frame;
    std::int64_t realtime_ns;
    std::uint8_t iface;
    Direction dir;
  };

 private:
  Capture() = default;
  void run() noexcept;
  void write_record(const Record& r) noexcept;

  std::FILE* file_ = nullptr;
  CaptureFormat format_ = CaptureFormat::Pcap;
  std::vector<std::string> ifaces_;
  rt::SpscRing<Record, 8192> ring_;
  std::thread writer_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> write_failed_{false};
  std::atomic<std::uint64_t> dropped_{0};
  std::atomic<std::uint64_t> written_{0};
  bool closed_ = false;
};

// Decorator: taps every frame sent and received through `inner` into `capture` (which must
// outlive it). Same threading contract as any CanBus; the taps come from the bus's thread.
[[nodiscard]] std::unique_ptr<CanBus> make_capturing_bus(std::unique_ptr<CanBus> inner, Capture& capture);

}  // namespace ff::drivers
