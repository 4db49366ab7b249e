// The recorder: a non-RT thread that drains the cycle's telemetry ring every few ms and
// (while recording) writes every sample as log format v1 (DESIGN.md; ffmodel reads it
// directly). It always drains, recording or not, so the ring never fills in normal use and
// it keeps the last `flight_samples` samples: when the mode turns to fault it writes them
// as a flight-recorder log next to the recordings.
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
  Recorder(Ring& telemetry, const model::Model& model, std::string log_dir, std::size_t flight_samples = 2000);
  ~Recorder() override;

  void start_thread();
  void stop_thread();

  bool start(std::string* path_or_error) override;
  bool stop(std::string* path_or_error) override;
  RecorderStats stats() override;

  // Drain once (the thread calls it in a loop; tests may call it directly).
  void drain();

 private:
  void write_sample(const TelemetrySample& s);
  void write_flight_log(std::uint64_t fault_seq);
  std::unique_ptr<log::LogWriter> open_log(const std::string& path, std::FILE** file, std::string* error) const;

  Ring& ring_;
  const model::Model& model_;
  std::string dir_;
  std::size_t flight_samples_;
  std::thread thread_;
  std::atomic<bool> run_{false};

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
