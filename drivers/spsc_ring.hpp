#pragma once
// Bounded single-producer single-consumer ring (wait-free, allocation-free after construction).
// Producer: try_push() from exactly one thread (the RT cycle); consumer: try_pop() from exactly
// one other thread. Capacity is a power of two N (usable N). head/tail on separate cache lines.
// (A generic version belongs in rt/; this one is local so drivers/ has no rt/ dependency yet.)
#include <array>
#include <atomic>
#include <cstddef>
#include <type_traits>

namespace ff::drivers {

template <class T, std::size_t N>
class SpscRing {
  static_assert(N >= 2 && (N & (N - 1)) == 0, "capacity must be a power of two");
  static_assert(std::is_trivially_copyable_v<T>);

 public:
  // Producer side. false = full (the caller counts the drop).
  bool try_push(const T& v) noexcept {
    const std::size_t h = head_.load(std::memory_order_relaxed);
    if (h - tail_.load(std::memory_order_acquire) == N) return false;
    buf_[h & (N - 1)] = v;
    head_.store(h + 1, std::memory_order_release);
    return true;
  }
  // Consumer side. false = empty.
  bool try_pop(T& out) noexcept {
    const std::size_t t = tail_.load(std::memory_order_relaxed);
    if (t == head_.load(std::memory_order_acquire)) return false;
    out = buf_[t & (N - 1)];
    tail_.store(t + 1, std::memory_order_release);
    return true;
  }
  [[nodiscard]] std::size_t size_approx() const noexcept {
    return head_.load(std::memory_order_acquire) - tail_.load(std::memory_order_acquire);
  }
  static constexpr std::size_t capacity() noexcept { return N; }

 private:
  alignas(64) std::atomic<std::size_t> head_{0};
  alignas(64) std::atomic<std::size_t> tail_{0};
  alignas(64) std::array<T, N> buf_{};
};

}  // namespace ff::drivers
