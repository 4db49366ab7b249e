#include "daemon/recorder.hpp"

#include "daemon/journal.hpp"

#include <cerrno>
#include <chrono>
#include <cstring>
#include <ctime>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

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
  c.tau_ext_est = true;  // issue 11: the estimates next to what they explain
  c.tau_ext_band = true;  // and the band the estimate claims (ffmodel compare scores its coverage)
  c.wrench_est = true;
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
  row.tau_ext_est_Nm = {s.tau_ext_est_Nm.data(), n};
  row.tau_ext_band_Nm = {s.tau_ext_band_Nm.data(), n};
  row.wrench_est = {s.wrench_est.data(), s.wrench_est.size()};
  row.mode = mode_name(s.mode);
  row.seq = static_cast<std::int64_t>(s.seq);
  return row;
}

// Free bytes for an unprivileged writer in dir; false if it cannot be asked.
bool free_bytes(const std::string& dir, std::uint64_t& out) {
  struct statvfs v {};
  if (::statvfs(dir.c_str(), &v) != 0) return false;
  out = static_cast<std::uint64_t>(v.f_bavail) * static_cast<std::uint64_t>(v.f_frsize);
  return true;
}

std::string mib(std::uint64_t b) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f MiB", static_cast<double>(b) / (1024.0 * 1024.0));
  return buf;
}

}  // namespace

Recorder::Recorder(Ring& telemetry, const model::Model& model, std::string log_dir, std::size_t flight_samples,
                   std::uint64_t min_free_bytes)
    : ring_(telemetry), model_(model), dir_(std::move(log_dir)), flight_samples_(flight_samples), min_free_bytes_(min_free_bytes) {}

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
  std::uint64_t avail = 0;
  const std::uint64_t need = min_free_bytes_.load(std::memory_order_relaxed);
  if (free_bytes(dir_, avail)) {
    stats_.free_bytes = avail;
    if (avail < need) {
      *out = "disk full: " + mib(avail) + " free in " + dir_ + ", recording needs at least " + mib(need) +
             (stats_.failed ? " (the last recording failed: " + stats_.error + ")" : "");
      return false;
    }
  }
  // A second recording within the same second gets a suffix (files are never overwritten).
  const std::string stem = dir_ + "/forcefree-" + timestamp();
  std::string path = stem + ".csv";
  for (int k = 1; k < 100 && ::access(path.c_str(), F_OK) == 0; ++k) path = stem + "-" + std::to_string(k) + ".csv";
  std::FILE* f = nullptr;
  auto w = open_log(path, &f, out);
  if (!w) return false;
  file_ = f;
  writer_ = std::move(w);
  stats_.recording = true;
  stats_.failed = false;
  stats_.error.clear();
  stats_.path = path;
  stats_.rows = 0;
  stats_.bytes = 0;
  t0_ns_ = 0;
  *out = path;
  publish();
  return true;
}

bool Recorder::stop(std::string* out) {
  std::lock_guard lock(mu_);
  if (file_ == nullptr) {
    *out = stats_.failed ? "not recording: the recording failed: " + stats_.error : "not recording";
    return false;
  }
  writer_.reset();
  errno = 0;
  const bool flushed = std::fflush(file_) == 0 && std::ferror(file_) == 0;
  const int err = errno;
  const bool ok = std::fclose(file_) == 0 && flushed;
  file_ = nullptr;
  stats_.recording = false;
  *out = stats_.path;
  if (!ok) {
    stats_.failed = true;
    stats_.error = "closing " + stats_.path + ": " + std::strerror(err != 0 ? err : errno) + " (the log may be incomplete)";
    failures_.fetch_add(1, std::memory_order_relaxed);
    std::fprintf(stderr, "%sforcefreed: recorder: FAILED: %s\n", journal_prefix(3), stats_.error.c_str());
    *out = stats_.error;
  }
  publish();
  return ok;
}

RecorderStats Recorder::stats() {
  std::lock_guard lock(stats_mu_);
  return published_;
}

void Recorder::publish() {
  std::lock_guard lock(stats_mu_);
  published_ = stats_;
}

void Recorder::fail(const std::string& what, int err) {
  if (file_ == nullptr) return;
  const std::string reason = what + ": " + (err != 0 ? std::strerror(err) : "write error");
  writer_.reset();
  std::fclose(file_);  // what reached the file stays; the error is already known
  file_ = nullptr;
  struct stat st {};
  if (::stat(stats_.path.c_str(), &st) == 0) stats_.bytes = static_cast<std::uint64_t>(st.st_size);
  stats_.recording = false;
  stats_.failed = true;
  stats_.error = reason + " after " + std::to_string(stats_.rows) + " rows; recording stopped, " + stats_.path + " ends there";
  std::uint64_t avail = 0;
  if (free_bytes(dir_, avail)) stats_.free_bytes = avail;
  failures_.fetch_add(1, std::memory_order_relaxed);
  std::fprintf(stderr, "%sforcefreed: recorder: FAILED: %s\n", journal_prefix(3), stats_.error.c_str());
  publish();
}

void Recorder::write_sample(const TelemetrySample& s) {
  if (!writer_) return;
  if (t0_ns_ == 0) t0_ns_ = s.t_ns;
  errno = 0;
  try {
    writer_->write(to_row(s, t0_ns_));
  } catch (const std::exception& e) {
    fail(std::string("writing ") + stats_.path + " (" + e.what() + ")", errno);
    return;
  }
  if (std::ferror(file_) != 0) {  // a buffered write that failed earlier
    fail("writing " + stats_.path, errno);
    return;
  }
  ++stats_.rows;
}

void Recorder::write_flight_log(std::uint64_t fault_seq) {
  const std::string path = dir_ + "/flight-" + timestamp() + "-seq" + std::to_string(fault_seq) + ".csv";
  ::mkdir(dir_.c_str(), 0750);
  std::FILE* f = nullptr;
  std::string err;
  auto w = open_log(path, &f, &err);
  if (!w) {
    stats_.error = "flight log: " + err;
    std::fprintf(stderr, "%sforcefreed: recorder: FAILED: %s\n", journal_prefix(3), stats_.error.c_str());
    return;
  }
  const std::int64_t t0 = recent_.empty() ? 0 : recent_.front().t_ns;
  bool ok = true;
  for (const TelemetrySample& s : recent_) {
    try {
      w->write(to_row(s, t0));
    } catch (const std::exception& e) {
      ok = false;
      break;
    }
  }
  w.reset();
  errno = 0;
  ok = std::fflush(f) == 0 && std::ferror(f) == 0 && ok;
  const int err_no = errno;
  if (std::fclose(f) != 0) ok = false;
  if (!ok) {
    stats_.error = "flight log " + path + ": " + (err_no != 0 ? std::strerror(err_no) : "write error") + " (incomplete)";
    std::fprintf(stderr, "%sforcefreed: recorder: FAILED: %s\n", journal_prefix(3), stats_.error.c_str());
  }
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
    errno = 0;
    if (std::fflush(file_) != 0 || std::ferror(file_) != 0) {
      fail("writing " + stats_.path, errno);
      return;
    }
    const long pos = std::ftell(file_);
    if (pos > 0) stats_.bytes = static_cast<std::uint64_t>(pos);
  }
  publish();
}

}  // namespace ff::daemon
