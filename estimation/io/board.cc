#include "estimation/io/board.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "estimation/io/error.h"
#include "estimation/io/numbers.h"
#include "estimation/io/yaml_util.h"

namespace dualspec::io {
namespace {

constexpr char kBoardTypes[] =
    "dualspec detects checkerboards only: write type: checkerboard with cols, rows (inner "
    "corners) and square_size (m)";

// The nodes the board was read from, so that a Validate() failure points at the right line.
struct BoardNodes {
  std::optional<YamlNode> cols, rows, square_size;
};

CheckerboardSpec ReadOwnLayout(const YamlNode& root, BoardNodes* nodes) {
  const YamlNode type = root.Get("type", "add type: checkerboard");
  if (type.AsString() != "checkerboard")
    type.Fail("unsupported board type '" + type.AsString() + "'", kBoardTypes);
  nodes->cols = root.Get("cols", "add cols: <number of inner corners along x>");
  nodes->rows = root.Get("rows", "add rows: <number of inner corners along y>");
  nodes->square_size = root.Get("square_size", "add square_size: <side of one square in m>");
  CheckerboardSpec board;
  board.cols = nodes->cols->AsInt();
  board.rows = nodes->rows->AsInt();
  board.square_size = nodes->square_size->AsDouble();
  return board;
}

CheckerboardSpec ReadKalibrTarget(const YamlNode& root, BoardNodes* nodes) {
  const YamlNode type = root.Get("target_type", "");
  if (type.AsString() != "checkerboard")
    type.Fail("unsupported target_type '" + type.AsString() + "'", kBoardTypes);
  nodes->cols = root.Get("targetCols", "add targetCols: inner corners along x");
  nodes->rows = root.Get("targetRows", "add targetRows: inner corners along y");
  nodes->square_size = root.Get("rowSpacingMeters", "add rowSpacingMeters: square size in m");
  const YamlNode col_spacing =
      root.Get("colSpacingMeters", "add colSpacingMeters: square size in m");
  CheckerboardSpec board;
  board.cols = nodes->cols->AsInt();
  board.rows = nodes->rows->AsInt();
  board.square_size = nodes->square_size->AsDouble();
  const double col_size = col_spacing.AsDouble();
  if (std::abs(col_size - board.square_size) > 1e-9 * std::max(1.0, std::abs(col_size))) {
    col_spacing.Fail("colSpacingMeters " + FormatDouble(col_size) + " differs from " +
                         "rowSpacingMeters " + FormatDouble(board.square_size),
                     "dualspec's checkerboard has square fields; measure the board again");
  }
  return board;
}

}  // namespace

CheckerboardSpec ReadBoard(const std::filesystem::path& file) {
  const YamlNode root = YamlNode::LoadFile(file);
  BoardNodes nodes;
  const CheckerboardSpec board = !root.Has("type") && root.Has("target_type")
                                     ? ReadKalibrTarget(root, &nodes)
                                     : ReadOwnLayout(root, &nodes);
  const std::string problem = board.Validate();
  if (!problem.empty()) {
    const auto outside = [](int n) { return n < 2 || n > CheckerboardSpec::kMaxInnerCorners; };
    const YamlNode& culprit = outside(board.cols)   ? *nodes.cols
                              : outside(board.rows) ? *nodes.rows
                                                    : *nodes.square_size;
    culprit.Fail(problem,
                 "count inner corners (where four squares meet), not squares; give sizes in m");
  }
  return board;
}

void WriteBoard(const std::filesystem::path& file, const CheckerboardSpec& board) {
  const std::string problem = board.Validate();
  if (!problem.empty()) {
    throw OutputError(file, 0, "refusing to write an invalid board: " + problem,
                      "fix the board description");
  }
  YamlWriter yaml(file);
  yaml.Comment(
          "Calibration board (docs/formats.md): cols, rows = inner corners along x, y; "
          "square_size in m")
      .String(0, "type", "checkerboard")
      .Integer(0, "cols", board.cols)
      .Integer(0, "rows", board.rows)
      .Number(0, "square_size", board.square_size);
  yaml.Commit();
}

}  // namespace dualspec::io
