#pragma once
// Internal: backend factories behind open_bus() (can_bus.cpp). Not installed API.
#include "drivers/can_bus.hpp"

namespace ff::drivers::detail {
// `iface` without the "socketcan:" prefix, e.g. "vcan0".
std::unique_ptr<CanBus> open_socketcan(std::string_view iface, const BusOptions& options,
                                       std::string& error);
// `bus` without the "sim:" prefix, e.g. "demo".
std::unique_ptr<CanBus> open_sim(std::string_view bus, const BusOptions& options,
                                 std::string& error);
bool unlink_sim(std::string_view bus, std::string& error);
}  // namespace ff::drivers::detail
