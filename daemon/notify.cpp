// sd_notify client: see notify.hpp. Thin wrappers over libsystemd's sd_notify(3) and
// sd_watchdog_enabled(3); libsystemd already implements the protocol details (a datagram
// to $NOTIFY_SOCKET, '@' meaning the abstract namespace, credentials for NotifyAccess=main).
#include "daemon/notify.hpp"

#include <systemd/sd-daemon.h>

#include <cstdint>
#include <string>

namespace ff::daemon {
namespace {

// unset_environment = 0: keep $NOTIFY_SOCKET so that later notifications still reach systemd.
void send(const char* message) { (void)sd_notify(0, message); }

}  // namespace

void notify_ready() { send("READY=1"); }

void notify_status(std::string_view text) {
  // The protocol is newline-separated VAR=VALUE assignments: a newline inside the text
  // would end STATUS= early and start a new (bogus) assignment.
  std::string message = "STATUS=";
  message.reserve(message.size() + text.size());
  for (const char c : text) message.push_back(c == '\n' || c == '\r' ? ' ' : c);
  send(message.c_str());
}

void notify_watchdog() { send("WATCHDOG=1"); }

void notify_stopping() { send("STOPPING=1"); }

bool watchdog_enabled(std::chrono::microseconds* interval) {
  std::uint64_t usec = 0;
  // > 0: enabled for this process; 0: not enabled (or WATCHDOG_PID is another process);
  // < 0: malformed environment, treated as not enabled.
  if (sd_watchdog_enabled(0, &usec) <= 0) return false;
  if (interval != nullptr) *interval = std::chrono::microseconds(static_cast<std::int64_t>(usec));
  return true;
}

}  // namespace ff::daemon
