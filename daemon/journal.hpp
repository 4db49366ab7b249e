// sd-daemon(3) priority prefixes for forcefreed's stderr lines: "<3>" err (faults), "<4>"
// warning, "<5>" notice, "<6>" info. journald strips the prefix and files the line at that
// priority, so `journalctl -u forcefreed -p err` lists the faults. The prefix is written only
// when stderr is the journal (systemd.exec(5): $JOURNAL_STREAM = "DEVICE:INODE" of stderr);
// on a terminal or in a test's pipe the lines stay plain. Not RT (reads the environment once).
#pragma once

#include <sys/stat.h>

#include <cstdio>
#include <cstdlib>
#include <string>

namespace ff::daemon {

inline bool stderr_is_journal() noexcept {
  static const bool journal = [] {
    const char* js = std::getenv("JOURNAL_STREAM");
    struct stat st {};
    if (js == nullptr || ::fstat(2, &st) != 0) return false;
    unsigned long long dev = 0, ino = 0;
    if (std::sscanf(js, "%llu:%llu", &dev, &ino) != 2) return false;
    return dev == static_cast<unsigned long long>(st.st_dev) && ino == static_cast<unsigned long long>(st.st_ino);
  }();
  return journal;
}

// "<N>" for syslog priority N (0..7) when stderr is the journal, else "".
inline const char* journal_prefix(int priority) noexcept {
  static constexpr const char* kPrefix[8] = {"<0>", "<1>", "<2>", "<3>", "<4>", "<5>", "<6>", "<7>"};
  if (!stderr_is_journal() || priority < 0 || priority > 7) return "";
  return kPrefix[priority];
}

}  // namespace ff::daemon
