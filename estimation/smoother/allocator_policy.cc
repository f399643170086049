#include "estimation/smoother/allocator_policy.h"

#include <cstdlib>
#include <initializer_list>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace dualspec::smoother {

bool KeepFreedMemoryForLargeSolves() {
#if defined(__GLIBC__)
  for (const char* name : {"MALLOC_MMAP_MAX_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_",
                           "GLIBC_TUNABLES", "DUALSPEC_KEEP_MALLOC_DEFAULTS"}) {
    if (std::getenv(name) != nullptr) return false;
  }
  // Setting M_TRIM_THRESHOLD also stops glibc's dynamic mmap threshold; M_MMAP_MAX 0 then keeps
  // every block on the heap, where a freed one is reused by the next solve.
  const bool trim = mallopt(M_TRIM_THRESHOLD, 1 << 30) == 1;
  const bool mmap = mallopt(M_MMAP_MAX, 0) == 1;
  return trim && mmap;
#else
  return false;
#endif
}

}  // namespace dualspec::smoother
