// open_bus()/open_buses() name parsing, shared counter helpers, error-frame decoding.
#include "drivers/can_bus.hpp"

#include <linux/can/error.h>

#include "drivers/backends.hpp"

namespace ff::drivers {

namespace detail {

BusCounters AtomicBusCounters::snapshot() const noexcept {
  constexpr auto r = std::memory_order_relaxed;
  BusCounters s;
  s.sent = sent.load(r);
  s.received = received.load(r);
  s.dropped = dropped.load(r);
  s.errors = errors.load(r);
  s.bad_frames = bad_frames.load(r);
  s.tx_errors = tx_errors.load(r);
  s.down_events = down_events.load(r);
  s.err_tx_timeout = err_tx_timeout.load(r);
  s.err_lost_arbitration = err_lost_arbitration.load(r);
  s.err_controller = err_controller.load(r);
  s.err_warning = err_warning.load(r);
  s.err_passive = err_passive.load(r);
  s.err_rx_overflow = err_rx_overflow.load(r);
  s.err_protocol = err_protocol.load(r);
  s.err_transceiver = err_transceiver.load(r);
  s.err_no_ack = err_no_ack.load(r);
  s.err_bus_off = err_bus_off.load(r);
  s.err_bus_error = err_bus_error.load(r);
  s.err_restarted = err_restarted.load(r);
  return s;
}

// linux/can/error.h: the error class is in can_id (CAN_ERR_*), details in data[0..7]
// (data[1] controller status CAN_ERR_CRTL_*, data[2..3] protocol, data[4] transceiver).
void count_error_frame(AtomicBusCounters& c, const can_frame& f) noexcept {
  const canid_t cls = f.can_id & CAN_ERR_MASK;
  bump(c.errors);
  if ((cls & CAN_ERR_TX_TIMEOUT) != 0U) bump(c.err_tx_timeout);
  if ((cls & CAN_ERR_LOSTARB) != 0U) bump(c.err_lost_arbitration);
  if ((cls & CAN_ERR_CRTL) != 0U) {
    bump(c.err_controller);
    const std::uint8_t d1 = f.data[1];
    if ((d1 & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) != 0U) bump(c.err_warning);
    if ((d1 & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0U) bump(c.err_passive);
    if ((d1 & CAN_ERR_CRTL_RX_OVERFLOW) != 0U) bump(c.err_rx_overflow);
  }
  if ((cls & CAN_ERR_PROT) != 0U) bump(c.err_protocol);
  if ((cls & CAN_ERR_TRX) != 0U) bump(c.err_transceiver);
  if ((cls & CAN_ERR_ACK) != 0U) bump(c.err_no_ack);
  if ((cls & CAN_ERR_BUSOFF) != 0U) bump(c.err_bus_off);
  if ((cls & CAN_ERR_BUSERROR) != 0U) bump(c.err_bus_error);
  if ((cls & CAN_ERR_RESTARTED) != 0U) bump(c.err_restarted);
}

}  // namespace detail

namespace {
constexpr std::string_view kSocketcan = "socketcan:";
constexpr std::string_view kSim = "sim:";

std::vector<std::string_view> split_list(std::string_view s) {
  std::vector<std::string_view> out;
  while (true) {
    const auto comma = s.find(',');
    out.push_back(s.substr(0, comma));
    if (comma == std::string_view::npos) break;
    s.remove_prefix(comma + 1);
  }
  return out;
}
}  // namespace

std::vector<std::unique_ptr<CanBus>> open_buses(std::string_view name, const BusOptions& options,
                                                std::string& error) {
  std::vector<std::unique_ptr<CanBus>> buses;
  const bool is_socketcan = name.starts_with(kSocketcan);
  const bool is_sim = name.starts_with(kSim);
  if (!is_socketcan && !is_sim) {
    error = "bus '" + std::string(name) + "': expected socketcan:IFACE[,IFACE...] or sim:NAME[,NAME...]";
    return {};
  }
  const auto list = name.substr(is_sim ? kSim.size() : kSocketcan.size());
  for (const auto item : split_list(list)) {
    if (item.empty()) {
      error = "bus '" + std::string(name) + "': empty interface name in list";
      return {};
    }
    auto bus = is_sim ? detail::open_sim(item, options, error)
                      : detail::open_socketcan(item, options, error);
    if (!bus) return {};
    buses.push_back(std::move(bus));
  }
  return buses;
}

std::unique_ptr<CanBus> open_bus(std::string_view name, const BusOptions& options,
                                 std::string& error) {
  if (name.find(',') != std::string_view::npos) {
    error = "bus '" + std::string(name) + "' names several interfaces: use open_buses()";
    return nullptr;
  }
  auto buses = open_buses(name, options, error);
  if (buses.empty()) return nullptr;
  return std::move(buses.front());
}

bool unlink_sim_bus(std::string_view name, std::string& error) {
  if (name.starts_with(kSim)) name.remove_prefix(kSim.size());
  return detail::unlink_sim(name, error);
}

}  // namespace ff::drivers
