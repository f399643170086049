// OutputSet: the files of one result land together or not at all, and a re-run leaves no file of
// an earlier run under the names the command owns.
#include "estimation/io/output_set.h"

#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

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

TEST(OutputSet, AnOutThatLinksToNowhereIsNamedSo) {
  // It had failed as "cannot create the folder: File exists".
  const fs::path dir = dualspec::testing::ScratchDir("set_dangling");
  fs::create_directory_symlink(dir / "nowhere", dir / "OUT");
  try {
    OutputSet set(dir / "OUT");
    ADD_FAILURE() << "no error";
  } catch (const OutputError& e) {
    EXPECT_NE(std::string(e.what()).find("OUT: is a link that does not resolve (to '"),
              std::string::npos)
        << e.what();
  }
  EXPECT_TRUE(fs::is_symlink(dir / "OUT"));
  EXPECT_FALSE(fs::exists(dir / "nowhere"));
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

// An interrupted run (Ctrl-C, a scheduler's SIGTERM) leaves OUT as it was: its staging folder and
// the folders it created go, and the process still dies of the signal.
void WriteThenDieOf(const fs::path& out, int signal_number) {
  OutputSet set(out);
  WriteFileAtomically(set.dir() / "sigma.csv", "new");
  WriteFileAtomically(set.dir() / "cam0" / "data.csv", "new");
  ::raise(signal_number);
}

TEST(OutputSetDeathTest, AnInterruptedRunRemovesWhatItCreated) {
  ::testing::FLAGS_gtest_death_test_style = "threadsafe";
  const fs::path parent = dualspec::testing::ScratchDir("set") / "missing";
  const fs::path out = parent / "deeper" / "OUT";
  // SIGTERM: SIGINT may be ignored by the test's runner (a background job), and then stays so.
  EXPECT_EXIT(WriteThenDieOf(out, SIGTERM), ::testing::KilledBySignal(SIGTERM), "");
  EXPECT_FALSE(fs::exists(parent)) << "the run created " << parent;
}

TEST(OutputSetDeathTest, AnInterruptedRunLeavesAnEarlierResult) {
  ::testing::FLAGS_gtest_death_test_style = "threadsafe";
  const fs::path out = dualspec::testing::ScratchDir("set") / "OUT";
  WriteText(out / "sigma.csv", "earlier");
  EXPECT_EXIT(WriteThenDieOf(out, SIGTERM), ::testing::KilledBySignal(SIGTERM), "");
  EXPECT_EQ(ReadText(out / "sigma.csv"), "earlier");
  std::vector<std::string> left;
  for (const auto& entry : fs::directory_iterator(out)) left.push_back(entry.path().filename());
  EXPECT_EQ(left, std::vector<std::string>{"sigma.csv"});
}

// A child process that stages `files` new files into OUT and commits them, while another thread
// sends it SIGTERM after `delay` (none when negative). Returns its wait status.
int StageAndCommitInterrupted(const fs::path& out, int files, std::chrono::microseconds delay) {
  const pid_t child = ::fork();
  if (child != 0) {
    int status = -1;
    if (child > 0) ::waitpid(child, &status, 0);
    return status;
  }
  std::thread interrupter([delay] {
    if (delay.count() < 0) return;
    std::this_thread::sleep_for(delay);
    ::kill(::getpid(), SIGTERM);
  });
  {
    OutputSet set(out);
    for (int i = 0; i < files; ++i) WriteText(set.dir() / ("f" + std::to_string(i)), "new");
    set.Commit();
  }
  interrupter.join();
  if (delay.count() >= 0) std::this_thread::sleep_for(std::chrono::seconds(2));  // dies first
  ::_exit(0);
}

TEST(OutputSet, AnInterruptDuringTheCommitLandsTheWholeResultOrNone) {
  // The signal comes from another thread at times spread over staging and commit: each time OUT
  // holds all of the earlier result or all of the new one, and no staging folder.
  constexpr int kFiles = 200;
  constexpr int kRuns = 24;
  const auto write_earlier = [&](const fs::path& out) {
    fs::remove_all(out);
    for (int i = 0; i < kFiles; ++i) WriteText(out / ("f" + std::to_string(i)), "old");
  };
  const fs::path out = dualspec::testing::ScratchDir("set") / "OUT";
  write_earlier(out);
  const auto start = std::chrono::steady_clock::now();
  ASSERT_EQ(StageAndCommitInterrupted(out, kFiles, std::chrono::microseconds(-1)), 0);
  const auto whole_run = std::chrono::duration_cast<std::chrono::microseconds>(
      std::chrono::steady_clock::now() - start);
  for (int run = 0; run <= kRuns; ++run) {
    write_earlier(out);
    // From at once to about 2.5 runs' time, then (the last) long after the run: the first is
    // interrupted before its commit, the last after it, whatever the machine's load.
    const auto delay = run < kRuns ? whole_run * (5 * run) / (2 * kRuns)
                                   : 20 * whole_run + std::chrono::microseconds(200000);
    const int status = StageAndCommitInterrupted(out, kFiles, delay);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM) << "run " << run;
    int fresh = 0, earlier = 0, other = 0;
    for (const auto& entry : fs::directory_iterator(out)) {
      const std::string text = entry.is_regular_file() ? ReadText(entry.path()) : "";
      (text == "new" ? fresh : text == "old" ? earlier : other) += 1;
    }
    EXPECT_TRUE((fresh == kFiles && earlier == 0) || (fresh == 0 && earlier == kFiles))
        << "run " << run << ": " << fresh << " new, " << earlier << " earlier files";
    EXPECT_EQ(other, 0) << "run " << run << " left a staging folder or a foreign file";
    if (run == 0) {
      EXPECT_EQ(earlier, kFiles) << "interrupted at once";
    }
    if (run == kRuns) {
      EXPECT_EQ(fresh, kFiles) << "interrupted long after its commit";
    }
  }
}

