// Test helper for "refuse a FIFO at once": a FIFO with no writer makes open(2) for reading
// block until a writer appears. returns_without_a_writer(path, run) runs run() and says whether
// it returned within 20 s; if it blocked (the bug), a writer is opened on path so that the test
// ends and fails instead of hanging the suite.
#pragma once

#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <future>
#include <string>

namespace ff::test_support {

template <class Run>
bool returns_without_a_writer(const std::string& path, Run run) {
  auto done = std::async(std::launch::async, run);
  if (done.wait_for(std::chrono::seconds(20)) == std::future_status::ready) return true;
  const int w = ::open(path.c_str(), O_WRONLY | O_NONBLOCK);  // releases the blocked reader
  if (w >= 0) ::close(w);
  done.wait();
  return false;
}

}  // namespace ff::test_support
