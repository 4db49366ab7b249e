#include "drivers/capture.hpp"

#include <time.h>

#include <cerrno>
#include <cstring>

namespace ff::drivers {

namespace {
constexpr std::uint32_t kPcapMagicUs = 0xA1B2C3D4;  // microsecond time stamps, host byte order
constexpr std::uint32_t kLinktypeCanSocketcan = 227;
constexpr std::uint32_t kCanFrameBytes = 16;

void put32(std::uint8_t* p, std::uint32_t v) { std::memcpy(p, &v, 4); }  // host order (pcap)
void put16(std::uint8_t* p, std::uint16_t v) { std::memcpy(p, &v, 2); }
}  // namespace

std::unique_ptr<Capture> Capture::open(const std::string& path, std::string& error) {
  CaptureFormat fmt;
  if (path.ends_with(".pcap")) {
    fmt = CaptureFormat::Pcap;
  } else if (path.ends_with(".log")) {
    fmt = CaptureFormat::CandumpLog;
  } else {
    error = "capture " + path + ": extension must be .pcap (LINKTYPE_CAN_SOCKETCAN) or .log (candump)";
    return nullptr;
  }
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) {
    error = "capture " + path + ": " + std::strerror(errno);
    return nullptr;
  }
  auto c = std::unique_ptr<Capture>(new Capture());
  c->file_ = f;
  c->format_ = fmt;
  if (fmt == CaptureFormat::Pcap) {
    // pcap global header: magic, version 2.4, thiszone 0, sigfigs 0, snaplen, linktype.
    std::uint8_t h[24] = {};
    put32(h, kPcapMagicUs);
    put16(h + 4, 2);
    put16(h + 6, 4);
    put32(h + 16, 65535);
    put32(h + 20, kLinktypeCanSocketcan);
    if (std::fwrite(h, sizeof h, 1, f) != 1) {
      error = "capture " + path + ": " + std::strerror(errno);
      (void)std::fclose(f);
      c->file_ = nullptr;
      return nullptr;
    }
  }
  c->writer_ = std::thread([p = c.get()] { p->run(); });
  return c;
}

Capture::~Capture() {
  std::string ignored;
  (void)close(ignored);
}

std::uint8_t Capture::add_interface(std::string_view name) {
  ifaces_.emplace_back(name);
  return static_cast<std::uint8_t>(ifaces_.size() - 1);
}

