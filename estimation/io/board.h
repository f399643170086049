// board.yaml <-> CheckerboardSpec (docs/formats.md, "Calibration image set").
//
//   type: checkerboard
//   cols: 9            # inner corners along x
//   rows: 6            # inner corners along y
//   square_size: 0.025 # m
#pragma once

#include <filesystem>

#include "estimation/models/board/checkerboard.h"

namespace dualspec::io {

/// Reads board.yaml. Also accepts a Kalibr checkerboard target file (target_type: checkerboard,
/// targetCols, targetRows, rowSpacingMeters == colSpacingMeters). InputError for another board
/// type, a missing key, non-integer counts or a board CheckerboardSpec::Validate() rejects.
CheckerboardSpec ReadBoard(const std::filesystem::path& file);

/// Writes board.yaml atomically; OutputError when `board` is not valid.
void WriteBoard(const std::filesystem::path& file, const CheckerboardSpec& board);

}  // namespace dualspec::io
