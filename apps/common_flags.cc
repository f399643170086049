#include "apps/common_flags.h"

DEFINE_string(out, "", "output folder (created; files in it are written atomically)");
DEFINE_string(dataset, "", "dataset folder in the ASL/EuRoC layout (docs/formats.md)");
DEFINE_uint64(seed, 1, "random seed of generated data");
DEFINE_string(board, "", "board.yaml (checkerboard: cols, rows, square_size; docs/formats.md)");
