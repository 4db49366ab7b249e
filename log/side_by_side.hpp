// Independent tasks on a few threads (not RT): fn(i) for i in [0, tasks) on up to `threads`
// threads, the calling one included, tasks handed out in order as threads become free. Each
// task's exception is returned in its slot. Used by the log reader's parts and by the model
// lab (tools/ffmodel/lab/parallel.hpp).
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <system_error>
#include <thread>
#include <vector>

namespace ff::log {

template <class Fn>
std::vector<std::exception_ptr> side_by_side(std::size_t tasks, std::size_t threads, Fn&& fn) {
  std::vector<std::exception_ptr> errors(tasks);
  std::atomic<std::size_t> next{0};
  auto run = [&]() {
    for (std::size_t i; (i = next.fetch_add(1)) < tasks;) {
      try {
        fn(i);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  for (std::size_t t = 1; t < std::min(threads, tasks); ++t) {
    try {
      pool.emplace_back(run);
    } catch (const std::system_error&) {
      break;  // fewer threads: the others take the tasks
    }
  }
  run();
  for (auto& t : pool) t.join();
  return errors;
}

// The exception of the lowest task that threw, if any.
inline void rethrow_first(const std::vector<std::exception_ptr>& errors) {
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace ff::log
