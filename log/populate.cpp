#include "log/populate.hpp"

#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>

#ifndef MADV_POPULATE_READ
#define MADV_POPULATE_READ 22
#endif
#ifndef MADV_POPULATE_WRITE
#define MADV_POPULATE_WRITE 23
#endif

namespace ff::log {

namespace {

constexpr std::size_t kMinBytes = std::size_t{256} << 10;

void populate(const void* p, std::size_t bytes, int advice) noexcept {
  if (!p || bytes < kMinBytes) return;
  static const auto page = static_cast<std::uintptr_t>(::sysconf(_SC_PAGESIZE));
  const auto b = reinterpret_cast<std::uintptr_t>(p) / page * page;
  const auto e = (reinterpret_cast<std::uintptr_t>(p) + bytes + page - 1) / page * page;
  (void)::madvise(reinterpret_cast<void*>(b), e - b, advice);  // failure: fault on touch
}

}  // namespace

void populate_for_write(const void* p, std::size_t bytes) noexcept {
  // Transparent huge pages where the range holds whole 2 MiB pages: one entry instead of 512
  // (with THP "madvise", the default of many distributions; a no-op when THP is off).
  populate(p, bytes, MADV_HUGEPAGE);
  populate(p, bytes, MADV_POPULATE_WRITE);
}
void populate_for_read(const void* p, std::size_t bytes) noexcept { populate(p, bytes, MADV_POPULATE_READ); }

}  // namespace ff::log
