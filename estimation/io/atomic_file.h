// Atomic file replacement: write a temporary file in the destination's directory, fsync it and
// rename it over the destination. Readers of the destination see the old file or the complete new
// one, never a partial write, even if the process dies or the disk fills up half way.
#pragma once

#include <filesystem>
#include <memory>
#include <ostream>
#include <string>

namespace dualspec::io {

/// Streams into a temporary file beside `path`; Commit() puts it in place. Destroying the writer
/// without a successful Commit() (an exception, an early return) removes the temporary file and
/// leaves any existing file at `path` untouched.
class AtomicFileWriter {
 public:
  /// Creates missing parent directories and the temporary file; OutputError when it cannot.
  explicit AtomicFileWriter(std::filesystem::path path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  std::ostream& stream();
  /// Flushes, fsyncs, renames onto path() and fsyncs the directory; OutputError on any failure
  /// (the temporary file is then removed). The file keeps the mode of the file it replaces.
  void Commit();

  const std::filesystem::path& path() const { return path_; }
  const std::filesystem::path& temp_path() const { return temp_path_; }

 private:
  class Buffer;  // a std::streambuf over the temporary file's descriptor
  [[noreturn]] void Fail(const std::string& problem, int error_number);
  void Discard() noexcept;

  std::filesystem::path path_;
  std::filesystem::path temp_path_;
  int fd_ = -1;
  std::unique_ptr<Buffer> buffer_;
  std::unique_ptr<std::ostream> stream_;
  bool committed_ = false;
};

/// Replaces `path` with `contents` atomically (see AtomicFileWriter).
void WriteFileAtomically(const std::filesystem::path& path, const std::string& contents);

}  // namespace dualspec::io
