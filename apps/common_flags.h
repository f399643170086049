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

/// "" when `value` is in [lo, hi] (or is 0 and `zero_allowed`), else "--<name> must be ..." with
/// the range and the value given: a flag far outside what it can mean (inf, 1e308, 1e-300) is
/// refused before any work, instead of failing later with a message that blames the data.
std::string FlagOutsideRange(const char* name, double value, double lo, double hi, const char* unit,
                             bool zero_allowed = false);

/// The ranges of flags that several commands read, checked by each of them the same way.
std::string RobustLossPxProblem();  ///< --robust_loss_px (calibrate, handeye)
std::string SimNoiseProblem();      ///< --sim_visible_noise, --sim_thermal_noise (the simulators)

}  // namespace dualspec::app
