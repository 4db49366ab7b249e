// Work split over threads for the model lab (not RT): independent items (joints, row blocks)
// each run once, on up to worker_count() threads, the calling one included. Items write only
// what belongs to them, so the results do not depend on the thread count or the schedule.
#pragma once

#include "log/side_by_side.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdlib>
#include <thread>

namespace ff::lab {

// Hardware threads, or FF_LAB_THREADS when set (1: everything on the calling thread).
inline std::size_t worker_count() {
  if (const char* e = std::getenv("FF_LAB_THREADS")) {
    const long n = std::strtol(e, nullptr, 10);
    if (n >= 1) return static_cast<std::size_t>(std::min(n, 64L));
  }
  return std::max(1u, std::thread::hardware_concurrency());
}

// fn(i) for i in [0, n), items handed out in order as threads become free. The exception of
// the lowest item that threw is rethrown after every thread has finished.
template <class Fn>
void parallel_for(std::size_t n, Fn&& fn, std::size_t max_threads = 0) {
  std::size_t threads = std::min(n, max_threads ? std::min(max_threads, worker_count()) : worker_count());
  if (threads <= 1) {
    for (std::size_t i = 0; i < n; ++i) fn(i);
    return;
  }
  log::rethrow_first(log::side_by_side(n, threads, fn));
}

// [begin, end) of block b when `rows` are cut into `blocks` near-equal contiguous blocks.
inline std::size_t block_begin(std::size_t rows, std::size_t blocks, std::size_t b) { return rows * b / blocks; }

}  // namespace ff::lab
