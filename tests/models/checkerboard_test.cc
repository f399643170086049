// CheckerboardSpec: corner layout in K, validation, and the 180-degree symmetry rule.
#include "estimation/models/board/checkerboard.h"

#include <gtest/gtest.h>

namespace dualspec {
namespace {

TEST(Checkerboard, CornersAreRowMajorInTheBoardFrame) {
  const CheckerboardSpec board{4, 3, 0.05};
  const std::vector<Eigen::Vector3d> corners = board.CornersInBoard();
  ASSERT_EQ(static_cast<int>(corners.size()), 12);
  EXPECT_EQ(corners[0], Eigen::Vector3d::Zero());  // origin at the first inner corner
  EXPECT_LT((corners[board.Index(3, 0)] - Eigen::Vector3d(0.15, 0, 0)).norm(), 1e-15);  // x: cols
  EXPECT_LT((corners[board.Index(0, 2)] - Eigen::Vector3d(0, 0.10, 0)).norm(), 1e-15);  // y: rows
  EXPECT_EQ(board.Index(1, 2), 9);
}

// Square (i, j) of the (cols+1) x (rows+1) squares has colour (i + j) % 2; a 180 degree turn maps
// it to (cols - i, rows - j). Brute-force that against the rule.
TEST(Checkerboard, SymmetryUnder180MatchesTheSquareColours) {
  for (int cols = 2; cols <= 11; ++cols) {
    for (int rows = 2; rows <= 11; ++rows) {
      bool same = true;
      for (int i = 0; i <= cols; ++i)
        for (int j = 0; j <= rows; ++j)
          same = same && ((i + j) % 2 == ((cols - i) + (rows - j)) % 2);
      EXPECT_EQ(CheckerboardSpec({cols, rows, 0.02}).IsSymmetricUnder180(), same)
          << cols << "x" << rows;
    }
  }
  EXPECT_FALSE(CheckerboardSpec({9, 6, 0.025}).IsSymmetricUnder180());  // OpenCV's sample board
  EXPECT_TRUE(CheckerboardSpec({8, 6, 0.025}).IsSymmetricUnder180());
  EXPECT_TRUE(CheckerboardSpec({9, 7, 0.025}).IsSymmetricUnder180());
}

TEST(Checkerboard, ValidateNamesTheProblem) {
  EXPECT_EQ(CheckerboardSpec({9, 6, 0.025}).Validate(), "");
  EXPECT_NE(CheckerboardSpec({1, 6, 0.025}).Validate().find("at least 2x2"), std::string::npos);
  EXPECT_NE(CheckerboardSpec({9, 6, 0.0}).Validate().find("square_size"), std::string::npos);
  EXPECT_NE(CheckerboardSpec({9, 6, std::nan("")}).Validate().find("square_size"),
            std::string::npos);
}

}  // namespace
}  // namespace dualspec
