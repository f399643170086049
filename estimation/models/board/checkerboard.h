// Checkerboard target model: inner-corner grid in the board frame K (docs/conventions.md):
// origin at the first inner corner, x along the columns, y along the rows, z into the board.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace dualspec {

struct CheckerboardSpec {
  int cols = 0;              ///< inner corners along x
  int rows = 0;              ///< inner corners along y
  double square_size = 0.0;  ///< m

  int NumCorners() const { return cols * rows; }
  /// Corner index of (col, row), row-major as detectors report them.
  int Index(int col, int row) const { return row * cols + col; }
  /// Position of corner (col, row) in K.
  Eigen::Vector3d CornerInBoard(int col, int row) const {
    return Eigen::Vector3d(col * square_size, row * square_size, 0.0);
  }
  /// All corners in K, row-major.
  std::vector<Eigen::Vector3d> CornersInBoard() const;
  /// A 180 degree turn maps square (i, j) to (cols - i, rows - j), which has the same colour
  /// when cols + rows is even (8x6, 9x7, ...): then the pattern looks the same turned, and a
  /// detector cannot tell which corner is the first one. 9x6 or 8x7 boards are unambiguous.
  bool IsSymmetricUnder180() const { return (cols + rows) % 2 == 0; }
  /// Empty when valid, else what is wrong (for error messages).
  std::string Validate() const;

  /// Validate's bounds: beyond them a board is a typing or unit error (1000 corners a side,
  /// squares of 0.1 mm to 10 m).
  static constexpr int kMaxInnerCorners = 1000;
  static constexpr double kMinSquareSize = 1e-4;
  static constexpr double kMaxSquareSize = 10.0;
};

}  // namespace dualspec
