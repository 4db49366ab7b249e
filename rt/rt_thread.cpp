#include "rt/rt_thread.hpp"

#include <cerrno>
#include <cstring>
#include <sched.h>
#include <sys/mman.h>

namespace ff::rt {
namespace {
std::string errtext(const char* what, int err) { return std::string(what) + ": " + std::strerror(err); }
}  // namespace

std::string RtReport::summary() const {
  std::string s = realtime ? "SCHED_FIFO" : "NOT real-time";
  s += memory_locked ? ", memory locked" : ", memory NOT locked";
  for (const auto& p : problems) s += "; " + p;
  return s;
}

void prefault_stack(std::size_t bytes) noexcept {
  // A volatile-free way to keep the compiler from eliding the writes: memset through a
  // pointer that escapes into an asm barrier.
  auto* buf = static_cast<unsigned char*>(__builtin_alloca(bytes));
  std::memset(buf, 0, bytes);
  asm volatile("" : : "r"(buf) : "memory");
}

RtThread::~RtThread() { join(); }

void* RtThread::trampoline(void* self) {
  auto* t = static_cast<RtThread*>(self);
  if (t->prefault_ > 0) prefault_stack(t->prefault_);
  t->body_();
  return nullptr;
}

bool RtThread::start(const RtConfig& config, std::function<void()> body, bool allow_non_rt, RtReport& report) {
  body_ = std::move(body);
  prefault_ = config.stack_prefault_bytes;
  if (config.lock_memory) {
    if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) report.memory_locked = true;
    else report.problems.push_back(errtext("mlockall", errno));
  }
  pthread_attr_t attr;
  int rc = pthread_attr_init(&attr);
  if (rc != 0) {
    report.problems.push_back(errtext("pthread_attr_init", rc));
    return false;
  }
  if ((rc = pthread_attr_setstacksize(&attr, config.stack_size)) != 0)
    report.problems.push_back(errtext("pthread_attr_setstacksize", rc));
  if (config.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(config.cpu, &set);
    if ((rc = pthread_attr_setaffinity_np(&attr, sizeof(set), &set)) != 0)
      report.problems.push_back(errtext("pthread_attr_setaffinity_np", rc));
  }
  bool rt_attrs = true;
  sched_param sp{};
  sp.sched_priority = config.priority;
  if ((rc = pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED)) != 0 ||
      (rc = pthread_attr_setschedpolicy(&attr, SCHED_FIFO)) != 0 ||
      (rc = pthread_attr_setschedparam(&attr, &sp)) != 0) {
    report.problems.push_back(errtext("SCHED_FIFO attributes", rc));
    rt_attrs = false;
  }
  rc = rt_attrs ? pthread_create(&thread_, &attr, &RtThread::trampoline, this) : EPERM;
  if (rc == 0) {
    report.realtime = true;
  } else {
    if (rt_attrs) report.problems.push_back(errtext("pthread_create with SCHED_FIFO", rc));
    if (!allow_non_rt) {
      pthread_attr_destroy(&attr);
      return false;
    }
    pthread_attr_setinheritsched(&attr, PTHREAD_INHERIT_SCHED);
    rc = pthread_create(&thread_, &attr, &RtThread::trampoline, this);
    if (rc != 0) {
      report.problems.push_back(errtext("pthread_create", rc));
      pthread_attr_destroy(&attr);
      return false;
    }
  }
  pthread_attr_destroy(&attr);
  started_ = true;
  return true;
}

void RtThread::join() {
  if (started_) {
    pthread_join(thread_, nullptr);
    started_ = false;
  }
}

}  // namespace ff::rt
