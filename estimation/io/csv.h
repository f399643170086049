// Strict line-oriented tables (EuRoC CSV, TUM whitespace files) with file:line error reporting.
//
// Reading: lines whose first non-blank character is '#' are comments or headers, blank lines are
// skipped, every other line must have at least the expected number of fields (extra columns are
// ignored, as the spec allows), the header must not name another axis where the layout has one,
// and every number is parsed strictly (no trailing characters, no empty fields, no NaN/inf).
// Writing: rows are formatted in memory and put in place atomically, so a failure leaves no partial
// file.
#pragma once

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

namespace dualspec::io {

enum class CsvSeparator {
  kComma,       ///< EuRoC CSV: fields separated by ',', blanks around a field ignored
  kWhitespace,  ///< TUM: fields separated by runs of spaces or tabs
};

/// One data line of a table. Accessors throw InputError naming the file, line and column.
class CsvRow {
 public:
  CsvRow() = default;
  CsvRow(const CsvRow&) = delete;  // fields_ are views into text_
  CsvRow& operator=(const CsvRow&) = delete;

  const std::filesystem::path& file() const { return *file_; }
  int line() const { return line_; }
  size_t size() const { return fields_.size(); }
  std::string_view Field(size_t column) const { return fields_.at(column); }

  double Double(size_t column) const;                 ///< finite number
  int64_t Int64(size_t column) const;                 ///< integer, e.g. a timestamp in ns
  int64_t SecondsAsNanoseconds(size_t column) const;  ///< TUM seconds -> ns (see numbers.h)
  std::string Text(size_t column) const;              ///< non-empty text

  /// "column 3 (p_TC_y)", 1-based like a spreadsheet.
  std::string DescribeColumn(size_t column) const;
  [[noreturn]] void Fail(const std::string& problem, const std::string& what_to_do) const;

 private:
  friend class CsvReader;
  [[noreturn]] void FailField(size_t column, const std::string& problem,
                              const std::string& what_to_do) const;

  const std::filesystem::path* file_ = nullptr;
  const std::vector<std::string>* column_names_ = nullptr;
  int line_ = 0;
  std::string text_;
  std::vector<std::string_view> fields_;  // views into text_
};

/// Reads the data rows of one table file.
class CsvReader {
 public:
  /// Opens `file` (InputError when it is missing or unreadable). `column_names` gives the expected
  /// number of fields and names them in messages; `layout` (e.g. the header line of the spec) is
  /// quoted in the hint of a column-count error.
  CsvReader(std::filesystem::path file, std::vector<std::string> column_names, std::string layout,
            CsvSeparator separator = CsvSeparator::kComma);
  CsvReader(const CsvReader&) = delete;
  CsvReader& operator=(const CsvReader&) = delete;

  /// Advances to the next data row; false at the end of the file. InputError on too few fields,
  /// a header (the last '#' line before the first row) that names column k with another axis
  /// (x, y, z, w) than the layout's column k, or a read error.
  bool Next();
  const CsvRow& row() const { return row_; }
  const std::filesystem::path& file() const { return file_; }

 private:
  void CheckHeader();

  std::filesystem::path file_;
  std::vector<std::string> column_names_;
  std::string layout_;
  CsvSeparator separator_;
  std::ifstream in_;
  int line_ = 0;
  std::string header_;  // the last '#' line before the first data row, without the '#'
  int header_line_ = 0;
  bool header_checked_ = false;
  CsvRow row_;
};

/// Enforces strictly increasing timestamps down a file (sorted, no duplicates).
/// Whether `file` exists, where a link that does not resolve (its target missing, or a loop)
/// is not "absent" but an InputError naming it: a stream behind a broken link would otherwise
/// be read as a powered-down sensor.
bool ExistsUnlessABrokenLink(const std::filesystem::path& file);

class IncreasingTimestamps {
 public:
  /// `seconds_in_file`: the file holds seconds (TUM), so messages quote them as seconds with 9
  /// decimals; else as the integer nanoseconds the CSV holds (either way, text found in the file).
  explicit IncreasingTimestamps(bool seconds_in_file = false) : seconds_(seconds_in_file) {}
  void Check(const CsvRow& row, int64_t t_ns);

 private:
  bool seconds_;
  bool has_previous_ = false;
  int64_t previous_ns_ = 0;
  int previous_line_ = 0;
};

/// Formats a table in memory and writes it atomically on Commit(). A non-finite number or a text
/// field that would break the layout throws OutputError before anything touches the disk.
class CsvWriter {
 public:
  /// `header` is written as the first line verbatim (without newline; start it with '#').
  CsvWriter(std::filesystem::path file, std::string_view header, char separator = ',');

  enum class TimeFormat { kNanoseconds, kSeconds };
  /// Time of a time-ordered table: int64 ns (EuRoC) or seconds with 9 decimals (TUM). OutputError
  /// when not later than the previous Timestamp(), since the readers reject such files.
  CsvWriter& Timestamp(int64_t t_ns, TimeFormat format = TimeFormat::kNanoseconds);
  CsvWriter& Int(int64_t value);
  CsvWriter& Double(double value);  ///< shortest text that reads back exactly
  CsvWriter& Text(std::string_view value);
  void EndRow();
  /// Writes the file atomically (AtomicFileWriter); OutputError on failure.
  void Commit();

  const std::filesystem::path& file() const { return file_; }

 private:
  void Separate();

  std::filesystem::path file_;
  char separator_;
  std::string text_;
  bool row_empty_ = true;
  int line_ = 1;
  bool has_time_ = false;
  int64_t last_time_ns_ = 0;
};

}  // namespace dualspec::io
