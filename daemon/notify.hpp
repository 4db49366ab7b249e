// sd_notify client for forcefreed (systemd's notification protocol, sd_notify(3), through
// libsystemd). The unit (systemd/forcefreed.service) is Type=notify, NotifyAccess=main,
// WatchdogSec=1s: systemd considers the daemon started only after notify_ready(), and kills
// and restarts it when WATCHDOG=1 stops arriving for longer than the watchdog interval.
//
// Threading: NOT RT-safe. Every call opens a datagram socket, formats a message and sends
// it (system calls, allocation). Call only from a non-RT thread (the systemd notifier
// thread): the RT cycle publishes its health through an atomic that the notifier reads,
// and the notifier calls notify_watchdog() only while that health is good, at half the
// interval watchdog_enabled() reports (sd_watchdog_enabled(3) recommends half).
// Thread-safe: the functions keep no state of their own and may be called concurrently.
//
// Not under systemd (no $NOTIFY_SOCKET): every notify_* call is a no-op and
// watchdog_enabled() returns false. Send failures are ignored: a lost READY=1 makes systemd
// fail the start after TimeoutStartSec=, a lost WATCHDOG=1 is covered by the next one.
#pragma once

#include <chrono>
#include <string_view>

namespace ff::daemon {

// READY=1: configuration loaded, bus up, drives in `disabled`, sockets listening.
void notify_ready();

// STATUS=TEXT: one line for `systemctl status` (newlines are replaced by spaces).
void notify_status(std::string_view text);

// WATCHDOG=1: the RT cycle is healthy. Send at half the interval from watchdog_enabled().
void notify_watchdog();

// STOPPING=1: shutdown has begun (drives being disabled, brakes engaging).
void notify_stopping();

// True when systemd expects WATCHDOG=1 from this process ($WATCHDOG_USEC set and
// $WATCHDOG_PID unset or ours); then *interval (if not null) is the watchdog timeout.
bool watchdog_enabled(std::chrono::microseconds* interval);

}  // namespace ff::daemon
