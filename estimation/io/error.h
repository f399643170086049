// Errors of the I/O module. Every reader reports bad input by throwing InputError, every writer
// reports a failed write by throwing OutputError; both say where ("path:line:"), what is wrong and
// what the user can do about it, so that a command can print e.what() and exit without a trace.
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>

namespace dualspec::io {

/// Base of InputError and OutputError. what() is "path:line: problem — what to do"; the line is
/// left out when it is 0 (no line applies, e.g. a missing file).
class FileError : public std::runtime_error {
 public:
  FileError(const std::filesystem::path& file, int line, const std::string& problem,
            const std::string& what_to_do);

  const std::string& file() const { return file_; }
  int line() const { return line_; }  ///< 1-based; 0 when no line applies
  const std::string& problem() const { return problem_; }
  const std::string& what_to_do() const { return what_to_do_; }

 private:
  std::string file_;
  int line_;
  std::string problem_;
  std::string what_to_do_;
};

/// A file that is missing, unreadable or does not follow docs/formats.md.
class InputError : public FileError {
 public:
  using FileError::FileError;
};

/// A file that could not be written, or data that cannot be written in the format (e.g. NaN).
class OutputError : public FileError {
 public:
  using FileError::FileError;
};

}  // namespace dualspec::io
