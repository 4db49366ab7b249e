// Process helpers for the process-level (HIL) tests: start a binary with its output
// captured, wait for a line, run a command to completion, stop with SIGTERM.
#pragma once

#include <chrono>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace ff::hil {

struct RunResult {
  int rc = -1;  // exit status, or 128 + signal
  std::string out, err;
};

// Runs argv[0] with argv, waits up to `timeout`, returns its exit status and output.
RunResult run(const std::vector<std::string>& argv, std::chrono::milliseconds timeout = std::chrono::seconds(20));

class Process {
 public:
  explicit Process(const std::vector<std::string>& argv);
  ~Process();  // SIGTERM, then SIGKILL after 3 s
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;

  // Waits until a line of stdout or stderr contains `text`; false on timeout or exit.
  bool wait_for(const std::string& text, std::chrono::milliseconds timeout = std::chrono::seconds(20));
  // Sends SIGTERM and waits for the exit status (128 + signal if killed).
  int stop(std::chrono::milliseconds timeout = std::chrono::seconds(5));
  bool running();
  std::string output() const;  // stdout + stderr so far
  int pid() const { return pid_; }

 private:
  int pid_ = -1;
  int out_fd_ = -1;
  int status_ = -1;
  mutable std::mutex mu_;
  std::string output_;
  std::thread reader_;  // drains the pipe so a chatty child never blocks on a full pipe
};

// A fresh temporary directory, removed with its contents on destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace ff::hil