TEST(OutputSet, ASecondInterruptDuringTheCleanUpDoesNotCutItShort) {
  // Ctrl-C twice: the second signal may run on another thread while the first one's handler is
  // removing the staging folder; it must wait for it, not end the process half-way.
  constexpr int kFiles = 1500;
  for (int run = 0; run < 4; ++run) {
    const fs::path parent = dualspec::testing::ScratchDir("twice_" + std::to_string(run));
    const fs::path out = parent / "new" / "OUT";
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      OutputSet set(out);
      for (int i = 0; i < kFiles; ++i) WriteText(set.dir() / ("f" + std::to_string(i)), "new");
      std::thread second([run] {
        std::this_thread::sleep_for(std::chrono::microseconds(200 + 300 * run));
        ::kill(::getpid(), SIGTERM);
      });
      ::kill(::getpid(), SIGTERM);
      second.join();
      ::_exit(0);
    }
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM) << "run " << run;
    EXPECT_FALSE(fs::exists(parent / "new")) << "run " << run << " left what it created";
  }
}

TEST(OutputSetDeathTest, AnInterruptRemovesOnlyFoldersTheRunCreatedThroughALink) {
  // OUT = link/../b with link -> elsewhere/deep: the system puts OUT in elsewhere/b, not in the
  // b/ beside the link (which existed before and must stay).
  ::testing::FLAGS_gtest_death_test_style = "threadsafe";
  const fs::path dir = dualspec::testing::ScratchDir("set");
  fs::create_directories(dir / "elsewhere" / "deep");
  fs::create_directories(dir / "b");
  fs::create_symlink(dir / "elsewhere" / "deep", dir / "link");
  EXPECT_EXIT(WriteThenDieOf(dir / "link" / ".." / "b", SIGTERM),
              ::testing::KilledBySignal(SIGTERM), "");
  EXPECT_TRUE(fs::is_directory(dir / "b")) << "a folder that existed before was removed";
  EXPECT_FALSE(fs::exists(dir / "elsewhere" / "b")) << "the folder the run created stayed";
}

void FillThenDieOf(const fs::path& folder, int signal_number) {
  fs::create_directories(folder);
  RemovedOnInterrupt guard(folder);
  WriteText(folder / "sub" / "report.json", "{}");
  ::raise(signal_number);
}

TEST(OutputSetDeathTest, ATemporaryFolderGoesOnAnInterrupt) {
  // The report scripts' temporary folders: no destructor runs when a signal ends the process.
  ::testing::FLAGS_gtest_death_test_style = "threadsafe";
  const fs::path folder = dualspec::testing::ScratchDir("set") / "tmp_report";
  EXPECT_EXIT(FillThenDieOf(folder, SIGTERM), ::testing::KilledBySignal(SIGTERM), "");
  EXPECT_FALSE(fs::exists(folder));
  // Without an interrupt the guard leaves the folder to its owner.
  { RemovedOnInterrupt guard(folder.parent_path()); }
  EXPECT_TRUE(fs::exists(folder.parent_path()));
}

TEST(OutputSet, OutThatIsAFileIsRefused) {
  const fs::path file = dualspec::testing::ScratchDir("set") / "file";
  WriteText(file, "x");
  EXPECT_THROW(OutputSet set(file), OutputError);
  EXPECT_EQ(ReadText(file), "x");
}

}  // namespace
}  // namespace dualspec::io
