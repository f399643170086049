// OutputSet: the files of one result land together or not at all, and a re-run leaves no file of
// an earlier run under the names the command owns.
#include "estimation/io/output_set.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <stdexcept>
#include <string>

#include "estimation/io/atomic_file.h"
#include "estimation/io/error.h"
#include "io_test_util.h"

namespace dualspec::io {
namespace {

namespace fs = std::filesystem;
using testing::ReadText;
using testing::WriteText;

TEST(OutputSet, CommitMovesEverythingIntoPlace) {
  const fs::path out = dualspec::testing::ScratchDir("set") / "OUT";
  {
    OutputSet set(out, {"a.txt", "mode/b.txt"});
    EXPECT_TRUE(fs::is_directory(set.dir()));
    EXPECT_EQ(set.dir().parent_path(), out);
    WriteFileAtomically(set.dir() / "a.txt", "a");
    WriteFileAtomically(set.dir() / "mode" / "b.txt", "b");
    EXPECT_FALSE(fs::exists(out / "a.txt"));  // nothing in place before the commit
    set.Commit();
  }
  EXPECT_EQ(ReadText(out / "a.txt"), "a");
  EXPECT_EQ(ReadText(out / "mode" / "b.txt"), "b");
  // Only the result is left: no staging folder.
  int entries = 0;
  for (const auto& entry : fs::directory_iterator(out)) {
    ++entries;
    EXPECT_EQ(entry.path().filename().string().rfind(".dualspec-staging", 0), std::string::npos);
  }
  EXPECT_EQ(entries, 2);
}

TEST(OutputSet, FailureHalfWayLeavesOutAsItWas) {
  const fs::path dir = dualspec::testing::ScratchDir("set");
  // A new OUT: removed again.
  try {
    OutputSet set(dir / "NEW", {"a.txt"});
    WriteFileAtomically(set.dir() / "a.txt", "a");
    throw std::runtime_error("the second writer failed");
  } catch (const std::runtime_error&) {
  }
  EXPECT_FALSE(fs::exists(dir / "NEW"));
  // An existing OUT keeps its earlier result untouched.
  WriteText(dir / "OLD" / "a.txt", "old");
  try {
    OutputSet set(dir / "OLD", {"a.txt", "b.txt"});
    WriteFileAtomically(set.dir() / "a.txt", "new");
    throw std::runtime_error("the second writer failed");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(ReadText(dir / "OLD" / "a.txt"), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir / "OLD"), fs::directory_iterator()), 1);
}

TEST(OutputSet, ReRunRemovesWhatItOwnsAndDidNotWrite) {
  const fs::path out = dualspec::testing::ScratchDir("set") / "OUT";
  WriteText(out / "metrics.yaml", "an earlier run with ground truth");
  WriteText(out / "images" / "view_0039.png", "an earlier, larger set");
  WriteText(out / "notes.txt", "the user's own file");
  OutputSet set(out, {"trajectory.tum", "metrics.yaml", "images"});
  WriteFileAtomically(set.dir() / "trajectory.tum", "t");
  WriteFileAtomically(set.dir() / "images" / "view_0000.png", "v");
  set.Commit();
  EXPECT_TRUE(fs::exists(out / "trajectory.tum"));
  EXPECT_FALSE(fs::exists(out / "metrics.yaml"));
  EXPECT_TRUE(fs::exists(out / "images" / "view_0000.png"));
  EXPECT_FALSE(fs::exists(out / "images" / "view_0039.png"));
  EXPECT_EQ(ReadText(out / "notes.txt"), "the user's own file");  // not owned: kept
}

TEST(OutputSet, OutThatIsAFileIsRefused) {
  const fs::path file = dualspec::testing::ScratchDir("set") / "file";
  WriteText(file, "x");
  EXPECT_THROW(OutputSet set(file), OutputError);
  EXPECT_EQ(ReadText(file), "x");
}

}  // namespace
}  // namespace dualspec::io
