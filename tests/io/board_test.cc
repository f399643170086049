// board.yaml: round trip, Kalibr target files, malformed input.
#include "estimation/io/board.h"

#include <gtest/gtest.h>

#include "tests/io/io_test_util.h"
#include "tests/test_support.h"

namespace dualspec::io {
namespace {

using testing::ErrorMessage;
using testing::ListDir;
using testing::ReadText;
using testing::WriteText;

TEST(Board, RoundTrip) {
  const auto dir = dualspec::testing::ScratchDir("board");
  CheckerboardSpec board;
  board.cols = 9;
  board.rows = 6;
  board.square_size = 0.025;
  WriteBoard(dir / "board.yaml", board);
  const CheckerboardSpec back = ReadBoard(dir / "board.yaml");
  EXPECT_EQ(back.cols, 9);
  EXPECT_EQ(back.rows, 6);
  EXPECT_EQ(back.square_size, 0.025);
  const std::string text = ReadText(dir / "board.yaml");
  EXPECT_CONTAINS(text, "type: checkerboard\ncols: 9\nrows: 6\nsquare_size: 0.025\n");
}

TEST(Board, ReadsHandWrittenFile) {
  const auto dir = dualspec::testing::ScratchDir("board");
  WriteText(dir / "board.yaml",
            "# LWIR board\ntype: checkerboard\ncols: 8\nrows: 7\n"
            "square_size: 0.05  # m\nnote: heated\n");
  const CheckerboardSpec board = ReadBoard(dir / "board.yaml");
  EXPECT_EQ(board.cols, 8);
  EXPECT_EQ(board.rows, 7);
  EXPECT_EQ(board.square_size, 0.05);
}

TEST(Board, ReadsKalibrCheckerboardTarget) {
  const auto dir = dualspec::testing::ScratchDir("board");
  WriteText(dir / "checkerboard.yaml",
            "target_type: 'checkerboard'\ntargetCols: 6\ntargetRows: 7\n"
            "rowSpacingMeters: 0.06\ncolSpacingMeters: 0.06\n");
  const CheckerboardSpec board = ReadBoard(dir / "checkerboard.yaml");
  EXPECT_EQ(board.cols, 6);
  EXPECT_EQ(board.rows, 7);
  EXPECT_EQ(board.square_size, 0.06);

  WriteText(dir / "aprilgrid.yaml", "target_type: 'aprilgrid'\ntagCols: 6\n");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadBoard(dir / "aprilgrid.yaml"); }),
                  ":1: target_type: unsupported target_type 'aprilgrid'");
  WriteText(dir / "rect.yaml",
            "target_type: 'checkerboard'\ntargetCols: 6\ntargetRows: 7\n"
            "rowSpacingMeters: 0.06\ncolSpacingMeters: 0.05\n");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadBoard(dir / "rect.yaml"); }),
                  ":5: colSpacingMeters: colSpacingMeters 0.05 differs from rowSpacingMeters 0.06");
}

TEST(Board, MalformedInputNamesFileLineAndKey) {
  struct Case {
    std::string text, expected;
  };
  const std::vector<Case> cases = {
      {"type: aprilgrid\ncols: 9\nrows: 6\nsquare_size: 0.025\n",
       ":1: type: unsupported board type 'aprilgrid' \u2014 dualspec detects checkerboards only"},
      {"cols: 9\nrows: 6\nsquare_size: 0.025\n", ":1: missing key 'type'"},
      {"type: checkerboard\ncols: 9\nsquare_size: 0.025\n",
       ":1: missing key 'rows' \u2014 add rows: <number of inner corners along y>"},
      {"type: checkerboard\ncols: 9.5\nrows: 6\nsquare_size: 0.025\n",
       ":2: cols: '9.5' is not an integer"},
      {"type: checkerboard\ncols: 9\nrows: 1\nsquare_size: 0.025\n",
       ":3: rows: a checkerboard needs at least 2x2 inner corners"},
      {"type: checkerboard\ncols: 9\nrows: 6\nsquare_size: -0.025\n",
       ":4: square_size: square_size must be a length in metres in [0.0001, 10] (got -0.025)"},
      {"type: checkerboard\ncols: 9\nrows: 6\nsquare_size: 0\n",
       ":4: square_size: square_size must be a length in metres in [0.0001, 10] (got 0)"},
      {"type: checkerboard\ncols: 9\nrows: 6\nsquare_size: 25\n",
       ":4: square_size: square_size must be a length in metres in [0.0001, 10] (got 25)"},
      {"type: checkerboard\ncols: 1000000000\nrows: 6\nsquare_size: 0.025\n",
       ":2: cols: at most 1000 inner corners per side"},
      {"type: checkerboard\ncols: 9\nrows: 6\nsquare_size: 25mm\n",
       ":4: square_size: '25mm' is not a number"},
      {"type: checkerboard\ncols: [9]\nrows: 6\nsquare_size: 0.025\n",
       ":2: cols: expected an integer, found a list"},
      {"type: checkerboard\ncols: 9\ncols: 9\nrows: 6\nsquare_size: 0.025\n",
       ":3: duplicate key 'cols'"},
  };
  const auto dir = dualspec::testing::ScratchDir("board");
  const auto file = dir / "board.yaml";
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    WriteText(file, c.text);
    EXPECT_CONTAINS(ErrorMessage([&] { ReadBoard(file); }), file.string() + c.expected);
  }
}

TEST(Board, WriterRefusesInvalidBoard) {
  const auto dir = dualspec::testing::ScratchDir("board");
  CheckerboardSpec board;
  board.cols = 9;
  board.rows = 6;
  board.square_size = 0.0;
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteBoard(dir / "board.yaml", board); }),
                  "refusing to write an invalid board");
  EXPECT_TRUE(ListDir(dir).empty());
}

}  // namespace
}  // namespace dualspec::io
