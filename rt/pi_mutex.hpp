// A mutex with priority inheritance (PTHREAD_PRIO_INHERIT), BasicLockable: a lower-priority
// thread holding it while a SCHED_FIFO thread waits runs at the waiter's priority until it
// unlocks, so the wait is bounded by the holder's critical section. Never used inside the
// 1 kHz cycle (which takes no locks); for the threads around it (pendant server, ffsim).
#pragma once

#include <pthread.h>

namespace ff::rt {

class PiMutex {
 public:
  PiMutex() noexcept {
    pthread_mutexattr_t a;
    pthread_mutexattr_init(&a);
    pthread_mutexattr_setprotocol(&a, PTHREAD_PRIO_INHERIT);
    pthread_mutex_init(&m_, &a);
    pthread_mutexattr_destroy(&a);
  }
  ~PiMutex() { pthread_mutex_destroy(&m_); }
  PiMutex(const PiMutex&) = delete;
  PiMutex& operator=(const PiMutex&) = delete;
  void lock() noexcept { pthread_mutex_lock(&m_); }
  void unlock() noexcept { pthread_mutex_unlock(&m_); }

 private:
  pthread_mutex_t m_;
};

}  // namespace ff::rt