bool Capture::tap(const can_frame& frame, std::uint8_t iface, Direction dir) noexcept {
  timespec ts{};
  (void)clock_gettime(CLOCK_REALTIME, &ts);  // vDSO; cannot fail with a valid clock id
  const Record r{frame, static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000LL + ts.tv_nsec, iface, dir};
  if (ring_.push(r)) return true;
  dropped_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void Capture::write_record(const Record& r) noexcept {
  const auto sec = static_cast<std::uint64_t>(r.realtime_ns / 1'000'000'000LL);
  const auto usec = static_cast<std::uint32_t>((r.realtime_ns % 1'000'000'000LL) / 1000);
  bool ok = true;
  if (format_ == CaptureFormat::Pcap) {
    std::uint8_t rec[16 + kCanFrameBytes] = {};
    put32(rec, static_cast<std::uint32_t>(sec));
    put32(rec + 4, usec);
    put32(rec + 8, kCanFrameBytes);
    put32(rec + 12, kCanFrameBytes);
    // LINKTYPE_CAN_SOCKETCAN: can_id (with EFF/RTR/ERR flags) in NETWORK byte order, then
    // payload length, padding, reserved, len8_dlc, data[8].
    const std::uint32_t id = r.frame.can_id;
    rec[16] = static_cast<std::uint8_t>(id >> 24);
    rec[17] = static_cast<std::uint8_t>(id >> 16);
    rec[18] = static_cast<std::uint8_t>(id >> 8);
    rec[19] = static_cast<std::uint8_t>(id);
    rec[20] = r.frame.len;
    rec[23] = r.frame.len8_dlc;
    std::memcpy(rec + 24, r.frame.data, 8);
    ok = std::fwrite(rec, sizeof rec, 1, file_) == 1;
  } else {
    // candump -l: "(sec.usec) iface ID#DATA"; 3 hex digits for 11-bit ids, 8 for 29-bit and
    // error frames (flags included), "R" for remote frames.
    char line[96];
    const char* iface = r.iface < ifaces_.size() ? ifaces_[r.iface].c_str() : "can";
    int n;
    const canid_t id = r.frame.can_id;
    if ((id & (CAN_EFF_FLAG | CAN_ERR_FLAG)) != 0U) {
      n = std::snprintf(line, sizeof line, "(%010llu.%06u) %s %08X#", static_cast<unsigned long long>(sec), usec, iface,
                        static_cast<unsigned>(id & (CAN_EFF_MASK | CAN_ERR_FLAG)));
    } else {
      n = std::snprintf(line, sizeof line, "(%010llu.%06u) %s %03X#", static_cast<unsigned long long>(sec), usec, iface,
                        static_cast<unsigned>(id & CAN_SFF_MASK));
    }
    if (n < 0) n = 0;
    auto pos = static_cast<std::size_t>(n);
    if ((id & CAN_RTR_FLAG) != 0U) {
      line[pos++] = 'R';
    } else {
      static constexpr char kHex[] = "0123456789ABCDEF";
      for (unsigned i = 0; i < r.frame.len && i < 8; ++i) {
        line[pos++] = kHex[r.frame.data[i] >> 4];
        line[pos++] = kHex[r.frame.data[i] & 0xF];
      }
    }
    line[pos++] = '\n';
    ok = std::fwrite(line, pos, 1, file_) == 1;
  }
  if (!ok) write_failed_.store(true, std::memory_order_relaxed);
  written_.fetch_add(1, std::memory_order_relaxed);
}

void Capture::run() noexcept {
  Record r{};
  for (;;) {
    bool any = false;
    while (ring_.pop(r)) {
      write_record(r);
      any = true;
    }
    if (!any) {
      if (stop_.load(std::memory_order_acquire)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  }
  while (ring_.pop(r)) write_record(r);
}

bool Capture::close(std::string& error) {
  if (closed_) return !write_failed_.load(std::memory_order_relaxed);
  closed_ = true;
  stop_.store(true, std::memory_order_release);
  if (writer_.joinable()) writer_.join();
  bool ok = !write_failed_.load(std::memory_order_relaxed);
  if (file_ != nullptr && std::fclose(file_) != 0) ok = false;
  file_ = nullptr;
  if (!ok) error = std::string("capture: write failed: ") + std::strerror(errno);
  return ok;
}

namespace {
class CapturingBus final : public CanBus {
 public:
  CapturingBus(std::unique_ptr<CanBus> inner, Capture& cap)
      : inner_(std::move(inner)), cap_(cap), iface_(cap.add_interface(inner_->name())) {}
  SendStatus send(const can_frame& f) noexcept override {
    const auto s = inner_->send(f);
    if (s == SendStatus::Ok) (void)cap_.tap(f, iface_, Direction::Tx);
    return s;
  }
  RecvStatus receive(can_frame& f, Clock::time_point deadline) noexcept override {
    const auto s = inner_->receive(f, deadline);
    if (s == RecvStatus::Ok) (void)cap_.tap(f, iface_, Direction::Rx);
    return s;
  }
  bool set_filters(std::span<const can_filter> filters, std::string& error) override { return inner_->set_filters(filters, error); }
  BusCounters counters() const noexcept override { return inner_->counters(); }
  std::string_view name() const noexcept override { return inner_->name(); }

 private:
  std::unique_ptr<CanBus> inner_;
  Capture& cap_;
  std::uint8_t iface_;
};
}  // namespace

std::unique_ptr<CanBus> make_capturing_bus(std::unique_ptr<CanBus> inner, Capture& capture) {
  return std::make_unique<CapturingBus>(std::move(inner), capture);
}

}  // namespace ff::drivers
