// Real-time thread setup, checked and failing hard by default (STYLE.md; libfranka
// RealtimeConfig::kEnforce): mlockall(MCL_CURRENT | MCL_FUTURE), a stack prefault, CPU
// affinity, SCHED_FIFO set through PTHREAD_EXPLICIT_SCHED so the policy holds before the
// thread's first instruction, every return code checked and reported.
//
// Default priority 80: above PREEMPT_RT's threaded interrupt handlers (50) so disk and
// network interrupts cannot delay the cycle, below the kernel's per-CPU watchdog and
// migration threads (99). Raise the CAN adapter's IRQ thread above 80 on a cabinet
// (e.g. chrt -f -p 85 <irq thread>) so its frames still arrive.
//
// Not RT itself (setup, configure time).
#pragma once

#include <cstddef>
#include <functional>
#include <pthread.h>
#include <string>
#include <vector>

namespace ff::rt {

struct RtConfig {
  int priority = 80;
  int cpu = -1;                                // -1: no affinity
  bool lock_memory = true;                     // mlockall(MCL_CURRENT | MCL_FUTURE)
  std::size_t stack_size = 512 * 1024;         // thread stack (locked, prefaulted)
  std::size_t stack_prefault_bytes = 256 * 1024;
};

struct RtReport {
  bool realtime = false;            // SCHED_FIFO at the requested priority is in force
  bool memory_locked = false;
  std::vector<std::string> problems;  // each failed step with its errno text
  std::string summary() const;
};

// Touch `bytes` of the calling thread's stack so later use takes no page faults.
void prefault_stack(std::size_t bytes) noexcept;

class RtThread {
 public:
  RtThread() = default;
  RtThread(const RtThread&) = delete;
  RtThread& operator=(const RtThread&) = delete;
  ~RtThread();

  // Starts `body`. If SCHED_FIFO cannot be had (EPERM without CAP_SYS_NICE or
  // LimitRTPRIO) and allow_non_rt is true, the thread starts with the default policy and
  // the report says so; with allow_non_rt false, nothing starts and false is returned.
  bool start(const RtConfig& config, std::function<void()> body, bool allow_non_rt, RtReport& report);
  void join();
  bool running() const noexcept { return started_; }

 private:
  static void* trampoline(void* self);
  pthread_t thread_{};
  bool started_ = false;
  std::function<void()> body_;
  std::size_t prefault_ = 0;
};

}  // namespace ff::rt
