#include "daemon/recorder.hpp"

#include <cerrno>
#include <chrono>
#include <cstring>
#include <ctime>
#include <sys/stat.h>

namespace ff::daemon {
namespace {

std::string timestamp() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  localtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y%m%d-%H%M%S", &tm);
  return buf;
}

log::LogColumns columns(int joints) {
  log::LogColumns c;
  c.joints = joints;
  c.effort_kind = log::EffortKind::current_A;
  c.temp = true;
  c.tau_cmd = true;
  c.mode = true;
  c.seq = true;
  return c;
}

// One log row of a telemetry sample, time relative to t0_ns.
log::LogRow to_row(const TelemetrySample& s, std::int64_t t0_ns) {
  const auto n = static_cast<size_t>(s.joints);
  log::LogRow row;
  row.t_s = static_cast<double>(s.t_ns - t0_ns) * 1e-9;
  row.q_rad = {s.q.data(), n};
  row.dq_rad_s = {s.dq.data(), n};
  row.effort = {s.current_A.data(), n};
  row.temp_C = {s.temp_C.data(), n};
  row.tau_cmd_Nm = {s.tau_cmd_Nm.data(), n};
  row.mode = mode_name(s.mode);
  row.seq = static_cast<std::int64_t>(s.seq);
  return row;
}

}  // namespace

Recorder::Recorder(Ring& telemetry, const model::Model& model, std::string log_dir, std::size_t flight_samples)
    : ring_(telemetry), model_(model), dir_(std::move(log_dir)), flight_samples_(flight_samples) {}

Recorder::~Recorder() {
  stop_thread();
  std::string ignore;
  stop(&ignore);
}

void Recorder::start_thread() {
  run_ = true;
  thread_ = std::thread([this] {
    while (run_.load(std::memory_order_relaxed)) {
      drain();
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    drain();
  });
}

void Recorder::stop_thread() {
  run_ = false;
  if (thread_.joinable()) thread_.join();
}

std::unique_ptr<log::LogWriter> Recorder::open_log(const std::string& path, std::FILE** file, std::string* error) const {
  std::FILE* f = std::fopen(path.c_str(), "wx");  // never overwrite
  if (f == nullptr) {
    *error = "cannot create " + path + ": " + std::strerror(errno);
    return nullptr;
  }
  std::setvbuf(f, nullptr, _IOFBF, 1 << 20);
  std::map<std::string, std::string> meta{{"rate_hz", "1000"}, {"robot", model_.name()}, {"source", "forcefreed recorder"}};
  *file = f;
  return std::make_unique<log::LogWriter>(f, columns(model_.joints()), meta);
}

bool Recorder::start(std::string* out) {
  std::lock_guard lock(mu_);
  if (file_ != nullptr) {
    *out = "already recording to " + stats_.path;
    return false;
  }
  ::mkdir(dir_.c_str(), 0750);
  const std::string path = dir_ + "/forcefree-" + timestamp() + ".csv";
  std::FILE* f = nullptr;
  auto w = open_log(path, &f, out);
  if (!w) return false;
  file_ = f;
  writer_ = std::move(w);
  stats_.recording = true;
  stats_.path = path;
  stats_.rows = 0;
  t0_ns_ = 0;
  *out = path;
  return true;
}

bool Recorder::stop(std::string* out) {
  std::lock_guard lock(mu_);
  if (file_ == nullptr) {
    *out = "not recording";
    return false;
  }
  writer_.reset();
  const bool ok = std::fclose(file_) == 0;
  file_ = nullptr;
  stats_.recording = false;
  *out = stats_.path;
  if (!ok) stats_.error = "close failed: " + std::string(std::strerror(errno));
  return ok;
}

RecorderStats Recorder::stats() {
  std::lock_guard lock(mu_);
  return stats_;
}

void Recorder::write_sample(const TelemetrySample& s) {
  if (!writer_) return;
  if (t0_ns_ == 0) t0_ns_ = s.t_ns;
  try {
    writer_->write(to_row(s, t0_ns_));
    ++stats_.rows;
  } catch (const std::exception& e) {
    stats_.error = e.what();
  }
}

void Recorder::write_flight_log(std::uint64_t fault_seq) {
  const std::string path = dir_ + "/flight-" + timestamp() + "-seq" + std::to_string(fault_seq) + ".csv";
  ::mkdir(dir_.c_str(), 0750);
  std::FILE* f = nullptr;
  std::string err;
  auto w = open_log(path, &f, &err);
  if (!w) {
    stats_.error = err;
    return;
  }
  const std::int64_t t0 = recent_.empty() ? 0 : recent_.front().t_ns;
  for (const TelemetrySample& s : recent_) {
    try {
      w->write(to_row(s, t0));
    } catch (const std::exception& e) {
      stats_.error = e.what();
      break;
    }
  }
  w.reset();
  std::fclose(f);
  ++stats_.flight_logs;
  stats_.last_flight_log = path;
}

void Recorder::drain() {
  std::lock_guard lock(mu_);
  TelemetrySample s;
  while (ring_.pop(s)) {
    if (last_seq_ != 0 && s.seq != last_seq_ + 1 && s.seq > last_seq_) {
      const std::uint64_t lost = s.seq - last_seq_ - 1;
      stats_.dropped += lost;
      ++stats_.gaps;
      if (file_ != nullptr)
        std::fprintf(file_, "# gap: %llu samples lost before seq %llu (telemetry ring full: the disk or this thread stalled)\n",
                     static_cast<unsigned long long>(lost), static_cast<unsigned long long>(s.seq));
    }
    last_seq_ = s.seq;
    recent_.push_back(s);
    if (recent_.size() > flight_samples_) recent_.pop_front();
    write_sample(s);
    if (s.mode == Mode::fault && last_mode_ != Mode::fault) write_flight_log(s.seq);
    last_mode_ = s.mode;
  }
  if (file_ != nullptr) {
    std::fflush(file_);
    const long pos = std::ftell(file_);
    if (pos > 0) stats_.bytes = static_cast<std::uint64_t>(pos);
  }
}

}  // namespace ff::daemon
