// Atomic writes: complete file or nothing, never a partial or stray temporary file.
#include "estimation/io/atomic_file.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/stat.h>

#include <csignal>

#include <stdexcept>

#include "tests/io/io_test_util.h"
#include "tests/test_support.h"

namespace dualspec::io {
namespace {

using testing::ErrorMessage;
using testing::ListDir;
using testing::ReadText;
using testing::WriteText;

TEST(AtomicFile, WritesAndCreatesParentDirectories) {
  const auto dir = dualspec::testing::ScratchDir("atomic");
  const auto file = dir / "a" / "b" / "out.txt";
  WriteFileAtomically(file, "hello\n");
  EXPECT_EQ(ReadText(file), "hello\n");
  EXPECT_EQ(ListDir(file.parent_path()), std::vector<std::string>{"out.txt"});
}

TEST(AtomicFile, ReplacesExistingFileAndKeepsItsMode) {
  const auto dir = dualspec::testing::ScratchDir("atomic");
  const auto file = dir / "out.txt";
  WriteText(file, "old contents that are longer than the new ones\n");
  ASSERT_EQ(::chmod(file.c_str(), 0640), 0);
  WriteFileAtomically(file, "new\n");
  EXPECT_EQ(ReadText(file), "new\n");
  struct stat st;
  ASSERT_EQ(::stat(file.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0640u);
  EXPECT_EQ(ListDir(dir).size(), 1u);
}

TEST(AtomicFile, LargeContentsSpanManyBuffers) {
  const auto dir = dualspec::testing::ScratchDir("atomic");
  std::string contents;
  for (int i = 0; i < 200000; ++i) contents += std::to_string(i) + ",";
  AtomicFileWriter writer(dir / "big.csv");
  writer.stream() << contents;
  writer.Commit();
  EXPECT_EQ(ReadText(dir / "big.csv"), contents);
}

TEST(AtomicFile, NoCommitLeavesOldFileAndNoTemporary) {
  const auto dir = dualspec::testing::ScratchDir("atomic");
  const auto file = dir / "out.txt";
  WriteText(file, "old\n");
  {
    AtomicFileWriter writer(file);
    writer.stream() << "partial";
    EXPECT_TRUE(std::filesystem::exists(writer.temp_path()));
    EXPECT_EQ(writer.temp_path().parent_path(), file.parent_path());  // same file system
  }
  EXPECT_EQ(ReadText(file), "old\n");
  EXPECT_EQ(ListDir(dir), std::vector<std::string>{"out.txt"});
}

TEST(AtomicFile, ExceptionWhileWritingLeavesNothing) {
  const auto dir = dualspec::testing::ScratchDir("atomic");
  const auto file = dir / "new.txt";
  EXPECT_THROW(
      {
        AtomicFileWriter writer(file);
        writer.stream() << "first half";
        throw std::runtime_error("simulated failure half way");
      },
      std::runtime_error);
  EXPECT_TRUE(ListDir(dir).empty());
}

TEST(AtomicFile, WriteFailingHalfWayLeavesOldFile) {
  // A file size limit makes write() fail with EFBIG after 1000 bytes, like a full disk.
  const auto dir = dualspec::testing::ScratchDir("atomic");
  const auto file = dir / "out.csv";
  WriteText(file, "old\n");
  struct rlimit saved;
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &saved), 0);
  const auto saved_handler = std::signal(SIGXFSZ, SIG_IGN);
  struct rlimit small = saved;
  small.rlim_cur = 1000;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  const std::string msg =
      ErrorMessage<OutputError>([&] { WriteFileAtomically(file, std::string(200000, 'x')); });
  ::setrlimit(RLIMIT_FSIZE, &saved);
  std::signal(SIGXFSZ, saved_handler);
  EXPECT_CONTAINS(msg, file.string() + ": cannot write");
  EXPECT_EQ(ReadText(file), "old\n");
  EXPECT_EQ(ListDir(dir), std::vector<std::string>{"out.csv"});
}

TEST(AtomicFile, UncreatableDirectoryIsAnOutputError) {
  const auto dir = dualspec::testing::ScratchDir("atomic");
  WriteText(dir / "plain_file", "x");
  const auto file = dir / "plain_file" / "sub" / "out.txt";
  const std::string msg = ErrorMessage<OutputError>([&] { WriteFileAtomically(file, "x"); });
  EXPECT_CONTAINS(msg, file.string() + ": cannot create directory");
  EXPECT_CONTAINS(msg, "writable");
  EXPECT_EQ(ListDir(dir), std::vector<std::string>{"plain_file"});
}

TEST(AtomicFile, FailedRenameRemovesTheTemporaryFile) {
  // The destination is a non-empty directory: everything succeeds up to rename(), which fails.
  const auto dir = dualspec::testing::ScratchDir("atomic");
  const auto target = dir / "target";
  WriteText(target / "keep.txt", "keep");
  const std::string msg =
      ErrorMessage<OutputError>([&] { WriteFileAtomically(target, "contents"); });
  EXPECT_CONTAINS(msg, target.string() + ": cannot rename");
  EXPECT_EQ(ListDir(dir), std::vector<std::string>{"target"});
  EXPECT_EQ(ReadText(target / "keep.txt"), "keep");
}

TEST(AtomicFile, CommitTwiceIsAnError) {
  const auto dir = dualspec::testing::ScratchDir("atomic");
  AtomicFileWriter writer(dir / "a.txt");
  writer.Commit();
  EXPECT_THROW(writer.Commit(), OutputError);
  EXPECT_EQ(ReadText(dir / "a.txt"), "");
}

}  // namespace
}  // namespace dualspec::io
