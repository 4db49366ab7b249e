// Counts heap allocations of the whole test binary (operator new and malloc/calloc/
// realloc: Eigen allocates through malloc) so a test can prove a code path allocates
// nothing. Link ff_alloc_counter into the test binary; the definitions replace the
// global ones (glibc: forwarding to __libc_malloc), or, in an ASan/TSan build, count through
// the sanitizer's allocation hook.
#pragma once

#include <cstddef>

namespace ff::testing {

// Allocations since program start (all threads).
std::size_t allocation_count() noexcept;
// Allocations made by the calling thread since it started.
std::size_t thread_allocation_count() noexcept;

// RAII: the number of allocations made while it lives.
class AllocationScope {
 public:
  AllocationScope() noexcept : start_(allocation_count()) {}
  std::size_t count() const noexcept { return allocation_count() - start_; }

 private:
  std::size_t start_;
};

}  // namespace ff::testing
