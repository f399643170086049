// Flags shared by several commands (gflags allows one definition per name).
#pragma once

#include <gflags/gflags.h>

DECLARE_string(out);
DECLARE_string(dataset);
DECLARE_uint64(seed);
DECLARE_string(board);
