// How the process's allocator should treat the large, short-lived blocks of long batch solves.
#pragma once

namespace dualspec::smoother {

/// Tells glibc's malloc to keep freed memory in the process: no mmap for large blocks
/// (M_MMAP_MAX 0) and a 1 GiB trim threshold. Every ceres::Solve allocates its Jacobian, JᵀJ and
/// factor afresh (~100 MB on a 1 h batch); glibc serves blocks above its mmap threshold (at most
/// 32 MiB) by mmap and unmaps them on free, so each pass page-faulted and zeroed them again
/// (15% of a 1 h batch was the kernel's page-fault path; docs/smoother.md "Budget").
///
/// It changes the whole process, so library functions never call it: the `dualspec` executable
/// does at start, and the smoother benchmark does, to measure what the command gets. Nothing is
/// changed when the user set glibc's own tunables (MALLOC_MMAP_MAX_, MALLOC_TRIM_THRESHOLD_,
/// MALLOC_MMAP_THRESHOLD_ or GLIBC_TUNABLES) or DUALSPEC_KEEP_MALLOC_DEFAULTS, or off glibc.
/// Returns whether the settings were applied.
bool KeepFreedMemoryForLargeSolves();

}  // namespace dualspec::smoother
