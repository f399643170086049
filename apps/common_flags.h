// Flags shared by several commands (gflags allows one definition per name).
#pragma once

#include <gflags/gflags.h>

#include <string>

#include "estimation/filter/ekf_runner.h"

DECLARE_string(out);
DECLARE_string(dataset);
DECLARE_uint64(seed);
DECLARE_string(board);
DECLARE_string(init);
DECLARE_double(gate_probability);
DECLARE_string(static_init);

namespace dualspec::app {

/// Sets the standard EKF's --init, --gate_probability and --static_init in `options`; returns
/// what is wrong with them, or "".
std::string EkfOptionsFromFlags(filter::EkfRunOptions* options);

}  // namespace dualspec::app
