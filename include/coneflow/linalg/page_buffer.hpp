// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// One zero-initialised buffer of doubles for many small dense matrices, on transparent huge
/// pages where the system offers them.

#include <cstddef>
#include <cstdlib>
#include <new>

#include "coneflow/core/error.hpp"
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace coneflow {
namespace detail {

/// Advises the kernel to back the whole 2 MiB pages inside [p, p + bytes) with transparent huge
/// pages, for memory not touched yet (a large fresh malloc or std::vector allocation, which
/// glibc maps afresh): its first writes then fault once per 2 MiB instead of once per 4 KiB,
/// the cost measured in docs/performance.md. Only a hint; a no-op off Linux.
inline void advise_huge_pages(void* p, std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr std::size_t huge = std::size_t{2} << 20;
  const std::size_t begin = (reinterpret_cast<std::size_t>(p) + huge - 1) & ~(huge - 1);
  const std::size_t end = (reinterpret_cast<std::size_t>(p) + bytes) & ~(huge - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)p;
  (void)bytes;
#endif
}

/// A zero-initialised array of `size` doubles (move-only). Why: the first write to a fresh 4 KiB
/// page costs a page fault (about 7-12 us on the virtual machines measured, docs/performance.md),
/// more than the arithmetic done on it during setup; one buffer for all of a solver's small
/// per-block matrices, advised for 2 MiB transparent huge pages on Linux (MADV_HUGEPAGE; the
/// kernel's "madvise" mode honours it), takes a few hundred faults instead of thousands and
/// replaces thousands of heap allocations by one. Elsewhere, or when the advice is refused, it
/// is ordinary zeroed memory.
class PageBuffer {
 public:
  PageBuffer() = default;
  explicit PageBuffer(std::size_t size) { allocate(size); }
  PageBuffer(const PageBuffer&) = delete;
  PageBuffer& operator=(const PageBuffer&) = delete;
  PageBuffer(PageBuffer&& o) noexcept : data_(o.data_), bytes_(o.bytes_), mapped_(o.mapped_) {
    o.data_ = nullptr;
    o.bytes_ = 0;
  }
  PageBuffer& operator=(PageBuffer&& o) noexcept {
    if (this != &o) {
      release();
      data_ = o.data_;
      bytes_ = o.bytes_;
      mapped_ = o.mapped_;
      o.data_ = nullptr;
      o.bytes_ = 0;
    }
    return *this;
  }
  ~PageBuffer() { release(); }

  /// Replaces the contents by `size` zeros (previous pointers become invalid).
  void allocate(std::size_t size) {
    release();
    if (size == 0) return;
    bytes_ = size * sizeof(double);
#if defined(__linux__)
    // Anonymous mappings are zero-filled by the kernel; only worth it above a few huge pages.
    if (bytes_ >= (std::size_t{4} << 20)) {
      void* p = mmap(nullptr, bytes_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
      if (p != MAP_FAILED) {
#ifdef MADV_HUGEPAGE
        madvise(p, bytes_, MADV_HUGEPAGE);  // a hint: refused advice leaves 4 KiB pages
#endif
        data_ = static_cast<double*>(p);
        mapped_ = true;
        return;
      }
    }
#endif
    data_ = static_cast<double*>(std::calloc(size, sizeof(double)));
    mapped_ = false;
    if (!data_)
      throw Error(detail::concat("PageBuffer: cannot allocate ", bytes_, " bytes"));
  }

  double* data() const { return data_; }
  /// Doubles held (0 before allocate()).
  std::size_t size() const { return bytes_ / sizeof(double); }

 private:
  void release() {
    if (!data_) return;
#if defined(__linux__)
    if (mapped_) {
      munmap(data_, bytes_);
      data_ = nullptr;
      return;
    }
#endif
    std::free(data_);
    data_ = nullptr;
  }

  double* data_ = nullptr;
  std::size_t bytes_ = 0;
  bool mapped_ = false;
};

}  // namespace detail
}  // namespace coneflow
