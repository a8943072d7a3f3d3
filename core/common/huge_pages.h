#pragma once
// Transparent huge pages for large buffers that are about to be written: first-touch faults in
// 4 KiB pages are a large share of the cost of big, freshly mapped buffers on our VMs (heat-method
// factors, LSCM factors, atlas readback). Measured on the development VM: 4.5 ms per MB faulted;
// the two heat-method factorizations at a million faces went from 6.0 to 5.1 s with huge pages, and
// a 154K-face LSCM chart spent 26% of its time in the fault handler without them. Advisory only; a
// no-op where unsupported or small.

#include <cstddef>
#include <cstdint>
#include <vector>
#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif

namespace flexi {

/// Advises MADV_HUGEPAGE on the whole pages inside [data, data + bytes) when bytes >= min_bytes.
inline void adviseHugePages(void* data, size_t bytes, size_t min_bytes = size_t{8} << 20) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  if (bytes < min_bytes) return;
  const uintptr_t page = static_cast<uintptr_t>(sysconf(_SC_PAGESIZE));
  const uintptr_t begin = (reinterpret_cast<uintptr_t>(data) + page - 1) & ~(page - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(data) + bytes) & ~(page - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)data;
  (void)bytes;
  (void)min_bytes;
#endif
}

/// Resizes `v` to n elements in fresh storage, huge-page advised from one 2 MiB page up (a 1024²
/// RGBA8 atlas is 4 MiB), before the resize's zero fill touches it.
template <class T>
void allocateTouched(std::vector<T>& v, size_t n) {
  v.clear();
  v.reserve(n);
  adviseHugePages(v.data(), n * sizeof(T), size_t{2} << 20);
  v.resize(n);
}

}  // namespace flexi
