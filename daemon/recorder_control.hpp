// What the pendant server needs of the recorder (record start|stop, status). Implemented
// by daemon/recorder.hpp. Not RT; called on the server thread, returns promptly.
#pragma once

#include <cstdint>
#include <string>

namespace ff::daemon {

struct RecorderStats {
  bool recording = false;
  std::string path;                 // current or last log file
  std::uint64_t rows = 0;           // samples written to it
  std::uint64_t dropped = 0;        // samples lost since start (telemetry ring full)
  std::uint64_t bytes = 0;          // size of the current/last log
  std::uint64_t gaps = 0;           // places where samples were lost (marked in the log)
  std::uint64_t flight_logs = 0;    // flight-recorder logs written on faults
  std::string last_flight_log;
  std::string error;                // last write error, empty if none
  bool failed = false;              // the last recording ended on a write error (disk full...)
  std::uint64_t failures = 0;       // recordings ended by a write error since start
  std::uint64_t free_bytes = 0;     // free space in the log folder (statvfs), at the last check
};

class RecorderControl {
 public:
  virtual ~RecorderControl() = default;
  // true: recording, *path_or_error = the log file; false: *path_or_error = why not.
  virtual bool start(std::string* path_or_error) = 0;
  // true: stopped, *path_or_error = the closed log file; false: why not (e.g. not recording).
  virtual bool stop(std::string* path_or_error) = 0;
  virtual RecorderStats stats() = 0;
  // Recordings ended by a write error so far (any thread, lock-free): the pendant server
  // turns a change into a `recorder_failed` event.
  virtual std::uint64_t failures() const noexcept { return 0; }
};

}  // namespace ff::daemon
