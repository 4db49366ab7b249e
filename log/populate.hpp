// Prefaulting of large buffers. Not RT (tool side only).
//
// Touching fresh anonymous memory costs one page fault per 4 KiB page; on a virtualised host
// each fault is a trap to the hypervisor (measured here: ~11 us per page, 2.7 ms per MB, more
// than parsing the bytes that go there). madvise(MADV_POPULATE_WRITE) (Linux >= 5.14) maps the
// whole range in one system call instead (~0.2 ms per MB). Contents are unchanged; on an older
// kernel the call fails and the pages fault in on first touch as before.
#pragma once

#include <cstddef>
#include <vector>

namespace ff::log {

// Maps every page of [p, p + bytes) writable now (the pages at both ends included). Ranges
// smaller than 256 KiB are left alone (one syscall costs more than their faults save).
void populate_for_write(const void* p, std::size_t bytes) noexcept;
// Same for reading a file mapping (MADV_POPULATE_READ).
void populate_for_read(const void* p, std::size_t bytes) noexcept;

// v.reserve(n) with the new storage populated.
template <class T>
void reserve_populated(std::vector<T>& v, std::size_t n) {
  v.reserve(n);
  populate_for_write(v.data(), v.capacity() * sizeof(T));
}

// A vector of n value-initialised elements whose storage was populated first.
template <class T>
std::vector<T> populated_vector(std::size_t n, const T& value = T()) {
  std::vector<T> v;
  reserve_populated(v, n);
  v.resize(n, value);
  return v;
}

}  // namespace ff::log
