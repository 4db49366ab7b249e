// sim:NAME — a user-space CAN bus with vcan semantics between processes, without a broker.
//
// Layout of the POSIX shared-memory segment "/forcefree-sim-NAME" (version kVersion):
//   Header (one cache line group) + capacity Slots (power of two).
// Writers (any node, any process): s = reserve_seq.fetch_add(1); the slot s % capacity is
// written seqlock-style: stamp = 2s+1 (writing), payload words, stamp = 2s+2 (complete, release).
// Then futex_seq is bumped and, if a reader sleeps, FUTEX_WAKE is issued (futex(2)).
// Readers keep a private cursor r: slot r is ready when stamp == 2r+2; stamp > 2r+2 means a writer
// lapped the reader (its loss: counted in `dropped`, cursor jumps to the oldest live slot).
// A slow reader therefore never blocks writers; memory is bounded by capacity.
// All shared words are accessed through std::atomic_ref (lock-free, address-free), so the
// futex can wait on the plain 32-bit word.
// Bit-rate model (header.bitrate_bps > 0): the sender reserves wire time on the shared
// bus_free_ns clock (CAS) and stamps the slot with its arrival time; readers deliver a frame no
// earlier than its arrival, so a fully loaded bus delays deliveries like a real one.
// Known limit: a writer pre-empted for a full ring lap (capacity frames) while writing one slot
// can tear that slot for readers; with 4096 slots that is ~0.5 s of a saturated 1 Mbit/s bus.
#include <fcntl.h>
#include <linux/futex.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <climits>
#include <cstring>
#include <thread>

#include "drivers/backends.hpp"
#include "drivers/can_timing.hpp"

