// Single-writer seqlock for a trivially copyable snapshot (status read by the socket
// server while the cycle writes it). The payload is stored as atomic words, so the
// concurrent copy is not a data race; the sequence number (odd while writing) tells a
// reader to retry. Ordering without fences (TSan does not model atomic_thread_fence): each
// payload word is a release store, so it is ordered after the odd sequence number, and each
// read is an acquire load, so the final sequence re-read is ordered after the payload. A
// reader that saw any word of a new write therefore re-reads a changed sequence and retries.
// On x86-64 release stores and acquire loads are plain moves: no cost over relaxed. Writer: RT-safe, wait-free. Reader: lock-free, retries while torn (yielding
// every 64 tries; not RT).
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <thread>
#include <type_traits>

namespace ff::rt {

template <typename T>
class SeqLock {
  static_assert(std::is_trivially_copyable_v<T>);
  static constexpr std::size_t kWords = (sizeof(T) + 7) / 8;

 public:
  void store(const T& value) noexcept {
    std::array<std::uint64_t, kWords> buf{};
    std::memcpy(buf.data(), &value, sizeof(T));
    const std::uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);
    for (std::size_t i = 0; i < kWords; ++i) words_[i].store(buf[i], std::memory_order_release);
    seq_.store(s + 2, std::memory_order_release);
  }

  // Returns false only if no value was ever stored.
  bool load(T& out) const noexcept {
    std::array<std::uint64_t, kWords> buf{};
    for (unsigned tries = 1;; ++tries) {
      // Non-RT readers give the core back now and then: a writer preempted mid-store (no
      // SCHED_FIFO in tests) must not be starved by a reader spinning on the same core.
      if (tries % 64 == 0) std::this_thread::yield();
      const std::uint64_t s0 = seq_.load(std::memory_order_acquire);
      if (s0 & 1) continue;
      for (std::size_t i = 0; i < kWords; ++i) buf[i] = words_[i].load(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) {
        if (s0 == 0) return false;
        std::memcpy(static_cast<void*>(&out), buf.data(), sizeof(T));  // T is trivially copyable (asserted)
        return true;
      }
    }
  }

 private:
  std::atomic<std::uint64_t> seq_{0};
  std::array<std::atomic<std::uint64_t>, kWords> words_{};
};

}  // namespace ff::rt
