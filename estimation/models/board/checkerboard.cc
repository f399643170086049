#include "estimation/models/board/checkerboard.h"

#include <cmath>
#include <sstream>

namespace dualspec {

std::vector<Eigen::Vector3d> CheckerboardSpec::CornersInBoard() const {
  std::vector<Eigen::Vector3d> corners;
  corners.reserve(NumCorners());
  for (int row = 0; row < rows; ++row)
    for (int col = 0; col < cols; ++col) corners.push_back(CornerInBoard(col, row));
  return corners;
}

std::string CheckerboardSpec::Validate() const {
  std::ostringstream why;
  if (cols < 2 || rows < 2)
    why << "a checkerboard needs at least 2x2 inner corners (got cols=" << cols << ", rows=" << rows
        << ")";
  else if (cols > kMaxInnerCorners || rows > kMaxInnerCorners)
    why << "at most " << kMaxInnerCorners << " inner corners per side (got cols=" << cols
        << ", rows=" << rows << ")";
  else if (!(std::isfinite(square_size) && square_size >= kMinSquareSize &&
             square_size <= kMaxSquareSize))
    why << "square_size must be a length in metres in [" << kMinSquareSize << ", " << kMaxSquareSize
        << "] (got " << square_size << ")";
  return why.str();
}

}  // namespace dualspec