namespace ff::drivers::detail {
namespace {

constexpr std::uint64_t kMagic = 0x5355424d49534646ULL;  // "FFSIMBUS" little-endian
constexpr std::uint32_t kVersion = 1;
constexpr auto kInitWait = std::chrono::seconds(1);
constexpr auto kStallSkip = std::chrono::milliseconds(50);  // writer died between reserve and publish

struct Header {
  std::uint64_t magic;        // written last by the creator (release)
  std::uint32_t version;
  std::uint32_t capacity;     // slots, power of two
  std::uint32_t bitrate_bps;  // 0 = no frame-time model
  std::uint32_t ready;        // 1 once initialised
  std::uint32_t next_sender;  // sender-id allocator
  std::uint32_t futex_seq;    // bumped after every publish; the futex word
  std::uint32_t waiters;      // readers inside FUTEX_WAIT (best effort; stale only costs syscalls)
  std::uint32_t pad0;
  alignas(64) std::uint64_t reserve_seq;  // next sequence number
  alignas(64) std::int64_t bus_free_ns;   // bit-rate model: wire idle from this time on
  alignas(64) std::uint8_t pad1[64];
};
struct Slot {
  std::uint64_t stamp;       // 0 never written, 2s+1 writing s, 2s+2 complete s
  std::uint64_t sender;      // sender id of the node that wrote it
  std::int64_t arrival_ns;   // steady-clock arrival at the receivers (bit-rate model), else 0
  std::uint64_t w[2];        // the 16 bytes of struct can_frame
};
static_assert(sizeof(can_frame) == 16);
static_assert(std::atomic_ref<std::uint64_t>::is_always_lock_free);
static_assert(std::atomic_ref<std::uint32_t>::is_always_lock_free);

template <class T>
std::atomic_ref<T> at(T& x) noexcept { return std::atomic_ref<T>(x); }

std::int64_t now_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);  // cannot fail for CLOCK_MONOTONIC with a valid pointer
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000LL + ts.tv_nsec;
}
std::int64_t to_ns(Clock::time_point t) noexcept {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
}
timespec to_timespec(std::int64_t ns) noexcept {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(ns / 1'000'000'000LL);
  ts.tv_nsec = static_cast<long>(ns % 1'000'000'000LL);
  return ts;
}
inline void cpu_relax() noexcept {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

std::string shm_name(std::string_view bus) { return "/forcefree-sim-" + std::string(bus); }

bool valid_bus_name(std::string_view bus) {
  if (bus.empty() || bus.size() > 200) return false;
  for (const char c : bus) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '-' || c == '.';
    if (!ok) return false;
  }
  return true;
}
std::string errno_text(const char* what) { return std::string(what) + ": " + std::strerror(errno); }

class SimBus final : public CanBus {
 public:
  SimBus(std::string name, int fd, void* map, std::size_t map_size, const BusOptions& o)
      : name_(std::move(name)), fd_(fd), map_(map), map_size_(map_size), opts_(o) {
    hdr_ = static_cast<Header*>(map_);
    slots_ = reinterpret_cast<Slot*>(static_cast<char*>(map_) + sizeof(Header));
    mask_ = at(hdr_->capacity).load(std::memory_order_relaxed) - 1U;
    bitrate_ = at(hdr_->bitrate_bps).load(std::memory_order_relaxed);
    sender_ = at(hdr_->next_sender).fetch_add(1, std::memory_order_relaxed) + 1U;
    cursor_ = at(hdr_->reserve_seq).load(std::memory_order_acquire);  // see only frames from now on
  }
  ~SimBus() override {
    if (munmap(map_, map_size_) != 0) { /* nothing sensible to do in a destructor */ }
    if (close(fd_) != 0) { /* idem */ }
  }

  SendStatus send(const can_frame& frame) noexcept override {
    if (frame.len > CAN_MAX_DLEN) {
      bump(c_.bad_frames);
      return SendStatus::BadFrame;
    }
    std::int64_t arrival = 0;
    if (bitrate_ != 0) {
      const auto dt = frame_time(frame.len, (frame.can_id & CAN_EFF_FLAG) != 0U, bitrate_).count();
      auto free_ref = at(hdr_->bus_free_ns);
      std::int64_t free_ns = free_ref.load(std::memory_order_relaxed);
      const std::int64_t now = now_ns();
      do {
        arrival = (free_ns > now ? free_ns : now) + dt;
      } while (!free_ref.compare_exchange_weak(free_ns, arrival, std::memory_order_relaxed));
    }
    const std::uint64_t s = at(hdr_->reserve_seq).fetch_add(1, std::memory_order_relaxed);
    Slot& slot = slots_[s & mask_];
    std::array<std::uint64_t, 2> w{};
    std::memcpy(w.data(), &frame, sizeof frame);
    // Seqlock without fences (rt/seqlock.hpp explains the ordering): release payload stores
    // stay after the "writing" stamp.
    at(slot.stamp).store(2 * s + 1, std::memory_order_relaxed);
    at(slot.sender).store(sender_, std::memory_order_release);
    at(slot.arrival_ns).store(arrival, std::memory_order_release);
    at(slot.w[0]).store(w[0], std::memory_order_release);
    at(slot.w[1]).store(w[1], std::memory_order_release);
    at(slot.stamp).store(2 * s + 2, std::memory_order_release);
    // Dekker pair with the reader: (futex_seq++ ; load waiters) vs (waiters++ ; load futex_seq).
    at(hdr_->futex_seq).fetch_add(1, std::memory_order_seq_cst);
    if (at(hdr_->waiters).load(std::memory_order_seq_cst) != 0U) {
      // FUTEX_WAKE on a shared mapping (no FUTEX_PRIVATE_FLAG): wakes readers in any process.
      if (syscall(SYS_futex, &hdr_->futex_seq, FUTEX_WAKE, INT_MAX, nullptr, nullptr, 0) < 0) {
        bump(c_.errors);
      }
    }
    bump(c_.sent);
    return SendStatus::Ok;
  }

  RecvStatus receive(can_frame& out, Clock::time_point deadline) noexcept override {
    const std::int64_t deadline_ns = to_ns(deadline);
    const std::int64_t spin_end = now_ns() + std::chrono::duration_cast<std::chrono::nanoseconds>(opts_.sim_spin).count();
    for (;;) {
      const std::uint64_t r = cursor_;
      Slot& slot = slots_[r & mask_];
      const std::uint64_t want = 2 * r + 2;
      const std::uint64_t st = at(slot.stamp).load(std::memory_order_acquire);
      if (st == want) {
        // Acquire payload loads keep the stamp re-read after them (rt/seqlock.hpp).
        const std::uint64_t sender = at(slot.sender).load(std::memory_order_acquire);
        const std::int64_t arrival = at(slot.arrival_ns).load(std::memory_order_acquire);
        std::array<std::uint64_t, 2> w{at(slot.w[0]).load(std::memory_order_acquire),
                                       at(slot.w[1]).load(std::memory_order_acquire)};
        if (at(slot.stamp).load(std::memory_order_relaxed) != want) continue;  // overwritten meanwhile
        if (arrival != 0) {
          const std::int64_t now = now_ns();
          if (arrival > now) {  // still on the wire
            if (arrival > deadline_ns) return RecvStatus::Timeout;
            sleep_until_ns(arrival);
            continue;
          }
        }
        stall_since_ns_ = 0;
        ++cursor_;
        if (sender == sender_ && !opts_.receive_own) continue;  // no self-echo (vcan default)
        can_frame f{};
        std::memcpy(&f, w.data(), sizeof f);
        if (!passes_filters(f.can_id)) continue;
        out = f;
        bump(c_.received);
        return RecvStatus::Ok;
      }
      if (st > want) {  // lapped: slots up to the writer's head - capacity are gone
        const std::uint64_t head = at(hdr_->reserve_seq).load(std::memory_order_acquire);
        const std::uint64_t oldest = head > mask_ + 1 ? head - (mask_ + 1) : 0;
        const std::uint64_t next = oldest > r ? oldest : r + 1;
        bump(c_.dropped, next - r);
        cursor_ = next;
        continue;
      }
      // Slot r not complete: not yet reserved, or a writer is between reserve and publish.
      const std::int64_t now = now_ns();
      if (at(hdr_->reserve_seq).load(std::memory_order_acquire) > r) {
        if (stall_since_ns_ == 0) {
          stall_since_ns_ = now;
        } else if (now - stall_since_ns_ > std::chrono::nanoseconds(kStallSkip).count()) {
          bump(c_.dropped);  // its writer died mid-publish: skip the slot
          stall_since_ns_ = 0;
          ++cursor_;
          continue;
        }
      }
      if (now >= deadline_ns) return RecvStatus::Timeout;
      if (now < spin_end) {
        cpu_relax();
        continue;
      }
      auto waiters = at(hdr_->waiters);
      waiters.fetch_add(1, std::memory_order_seq_cst);
      const std::uint32_t seen = at(hdr_->futex_seq).load(std::memory_order_seq_cst);
      if (at(slot.stamp).load(std::memory_order_acquire) >= want) {
        waiters.fetch_sub(1, std::memory_order_seq_cst);
        continue;
      }
      // Sleep at most until the deadline (or kStallSkip while a writer stalls): FUTEX_WAIT_BITSET
      // takes an absolute CLOCK_MONOTONIC timeout (futex(2)).
      std::int64_t wake_ns = deadline_ns;
      if (stall_since_ns_ != 0) {
        const std::int64_t skip_at = stall_since_ns_ + std::chrono::nanoseconds(kStallSkip).count() + 1;
        if (skip_at < wake_ns) wake_ns = skip_at;
      }
      const timespec ts = to_timespec(wake_ns);
      const long rc = syscall(SYS_futex, &hdr_->futex_seq, FUTEX_WAIT_BITSET, seen, &ts, nullptr,
                              FUTEX_BITSET_MATCH_ANY);
      const int err = errno;
      waiters.fetch_sub(1, std::memory_order_seq_cst);
      if (rc < 0 && err != EAGAIN && err != ETIMEDOUT && err != EINTR) {
        bump(c_.errors);
        return RecvStatus::Error;
      }
    }
  }

  bool set_filters(std::span<const can_filter> filters, std::string& error) override {
    if (filters.size() > kMaxFilters) {
      error = name_ + ": " + std::to_string(filters.size()) + " filters > max " + std::to_string(kMaxFilters);
      return false;
    }
    for (std::size_t i = 0; i < filters.size(); ++i) filters_[i] = filters[i];
    n_filters_ = filters.size();
    filtering_ = true;
    return true;
  }
  BusCounters counters() const noexcept override { return c_.snapshot(); }
  std::string_view name() const noexcept override { return name_; }

 private:
  bool passes_filters(canid_t id) const noexcept {
    if (!filtering_) return true;
    for (std::size_t i = 0; i < n_filters_; ++i) {
      if (filter_matches(filters_[i], id)) return true;
    }
    return false;
  }
  static void sleep_until_ns(std::int64_t t_ns) noexcept {
    // Short waits (frame times are ~100 us) by sleeping; EINTR just re-checks in the caller.
    const timespec ts = to_timespec(t_ns);
    (void)clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);  // rc: 0 or EINTR, both fine
  }

  std::string name_;
  int fd_;
  void* map_;
  std::size_t map_size_;
  BusOptions opts_;
  Header* hdr_ = nullptr;
  Slot* slots_ = nullptr;
  std::uint64_t mask_ = 0;
  std::uint32_t bitrate_ = 0;
  std::uint64_t sender_ = 0;
  std::uint64_t cursor_ = 0;
  std::int64_t stall_since_ns_ = 0;
  std::array<can_filter, kMaxFilters> filters_{};
  std::size_t n_filters_ = 0;
  bool filtering_ = false;
  AtomicBusCounters c_;
};

bool wait_for(auto&& pred) {
  const auto until = Clock::now() + kInitWait;
  while (!pred()) {
    if (Clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

}  // namespace

std::unique_ptr<CanBus> open_sim(std::string_view bus, const BusOptions& o, std::string& error) {
  if (!valid_bus_name(bus)) {
    error = "sim:" + std::string(bus) + ": bus name must be 1..200 characters of [A-Za-z0-9_.-]";
    return nullptr;
  }
  const std::uint32_t cap = o.sim_ring_frames;
  if (cap < 16 || (cap & (cap - 1)) != 0 || cap > (1U << 24)) {
    error = "sim:" + std::string(bus) + ": sim_ring_frames must be a power of two in [16, 2^24]";
    return nullptr;
  }
  const std::string path = shm_name(bus);
  const std::string label = "sim:" + std::string(bus);
  for (int attempt = 0; attempt < 3; ++attempt) {
    // Whoever comes first creates the segment (O_EXCL decides the race).
    int fd = shm_open(path.c_str(), O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
    if (fd >= 0) {
      const std::size_t size = sizeof(Header) + std::size_t{cap} * sizeof(Slot);
      if (ftruncate(fd, static_cast<off_t>(size)) != 0) {
        error = label + ": " + errno_text("ftruncate");
        (void)close(fd);
        (void)shm_unlink(path.c_str());
        return nullptr;
      }
      void* map = mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
      if (map == MAP_FAILED) {
        error = label + ": " + errno_text("mmap");
        (void)close(fd);
        (void)shm_unlink(path.c_str());
        return nullptr;
      }
      auto* h = static_cast<Header*>(map);  // ftruncate zero-filled everything
      h->version = kVersion;
      h->capacity = cap;
      h->bitrate_bps = o.bitrate_bps;
      at(h->ready).store(1, std::memory_order_release);
      at(h->magic).store(kMagic, std::memory_order_release);
      return std::make_unique<SimBus>(label, fd, map, size, o);
    }
    if (errno != EEXIST) {
      error = label + ": " + errno_text(("shm_open " + path).c_str());
      return nullptr;
    }
    fd = shm_open(path.c_str(), O_RDWR | O_CLOEXEC, 0);
    if (fd < 0) {
      if (errno == ENOENT) continue;  // creator gave up and unlinked meanwhile: race again
      error = label + ": " + errno_text(("shm_open " + path).c_str());
      return nullptr;
    }
    struct stat st{};
    const bool sized = wait_for([&] { return fstat(fd, &st) == 0 && st.st_size >= static_cast<off_t>(sizeof(Header)); });
    if (!sized) {  // creator died between shm_open and ftruncate: stale, recreate
      (void)close(fd);
      (void)shm_unlink(path.c_str());
      continue;
    }
    const auto size = static_cast<std::size_t>(st.st_size);
    void* map = mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    if (map == MAP_FAILED) {
      error = label + ": " + errno_text("mmap");
      (void)close(fd);
      return nullptr;
    }
    auto* h = static_cast<Header*>(map);
    const bool ready = wait_for([&] { return at(h->magic).load(std::memory_order_acquire) == kMagic; });
    std::string why;
    if (!ready) {
      why = "stale: creator died during initialisation";
    } else if (h->version != kVersion) {
      why = "layout version " + std::to_string(h->version) + " != " + std::to_string(kVersion);
    } else if (size != sizeof(Header) + std::size_t{h->capacity} * sizeof(Slot)) {
      why = "size does not match its header";
    } else if (o.bitrate_bps != 0 && h->bitrate_bps != o.bitrate_bps) {
      error = label + ": bus runs at " + std::to_string(h->bitrate_bps) + " bit/s, asked for " +
              std::to_string(o.bitrate_bps);
      (void)munmap(map, size);
      (void)close(fd);
      return nullptr;
    }
    if (!why.empty()) {
      (void)munmap(map, size);
      (void)close(fd);
      if (!ready) {  // nobody can be using a never-initialised segment: replace it
        (void)shm_unlink(path.c_str());
        continue;
      }
      error = label + ": segment " + path + " " + why + "; remove it with unlink_sim_bus(\"" + label + "\")";
      return nullptr;
    }
    return std::make_unique<SimBus>(label, fd, map, size, o);
  }
  error = label + ": could not create or attach " + path + " (kept racing with other nodes)";
  return nullptr;
}

bool unlink_sim(std::string_view bus, std::string& error) {
  if (!valid_bus_name(bus)) {
    error = "sim:" + std::string(bus) + ": invalid bus name";
    return false;
  }
  if (shm_unlink(shm_name(bus).c_str()) != 0 && errno != ENOENT) {
    error = "sim:" + std::string(bus) + ": " + errno_text("shm_unlink");
    return false;
  }
  return true;
}

}  // namespace ff::drivers::detail
