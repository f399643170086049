// OutputSet: the files of one result land together or not at all, and a re-run leaves no file of
// an earlier run under the names the command owns.
#include "estimation/io/output_set.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <chrono>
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
    OutputSet set(out);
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
    OutputSet set(dir / "NEW" / "deeper");
    WriteFileAtomically(set.dir() / "a.txt", "a");
    throw std::runtime_error("the second writer failed");
  } catch (const std::runtime_error&) {
  }
  EXPECT_FALSE(fs::exists(dir / "NEW"));  // every folder the run created goes again
  // An existing OUT keeps its earlier result untouched.
  WriteText(dir / "OLD" / "a.txt", "old");
  try {
    OutputSet set(dir / "OLD");
    WriteFileAtomically(set.dir() / "a.txt", "new");
    throw std::runtime_error("the second writer failed");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(ReadText(dir / "OLD" / "a.txt"), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir / "OLD"), fs::directory_iterator()), 1);
}

TEST(OutputSet, ReRunRemovesOnlyItsOwnStaleFiles) {
  const fs::path out = dualspec::testing::ScratchDir("set") / "OUT";
  WriteText(out / "metrics.yaml", "# dualspec estimate: an earlier run with ground truth\n");
  WriteText(out / "images" / "view_0039.png", "an earlier, larger set");
  WriteText(out / "images" / "holiday.jpg", "the user's own image");
  WriteText(out / "images" / "sub" / "view_0001.png", "in a subfolder: not ours");
  WriteText(out / "calibration.yaml", "the user's own calibration\n");
  WriteText(out / "notes.txt", "the user's own file");
  OutputSet set(out, {{"", "metrics\\.yaml", "dualspec estimate"},
                      {"", "calibration\\.yaml", "camera-IMU calibration"},
                      {"images", "view_[0-9]+\\.png", ""}});
  WriteFileAtomically(set.dir() / "trajectory.tum", "t");
  WriteFileAtomically(set.dir() / "images" / "view_0000.png", "v");
  set.Commit();
  EXPECT_TRUE(fs::exists(out / "trajectory.tum"));
  EXPECT_FALSE(fs::exists(out / "metrics.yaml"));
  EXPECT_TRUE(fs::exists(out / "images" / "view_0000.png"));
  EXPECT_FALSE(fs::exists(out / "images" / "view_0039.png"));
  EXPECT_EQ(ReadText(out / "images" / "holiday.jpg"), "the user's own image");
  EXPECT_TRUE(fs::exists(out / "images" / "sub" / "view_0001.png"));
  EXPECT_EQ(ReadText(out / "calibration.yaml"), "the user's own calibration\n");
  EXPECT_EQ(ReadText(out / "notes.txt"), "the user's own file");
}

TEST(OutputSet, AMoveThatWouldFailIsFoundBeforeAnythingMoves) {
  // OUT/batch is a file where the run writes OUT/batch/sigma.csv: refused with nothing moved.
  const fs::path out = dualspec::testing::ScratchDir("set") / "OUT";
  WriteText(out / "batch", "a file");
  OutputSet set(out);
  WriteFileAtomically(set.dir() / "ekf" / "sigma.csv", "e");
  WriteFileAtomically(set.dir() / "batch" / "sigma.csv", "b");
  EXPECT_THROW(set.Commit(), OutputError);
  EXPECT_FALSE(fs::exists(out / "ekf"));
  EXPECT_EQ(ReadText(out / "batch"), "a file");
}

TEST(OutputSet, NothingIsRemovedThroughALink) {
  // An owned folder that links to the user's disk: this run's file lands there, and neither the
  // user's files nor the link are cleaned away.
  const fs::path dir = dualspec::testing::ScratchDir("set");
  WriteText(dir / "elsewhere" / "user_0001.png", "the user's");
  fs::create_directories(dir / "OUT");
  fs::create_directory_symlink(dir / "elsewhere", dir / "OUT" / "visible");
  OutputSet set(dir / "OUT", {{"visible", ".*", ""}});
  WriteFileAtomically(set.dir() / "visible" / "view_0000.png", "v");
  set.Commit();
  EXPECT_EQ(ReadText(dir / "elsewhere" / "user_0001.png"), "the user's");
  EXPECT_EQ(ReadText(dir / "elsewhere" / "view_0000.png"), "v");
  EXPECT_TRUE(fs::is_symlink(dir / "OUT" / "visible"));
}

TEST(OutputSet, TwoRunsIntoOneOutDoNotShareAStagingFolder) {
  const fs::path out = dualspec::testing::ScratchDir("set") / "OUT";
  OutputSet a(out), b(out);
  EXPECT_NE(a.dir(), b.dir());
  WriteFileAtomically(a.dir() / "x.txt", "a");
  WriteFileAtomically(b.dir() / "y.txt", "b");
  a.Commit();
  EXPECT_TRUE(fs::exists(out / "x.txt"));
  EXPECT_FALSE(fs::exists(out / "y.txt"));  // b's file stays b's until b commits
  b.Commit();
  EXPECT_EQ(ReadText(out / "y.txt"), "b");
}

TEST(OutputSet, ErrorsNameTheFileAsTheUserWillFindIt) {
  EXPECT_EQ(WithoutStagingFolders("/data/OUT/.dualspec-staging-123-4567/batch/sigma.csv: bad"),
            "/data/OUT/batch/sigma.csv: bad");
  EXPECT_EQ(WithoutStagingFolders("OUT/sigma.csv: fine"), "OUT/sigma.csv: fine");
}

TEST(OutputSet, AStagingFolderOfAKilledRunGoesAfterAnHour) {
  // Left by a run killed outright: removed by the next run once its process is gone and it is an
  // hour old; a fresh one, or one of a live process, stays.
  const fs::path out = dualspec::testing::ScratchDir("set") / "OUT";
  const fs::path dead_old = out / ".dualspec-staging-999999999-1";
  const fs::path dead_new = out / ".dualspec-staging-999999999-2";
  const fs::path live_old = out / (".dualspec-staging-" + std::to_string(::getpid()) + "-3");
  for (const fs::path& dir : {dead_old, dead_new, live_old}) WriteText(dir / "sigma.csv", "x");
  const auto two_hours_ago = fs::file_time_type::clock::now() - std::chrono::hours(2);
  fs::last_write_time(dead_old, two_hours_ago);
  fs::last_write_time(live_old, two_hours_ago);
  { OutputSet set(out); }
  EXPECT_FALSE(fs::exists(dead_old));
  EXPECT_TRUE(fs::exists(dead_new));
  EXPECT_TRUE(fs::exists(live_old));
}

TEST(OutputSet, OutThatIsAFileIsRefused) {
  const fs::path file = dualspec::testing::ScratchDir("set") / "file";
  WriteText(file, "x");
  EXPECT_THROW(OutputSet set(file), OutputError);
  EXPECT_EQ(ReadText(file), "x");
}

}  // namespace
}  // namespace dualspec::io
