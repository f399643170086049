#include "estimation/io/csv.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>

#include "estimation/io/atomic_file.h"
#include "estimation/io/error.h"
#include "estimation/io/numbers.h"

namespace dualspec::io {
namespace {

bool IsBlank(char c) { return c == ' ' || c == '\t' || c == '\r'; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsBlank(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsBlank(s.back())) s.remove_suffix(1);
  return s;
}

/// Fills `fields` (cleared; its capacity is kept, as this runs once per row).
void SplitFields(std::string_view text, CsvSeparator separator,
                 std::vector<std::string_view>* out) {
  std::vector<std::string_view>& fields = *out;
  fields.clear();
  text = Trim(text);
  if (separator == CsvSeparator::kComma) {
    size_t begin = 0;
    while (true) {
      const size_t comma = text.find(',', begin);
      fields.push_back(Trim(text.substr(begin, comma - begin)));
      if (comma == std::string_view::npos) break;
      begin = comma + 1;
    }
  } else {
    size_t i = 0;
    while (i < text.size()) {
      while (i < text.size() && IsBlank(text[i])) ++i;
      const size_t begin = i;
      while (i < text.size() && !IsBlank(text[i])) ++i;
      if (i > begin) fields.push_back(text.substr(begin, i - begin));
    }
  }
}

/// The axis a column name declares, or 0: "q_TC_w" and "p_RS_R_x [m]" (EuRoC), "qw", "tx" and
/// "px" (TUM and others), a bare "x"; not the words of a comment ("by", "xyz").
char DeclaredAxis(std::string_view name) {
  name = Trim(name.substr(0, name.find('[')));
  if (name.empty()) return 0;
  const auto lower = [](char c) {
    return static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  };
  const char last = lower(name.back());
  if (last != 'w' && last != 'x' && last != 'y' && last != 'z') return 0;
  if (name.size() == 1) return last;
  if (name.size() == 2) {
    const char first = lower(name.front());
    return first == 't' || first == 'q' || first == 'p' ? last : 0;
  }
  return name[name.size() - 2] == '_' ? last : 0;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// CsvRow

std::string CsvRow::DescribeColumn(size_t column) const {
  std::string text = "column " + std::to_string(column + 1);
  if (column_names_ && column < column_names_->size())
    text += " (" + (*column_names_)[column] + ")";
  return text;
}

void CsvRow::Fail(const std::string& problem, const std::string& what_to_do) const {
  throw InputError(*file_, line_, problem, what_to_do);
}

void CsvRow::FailField(size_t column, const std::string& problem,
                       const std::string& what_to_do) const {
  Fail(DescribeColumn(column) + ": " + problem, what_to_do);
}

double CsvRow::Double(size_t column) const {
  double value = 0.0;
  const ParseStatus status = ParseDouble(Field(column), &value);
  if (status != ParseStatus::kOk) {
    FailField(column, DescribeParseFailure(status, Field(column)),
              status == ParseStatus::kNonFinite
                  ? "remove or repair the row: NaN and inf are not valid measurements"
                  : "write a plain decimal number such as -0.125 or 1.5e-3");
  }
  return value;
}

int64_t CsvRow::Int64(size_t column) const {
  int64_t value = 0;
  const ParseStatus status = ParseInt64(Field(column), &value);
  if (status != ParseStatus::kOk) {
    FailField(column, DescribeParseFailure(status, Field(column), "an integer"),
              "write an integer; timestamps are int64 nanoseconds without decimal point or "
              "exponent (e.g. 1403636579758555392)");
  }
  return value;
}

int64_t CsvRow::SecondsAsNanoseconds(size_t column) const {
  int64_t value = 0;
  const ParseStatus status = ParseSecondsToNanoseconds(Field(column), &value);
  if (status != ParseStatus::kOk) {
    FailField(column, DescribeParseFailure(status, Field(column)),
              "write the time in seconds as a decimal number (e.g. 1403636579.758555392)");
  }
  return value;
}

std::string CsvRow::Text(size_t column) const {
  const std::string_view field = Field(column);
  if (field.empty()) FailField(column, "empty field", "fill in the field");
  // A NUL or another control byte in a name (a corrupt file) would name no file, or a file
  // other than the one printed.
  for (size_t i = 0; i < field.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(field[i]);
    if (c < 0x20 || c == 0x7f) {
      char code[8];
      std::snprintf(code, sizeof(code), "0x%02x", c);
      FailField(column,
                std::string("a control character (byte ") + code + " after " + std::to_string(i) +
                    " characters) in the name",
                "write names of printable characters (the file may be corrupt)");
    }
  }
  return std::string(field);
}

// ---------------------------------------------------------------------------------------------
// CsvReader

bool ExistsUnlessABrokenLink(const std::filesystem::path& file) {
  std::error_code ec;
  if (std::filesystem::exists(file, ec)) return true;
  if (!std::filesystem::is_symlink(std::filesystem::symlink_status(file, ec))) return false;
  const std::filesystem::path target = std::filesystem::read_symlink(file, ec);
  throw InputError(
      file, 0,
      "a link that does not resolve (to '" + target.string() + "': missing, or links that loop)",
      "point the link at the file, or remove it");
}

CsvReader::CsvReader(std::filesystem::path file, std::vector<std::string> column_names,
                     std::string layout, CsvSeparator separator)
    : file_(std::move(file)),
      column_names_(std::move(column_names)),
      layout_(std::move(layout)),
      separator_(separator) {
  std::error_code ec;
  if (!ExistsUnlessABrokenLink(file_))
    throw InputError(file_, 0, "file not found", "check the path (see docs/formats.md)");
  if (std::filesystem::is_directory(file_, ec))
    throw InputError(file_, 0, "is a directory, not a file", "give the path of the file");
  in_.open(file_, std::ios::binary);
  if (!in_) throw InputError(file_, 0, "cannot open file", "check the file's read permission");
  row_.file_ = &file_;
  row_.column_names_ = &column_names_;
}

bool CsvReader::Next() {
  while (std::getline(in_, row_.text_)) {
    ++line_;
    // A UTF-8 byte order mark (spreadsheet exports) is not part of the first field.
    if (line_ == 1 && row_.text_.rfind("\xEF\xBB\xBF", 0) == 0) row_.text_.erase(0, 3);
    const std::string_view content = Trim(row_.text_);
    if (content.empty()) continue;
    if (content.front() == '#') {
      if (!header_checked_) {
        header_ = std::string(content.substr(1));
        header_line_ = line_;
      }
      continue;
    }
    if (!header_checked_) CheckHeader();
    row_.line_ = line_;
    SplitFields(row_.text_, separator_, &row_.fields_);
    // Extra columns may be added (spec): they are ignored.
    if (row_.fields_.size() < column_names_.size()) {
      // The other separator giving enough fields means the wrong kind of file (a CSV given as a
      // TUM trajectory, or the reverse): say that rather than count one long field.
      const CsvSeparator other =
          separator_ == CsvSeparator::kComma ? CsvSeparator::kWhitespace : CsvSeparator::kComma;
      std::vector<std::string_view> other_fields;
      SplitFields(row_.text_, other, &other_fields);
      std::string found = std::to_string(row_.fields_.size());
      // Only a row without its own separator at all (not one with a comma missing).
      const bool own_separator =
          separator_ == CsvSeparator::kComma
              ? row_.text_.find(',') != std::string::npos
              : Trim(row_.text_).find_first_of(" \t") != std::string_view::npos;
      const bool tabs = row_.text_.find('\t') != std::string::npos;
      if (!own_separator && other_fields.size() >= column_names_.size())
        found += other == CsvSeparator::kComma
                     ? " (its fields are separated by commas: a CSV file, where a "
                       "space-separated TUM file is expected)"
                 : tabs ? " (its fields are separated by tabs, where a comma-separated CSV is "
                          "expected)"
                        : " (its fields are separated by spaces, where a comma-separated CSV is "
                          "expected: a TUM-like file)";
      row_.Fail("expected " + std::to_string(column_names_.size()) + " fields, found " + found,
                "every data row must follow the layout " + layout_ +
                    " (extra columns may follow; header and comment lines start with '#')");
    }
    return true;
  }
  if (in_.bad()) throw InputError(file_, line_, "read error", "check the disk and the file");
  return false;
}

void CsvReader::CheckHeader() {
  header_checked_ = true;
  // Columns are read by position; a header that names another axis where the layout has one
  // (a quaternion as x, y, z, w, a column inserted before the pose) would be misread silently.
  std::vector<std::string_view> declared;
  SplitFields(header_, separator_, &declared);
  const auto names_axis = [](std::string_view w) { return DeclaredAxis(w) != 0; };
  // A CSV whose header line separates its names by blanks ("# timestamp x y z qx qy qz qw")
  // declares its columns all the same: a line of at least as many words as columns, starting
  // with the time, that names three axes (not a comment such as "# x y z in metres").
  if (separator_ == CsvSeparator::kComma &&
      std::count_if(declared.begin(), declared.end(), names_axis) < 3) {
    std::vector<std::string_view> words;
    SplitFields(header_, CsvSeparator::kWhitespace, &words);
    const bool starts_with_time =
        !words.empty() && (words[0] == "t" || words[0].substr(0, 4) == "time");
    if (starts_with_time && words.size() >= column_names_.size() &&
        std::count_if(words.begin(), words.end(), names_axis) >= 3)
      declared = std::move(words);
  }
  // "# timestamp [s] tx ...": a unit is its own word here, not a column.
  declared.erase(std::remove_if(declared.begin(), declared.end(),
                                [](std::string_view w) {
                                  return !w.empty() && (w.front() == '[' || w.front() == '(');
                                }),
                 declared.end());
  // A line naming fewer axes (three, or all the layout has) is a comment ("# generated by evo").
  const std::ptrdiff_t layout_axes =
      std::count_if(column_names_.begin(), column_names_.end(),
                    [&](const std::string& name) { return names_axis(name); });
  if (std::count_if(declared.begin(), declared.end(), names_axis) <
      std::min<std::ptrdiff_t>(3, layout_axes))
    return;
  for (size_t k = 0; k < declared.size() && k < column_names_.size(); ++k) {
    const char have = DeclaredAxis(declared[k]);
    const char want = DeclaredAxis(column_names_[k]);
    if (have == 0 || want == 0 || have == want) continue;
    throw InputError(file_, header_line_,
                     "the header names column " + std::to_string(k + 1) + " '" +
                         std::string(declared[k]) + "' where the layout has '" + column_names_[k] +
                         "'",
                     "columns are read by position in the layout " + layout_ +
                         ": reorder them (e.g. a quaternion stored x, y, z, w), or fix the header");
  }
}

// ---------------------------------------------------------------------------------------------
// IncreasingTimestamps

void IncreasingTimestamps::Check(const CsvRow& row, int64_t t_ns) {
  if (has_previous_ && t_ns <= previous_ns_) {
    const std::string where = " on line " + std::to_string(previous_line_);
    const auto text = [&](int64_t ns) {
      return seconds_ ? FormatNanosecondsAsSeconds(ns) : std::to_string(ns);
    };
    row.Fail(t_ns == previous_ns_
                 ? "duplicate timestamp " + text(t_ns) + " (also" + where + ")"
                 : "timestamp " + text(t_ns) + " is earlier than " + text(previous_ns_) + where,
             "rows must be sorted by strictly increasing time: sort the file on its first "
             "column and remove duplicated rows");
  }
  has_previous_ = true;
  previous_ns_ = t_ns;
  previous_line_ = row.line();
}

// ---------------------------------------------------------------------------------------------
// CsvWriter

CsvWriter::CsvWriter(std::filesystem::path file, std::string_view header, char separator)
    : file_(std::move(file)), separator_(separator) {
  text_.append(header);
  text_ += '\n';
}

void CsvWriter::Separate() {
  if (!row_empty_) text_ += separator_;
  row_empty_ = false;
}

CsvWriter& CsvWriter::Int(int64_t value) {
  Separate();
  text_ += std::to_string(value);
  return *this;
}

CsvWriter& CsvWriter::Double(double value) {
  if (!std::isfinite(value)) {
    throw OutputError(file_, line_ + 1,
                      "refusing to write the non-finite value " + FormatDouble(value),
                      "the data to be written contains NaN or inf; fix the computation that "
                      "produced it");
  }
  Separate();
  text_ += FormatDouble(value);
  return *this;
}

CsvWriter& CsvWriter::Timestamp(int64_t t_ns, TimeFormat format) {
  if (has_time_ && t_ns <= last_time_ns_) {
    throw OutputError(file_, line_ + 1,
                      "refusing to write timestamp " + std::to_string(t_ns) + " after " +
                          std::to_string(last_time_ns_),
                      "the rows to be written must be sorted by strictly increasing time; sort "
                      "them and remove duplicates");
  }
  has_time_ = true;
  last_time_ns_ = t_ns;
  Separate();
  text_ += format == TimeFormat::kSeconds ? FormatNanosecondsAsSeconds(t_ns) : std::to_string(t_ns);
  return *this;
}

CsvWriter& CsvWriter::Text(std::string_view value) {
  const bool breaks_layout =
      value.empty() || value.front() == '#' || value.find('\n') != std::string_view::npos ||
      value.find('\r') != std::string_view::npos ||
      (separator_ == ' ' ? value.find_first_of(" \t") : value.find(separator_)) !=
          std::string_view::npos;
  if (breaks_layout) {
    throw OutputError(file_, line_ + 1,
                      "refusing to write the text field '" + std::string(value) + "'",
                      "text fields must be non-empty, must not start with '#' and must not "
                      "contain the separator or a line break; rename the item");
  }
  Separate();
  text_.append(value);
  return *this;
}

void CsvWriter::EndRow() {
  text_ += '\n';
  row_empty_ = true;
  ++line_;
}

void CsvWriter::Commit() { WriteFileAtomically(file_, text_); }

}  // namespace dualspec::io
