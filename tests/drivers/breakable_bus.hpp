#pragma once
// A bus that can be switched to report Down, around a real one: as a raw CAN socket on an
// interface that is down (`ip link set ... down`: ENETDOWN on every send, and on receive as
// the socket's pending error). Test support for the master's link state and the daemon's
// bus_down fault (tests/drivers/master_test.cpp, master_drive_io_test.cpp).
#include <atomic>
#include <memory>

#include "drivers/can_bus.hpp"

namespace ff::drivers::testing {

// receive_down false: while down, receive() still delivers what the inner bus has (the frames
// a socket's queue holds from before the down), only send() reports Down.
class BreakableBus final : public CanBus {
 public:
  BreakableBus(std::unique_ptr<CanBus> inner, std::atomic<bool>& down, bool receive_down = true)
      : inner_(std::move(inner)), down_(down), receive_down_(receive_down) {}
  SendStatus send(const can_frame& f) noexcept override { return down_.load() ? SendStatus::Down : inner_->send(f); }
  RecvStatus receive(can_frame& f, Clock::time_point d) noexcept override {
    return down_.load() && receive_down_ ? RecvStatus::Down : inner_->receive(f, d);
  }
  bool set_filters(std::span<const can_filter> fl, std::string& e) override { return inner_->set_filters(fl, e); }
  BusCounters counters() const noexcept override { return inner_->counters(); }
  std::string_view name() const noexcept override { return inner_->name(); }

 private:
  std::unique_ptr<CanBus> inner_;
  std::atomic<bool>& down_;
  bool receive_down_;
};

}  // namespace ff::drivers::testing
