// The allocator policy of the dualspec executable: after it, a block far above glibc's mmap
// threshold comes from the heap (not mmap) and stays in the process after free, so the next
// solve reuses it; glibc's own tunables in the environment are left alone.
#include "estimation/smoother/allocator_policy.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace dualspec::smoother {
namespace {

#if defined(__GLIBC__) && __GLIBC_PREREQ(2, 33)  // mallinfo2
TEST(AllocatorPolicy, UserTunablesWin) {
  ASSERT_EQ(setenv("MALLOC_MMAP_MAX_", "65536", 1), 0);
  EXPECT_FALSE(KeepFreedMemoryForLargeSolves());
  ASSERT_EQ(unsetenv("MALLOC_MMAP_MAX_"), 0);
  ASSERT_EQ(setenv("DUALSPEC_KEEP_MALLOC_DEFAULTS", "1", 1), 0);
  EXPECT_FALSE(KeepFreedMemoryForLargeSolves());
  ASSERT_EQ(unsetenv("DUALSPEC_KEEP_MALLOC_DEFAULTS"), 0);
}

TEST(AllocatorPolicy, LargeBlocksComeFromTheHeapAndStayAfterFree) {
  if (std::getenv("GLIBC_TUNABLES") || std::getenv("MALLOC_MMAP_MAX_") ||
      std::getenv("MALLOC_TRIM_THRESHOLD_") || std::getenv("MALLOC_MMAP_THRESHOLD_"))
    GTEST_SKIP() << "glibc tunables set in the environment";
  ASSERT_TRUE(KeepFreedMemoryForLargeSolves());
  constexpr size_t kBytes = size_t{64} << 20;  // twice glibc's largest mmap threshold
  const size_t mmapped_before = mallinfo2().hblkhd;
  char* block = static_cast<char*>(std::malloc(kBytes));
  ASSERT_NE(block, nullptr);
  std::memset(block, 1, kBytes);                 // touch it, as a Jacobian fill would
  const volatile char last = block[kBytes - 1];  // the block is used: not optimised away
  EXPECT_EQ(last, 1);
  EXPECT_EQ(mallinfo2().hblkhd, mmapped_before) << "the block was mmapped";
  const size_t heap_with_block = mallinfo2().arena;
  EXPECT_GE(heap_with_block, kBytes);
  std::free(block);
  // Kept (below the 1 GiB trim threshold), ready for the next solve.
  EXPECT_GE(mallinfo2().arena, heap_with_block);
  EXPECT_GE(mallinfo2().fordblks, kBytes);
}
#endif

}  // namespace
}  // namespace dualspec::smoother
