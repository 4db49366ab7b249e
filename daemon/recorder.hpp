// The recorder: a non-RT thread that drains the cycle's telemetry ring every few ms and
// (while recording) writes every sample as log format v1 (docs/design.md; ffmodel reads it
// directly). It always drains, recording or not, so the ring never fills in normal use and
// it keeps the last `flight_samples` samples: when the mode turns to fault it writes them
// as a flight-recorder log next to the recordings.
//
// A write error (disk full: ENOSPC, a file-size limit: EFBIG, an I/O error) ends the
// recording loudly (review hole 11): the file is closed where it broke, rows stop counting,
// stats() says recording false, failed true and the error, failures() counts it (the pendant
// server makes a `recorder_failed` event of it), and a journal line at err names the file.
// start() is refused while the log folder has less than min_free_bytes free (statvfs): after
// a disk-full failure, until space is back.
//
// Losses are never silent: if the disk stalls, the thread stalls, the ring fills and the
// cycle's pushes fail (the cycle goes on; the ring counts the drops). The recorder sees the
// gap in the cycle counter, writes a `# gap: ...` comment line into the log at that point,
// and counts it in stats() (status shows it).
#pragma once

#include "daemon/control_api.hpp"
#include "daemon/recorder_control.hpp"
#include "log/log_v1.hpp"
#include "model/robot_model.hpp"
#include "rt/spsc_ring.hpp"

#include <atomic>
#include <cstdio>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

namespace ff::daemon {

class Recorder : public RecorderControl {
 public:
  using Ring = rt::SpscRing<TelemetrySample, 8192>;
  static constexpr std::uint64_t kDefaultMinFreeBytes = 16ull << 20;
  Recorder(Ring& telemetry, const model::Model& model, std::string log_dir, std::size_t flight_samples = 2000,
           std::uint64_t min_free_bytes = kDefaultMinFreeBytes);
  ~Recorder() override;

  void start_thread();
  void stop_thread();

  bool start(std::string* path_or_error) override;
  bool stop(std::string* path_or_error) override;
  RecorderStats stats() override;
  std::uint64_t failures() const noexcept override { return failures_.load(std::memory_order_relaxed); }
  void set_min_free_bytes(std::uint64_t b) { min_free_bytes_ = b; }

  // Drain once (the thread calls it in a loop; tests may call it directly).
  void drain();

 private:
  void write_sample(const TelemetrySample& s);
  void write_flight_log(std::uint64_t fault_seq);
  void fail(const std::string& what, int err);  // mu_ held: end the recording on a write error
  std::unique_ptr<log::LogWriter> open_log(const std::string& path, std::FILE** file, std::string* error) const;

  Ring& ring_;
  const model::Model& model_;
  std::string dir_;
  std::size_t flight_samples_;
  std::atomic<std::uint64_t> min_free_bytes_;
  std::atomic<std::uint64_t> failures_{0};
  std::thread thread_;
  std::atomic<bool> run_{false};

  void publish();  // mu_ held: stats_ -> published_ (what stats() returns)
  mutable std::mutex stats_mu_;  // guards published_ only, held for a copy: stats() never waits for disk I/O
  RecorderStats published_;
  std::mutex mu_;  // guards everything below (non-RT threads only)
  std::FILE* file_ = nullptr;
  std::unique_ptr<log::LogWriter> writer_;
  RecorderStats stats_;
  std::deque<TelemetrySample> recent_;
  std::uint64_t last_seq_ = 0;
  Mode last_mode_ = Mode::disabled;
  std::int64_t t0_ns_ = 0;
};

}  // namespace ff::daemon
