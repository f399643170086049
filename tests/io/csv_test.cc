// Strict number parsing/formatting (numbers.h) and the CSV reader/writer (csv.h).
#include "estimation/io/csv.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "estimation/io/numbers.h"
#include "tests/io/io_test_util.h"
#include "tests/test_support.h"

namespace dualspec::io {
namespace {

using testing::ErrorMessage;
using testing::ListDir;
using testing::ReadText;
using testing::WriteText;

TEST(Numbers, ParseDoubleIsStrict) {
  double v = 0.0;
  EXPECT_EQ(ParseDouble("1.5", &v), ParseStatus::kOk);
  EXPECT_EQ(v, 1.5);
  EXPECT_EQ(ParseDouble("+2e-3", &v), ParseStatus::kOk);
  EXPECT_EQ(v, 2e-3);
  EXPECT_EQ(ParseDouble("-0.125", &v), ParseStatus::kOk);
  EXPECT_EQ(v, -0.125);
  EXPECT_EQ(ParseDouble("", &v), ParseStatus::kEmpty);
  EXPECT_EQ(ParseDouble("1.0abc", &v), ParseStatus::kMalformed);
  EXPECT_EQ(ParseDouble(" 1.0", &v), ParseStatus::kMalformed);
  EXPECT_EQ(ParseDouble("1,5", &v), ParseStatus::kMalformed);
  EXPECT_EQ(ParseDouble("+-1", &v), ParseStatus::kMalformed);
  EXPECT_EQ(ParseDouble("+", &v), ParseStatus::kMalformed);
  EXPECT_EQ(ParseDouble("nan", &v), ParseStatus::kNonFinite);
  EXPECT_EQ(ParseDouble("-inf", &v), ParseStatus::kNonFinite);
  EXPECT_EQ(ParseDouble("1e999", &v), ParseStatus::kOutOfRange);
}

TEST(Numbers, ParseInt64IsStrict) {
  int64_t v = 0;
  EXPECT_EQ(ParseInt64("1403636579758555392", &v), ParseStatus::kOk);
  EXPECT_EQ(v, 1403636579758555392LL);
  EXPECT_EQ(ParseInt64("-5", &v), ParseStatus::kOk);
  EXPECT_EQ(v, -5);
  EXPECT_EQ(ParseInt64("1.5e9", &v), ParseStatus::kMalformed);
  EXPECT_EQ(ParseInt64("12.0", &v), ParseStatus::kMalformed);
  EXPECT_EQ(ParseInt64("99999999999999999999", &v), ParseStatus::kOutOfRange);
  EXPECT_EQ(ParseInt64("", &v), ParseStatus::kEmpty);
}

TEST(Numbers, SecondsToNanosecondsIsExact) {
  int64_t ns = 0;
  EXPECT_EQ(ParseSecondsToNanoseconds("1403636579.758555392", &ns), ParseStatus::kOk);
  EXPECT_EQ(ns, 1403636579758555392LL);
  EXPECT_EQ(ParseSecondsToNanoseconds("12.5", &ns), ParseStatus::kOk);
  EXPECT_EQ(ns, 12500000000LL);
  EXPECT_EQ(ParseSecondsToNanoseconds("-0.000000001", &ns), ParseStatus::kOk);
  EXPECT_EQ(ns, -1);
  EXPECT_EQ(ParseSecondsToNanoseconds("3", &ns), ParseStatus::kOk);
  EXPECT_EQ(ns, 3000000000LL);
  EXPECT_EQ(ParseSecondsToNanoseconds(".25", &ns), ParseStatus::kOk);
  EXPECT_EQ(ns, 250000000LL);
  // Beyond 9 decimals: nearest ns.
  EXPECT_EQ(ParseSecondsToNanoseconds("1.0000000015", &ns), ParseStatus::kOk);
  EXPECT_EQ(ns, 1000000002LL);
  EXPECT_EQ(ParseSecondsToNanoseconds("1.0000000014999", &ns), ParseStatus::kOk);
  EXPECT_EQ(ns, 1000000001LL);
  // Exponent forms (numpy's default) go through double: close, not exact.
  EXPECT_EQ(ParseSecondsToNanoseconds("1.4036365797585554e+09", &ns), ParseStatus::kOk);
  EXPECT_NEAR(static_cast<double>(ns), 1403636579758555400.0, 1e3);
  EXPECT_EQ(ParseSecondsToNanoseconds("1.2.3", &ns), ParseStatus::kMalformed);
  EXPECT_EQ(ParseSecondsToNanoseconds(".", &ns), ParseStatus::kMalformed);
  EXPECT_EQ(ParseSecondsToNanoseconds("nan", &ns), ParseStatus::kNonFinite);
  EXPECT_EQ(ParseSecondsToNanoseconds("99999999999.0", &ns), ParseStatus::kOutOfRange);
}

TEST(Numbers, NanosecondsRoundTripThroughSecondsText) {
  EXPECT_EQ(FormatNanosecondsAsSeconds(1403636579758555392LL), "1403636579.758555392");
  EXPECT_EQ(FormatNanosecondsAsSeconds(0), "0.000000000");
  EXPECT_EQ(FormatNanosecondsAsSeconds(-500000000), "-0.500000000");
  EXPECT_EQ(FormatNanosecondsAsSeconds(-1), "-0.000000001");
  // A Unix-epoch time: exact where a double (%.9f) gives 1700000026.995000124.
  EXPECT_EQ(FormatNanosecondsAsSeconds(1700000026995000000LL), "1700000026.995000000");
  std::mt19937_64 rng(7);
  std::vector<int64_t> values = {std::numeric_limits<int64_t>::max(),
                                 std::numeric_limits<int64_t>::min() + 1, 1, 999999999, 1000000000};
  for (int i = 0; i < 1000; ++i) values.push_back(static_cast<int64_t>(rng()));
  for (const int64_t t : values) {
    int64_t back = 0;
    ASSERT_EQ(ParseSecondsToNanoseconds(FormatNanosecondsAsSeconds(t), &back), ParseStatus::kOk)
        << t;
    EXPECT_EQ(back, t);
  }
}

TEST(Numbers, DoubleTextRoundTripsExactly) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> mantissa(-1.0, 1.0);
  std::uniform_int_distribution<int> exponent(-300, 300);
  for (int i = 0; i < 2000; ++i) {
    const double x = std::ldexp(mantissa(rng), exponent(rng));
    double back = 0.0;
    ASSERT_EQ(ParseDouble(FormatDouble(x), &back), ParseStatus::kOk) << FormatDouble(x);
    EXPECT_EQ(back, x);
    ASSERT_EQ(ParseDouble(FormatYamlDouble(x), &back), ParseStatus::kOk) << FormatYamlDouble(x);
    EXPECT_EQ(back, x);
  }
  EXPECT_EQ(FormatDouble(0.1), "0.1");
}

TEST(Numbers, YamlDoublesAreFloatsForYaml11Readers) {
  // PyYAML (Kalibr) reads a float only with a '.' and, with an exponent, a signed one.
  EXPECT_EQ(FormatYamlDouble(100.0), "100.0");
  EXPECT_EQ(FormatYamlDouble(1e-05), "1.0e-05");
  EXPECT_EQ(FormatYamlDouble(2.5e20), "2.5e+20");
  EXPECT_EQ(FormatYamlDouble(-0.125), "-0.125");
  EXPECT_EQ(FormatYamlDouble(0.0), "0.0");
}

TEST(CsvReader, SkipsCommentsBlankLinesAndHandlesCrlfAndBom) {
  const auto dir = dualspec::testing::ScratchDir("csv");
  WriteText(dir / "a.csv",
            "\xEF\xBB\xBF#timestamp [ns],x,y\r\n\r\n1, 2.5 ,3\r\n  # a comment\n\n4,5,6e-1\n");
  CsvReader reader(dir / "a.csv", {"timestamp [ns]", "x", "y"}, "'t,x,y'");
  ASSERT_TRUE(reader.Next());
  EXPECT_EQ(reader.row().line(), 3);
  EXPECT_EQ(reader.row().Int64(0), 1);
  EXPECT_EQ(reader.row().Double(1), 2.5);
  EXPECT_EQ(reader.row().Double(2), 3.0);
  ASSERT_TRUE(reader.Next());
  EXPECT_EQ(reader.row().line(), 6);
  EXPECT_EQ(reader.row().Double(2), 0.6);
  EXPECT_FALSE(reader.Next());
}

TEST(CsvReader, WhitespaceSeparatedFields) {
  const auto dir = dualspec::testing::ScratchDir("csv");
  WriteText(dir / "a.txt", "# t x\n1.5 \t 2\n");
  CsvReader reader(dir / "a.txt", {"t", "x"}, "'t x'", CsvSeparator::kWhitespace);
  ASSERT_TRUE(reader.Next());
  EXPECT_EQ(reader.row().SecondsAsNanoseconds(0), 1500000000);
  EXPECT_EQ(reader.row().Double(1), 2.0);
}

// Reads every row of `text` as three fields t (int64), x, y (double), with timestamp order.
void ReadAll(const std::filesystem::path& file, const std::string& text) {
  WriteText(file, text);
  CsvReader reader(file, {"timestamp [ns]", "x", "y"}, "'#timestamp [ns],x,y'");
  IncreasingTimestamps order;
  while (reader.Next()) {
    order.Check(reader.row(), reader.row().Int64(0));
    reader.row().Double(1);
    reader.row().Double(2);
  }
}

TEST(CsvReader, ExtraColumnsAreIgnoredAndHeadersOfOtherToolsAccepted) {
  const auto dir = dualspec::testing::ScratchDir("csv");
  const auto file = dir / "extra.csv";
  // The spec allows extra columns; headers are checked only where they name an axis.
  WriteText(file, "# written by some tool\n#t,pos_x [m],Y,extra_w\n1,2,3,4,5\n2,3,4\n");
  CsvReader reader(file, {"timestamp [ns]", "x", "y"}, "'#timestamp [ns],x,y'");
  ASSERT_TRUE(reader.Next());
  EXPECT_EQ(reader.row().size(), 5u);
  EXPECT_EQ(reader.row().Double(2), 3.0);
  ASSERT_TRUE(reader.Next());
  EXPECT_EQ(reader.row().Double(2), 4.0);
  EXPECT_FALSE(reader.Next());
  // A '#' line after the first row is a comment, not a header.
  WriteText(file, "1,2,3\n#t,y,x\n2,3,4\n");
  CsvReader later(file, {"timestamp [ns]", "x", "y"}, "'#timestamp [ns],x,y'");
  int rows = 0;
  while (later.Next()) ++rows;
  EXPECT_EQ(rows, 2);
}

TEST(CsvReader, MalformedRowsNameFileLineAndColumn) {
  const auto dir = dualspec::testing::ScratchDir("csv");
  const auto file = dir / "bad.csv";
  const std::string path = file.string();
  std::string msg;

  msg = ErrorMessage([&] { ReadAll(file, "#h\n1,2,3\n2,3\n"); });
  EXPECT_CONTAINS(msg, path + ":3: expected 3 fields, found 2");
  EXPECT_CONTAINS(msg, "#timestamp [ns],x,y");

  // A header naming another axis where the layout has one: the columns are in another order.
  msg = ErrorMessage([&] { ReadAll(file, "#comment\n#timestamp [ns],y,x\n1,2,3\n"); });
  EXPECT_CONTAINS(msg, path + ":2: the header names column 2 'y' where the layout has 'x'");

  msg = ErrorMessage([&] { ReadAll(file, "1,1.0abc,3\n"); });
  EXPECT_CONTAINS(msg, path + ":1: column 2 (x): '1.0abc' is not a number");
  EXPECT_CONTAINS(msg, " \u2014 ");  // "what — what to do"

  // A megabyte-long field (a corrupt file) is quoted by its start, so the file name stays seen.
  msg = ErrorMessage([&] { ReadAll(file, "1," + std::string(1 << 20, '7') + "x,3\n"); });
  EXPECT_CONTAINS(msg, path + ":1: column 2 (x): '" + std::string(40, '7') +
                           "...' (1048577 characters) is out of range");
  EXPECT_LT(msg.size(), 400u);

  msg = ErrorMessage([&] { ReadAll(file, "1,,3\n"); });
  EXPECT_CONTAINS(msg, path + ":1: column 2 (x): empty field");

  msg = ErrorMessage([&] { ReadAll(file, "#h\n1,2,nan\n"); });
  EXPECT_CONTAINS(msg, path + ":2: column 3 (y): 'nan' is not finite");

  msg = ErrorMessage([&] { ReadAll(file, "1,2,inf\n"); });
  EXPECT_CONTAINS(msg, "'inf' is not finite");

  msg = ErrorMessage([&] { ReadAll(file, "1.4e18,2,3\n"); });
  EXPECT_CONTAINS(msg, path + ":1: column 1 (timestamp [ns]): '1.4e18' is not an integer");
  EXPECT_CONTAINS(msg, "int64 nanoseconds");

  msg = ErrorMessage([&] { ReadAll(file, "t,x,y\n1,2,3\n"); });
  EXPECT_CONTAINS(msg, path + ":1: column 1 (timestamp [ns]): 't' is not an integer");

  // Space-separated rows (a TUM file) where a CSV is expected: the kind of file is named.
  msg = ErrorMessage([&] { ReadAll(file, "1 2 3\n"); });
  EXPECT_CONTAINS(msg, path + ":1: expected 3 fields, found 1 (its fields are separated by spaces");
  // Tab-separated: said so (it had read "spaces: a TUM-like file").
  msg = ErrorMessage([&] { ReadAll(file, "1\t2\t3\n"); });
  EXPECT_CONTAINS(msg,
                  ":1: expected 3 fields, found 1 (its fields are separated by tabs, where a "
                  "comma-separated CSV is expected)");
}

TEST(CsvReader, TimestampsMustStrictlyIncrease) {
  const auto dir = dualspec::testing::ScratchDir("csv");
  const auto file = dir / "t.csv";
  std::string msg = ErrorMessage([&] { ReadAll(file, "#h\n10,0,0\n20,0,0\n20,0,0\n"); });
  EXPECT_CONTAINS(msg, file.string() + ":4: duplicate timestamp 20 (also on line 3)");
  EXPECT_CONTAINS(msg, "sort");
  msg = ErrorMessage([&] { ReadAll(file, "10,0,0\n# gap\n5,0,0\n"); });
  EXPECT_CONTAINS(msg, file.string() + ":3: timestamp 5 is earlier than 10 on line 1");
}

TEST(CsvReader, MissingFileAndDirectory) {
  const auto dir = dualspec::testing::ScratchDir("csv");
  std::string msg = ErrorMessage([&] { CsvReader r(dir / "none.csv", {"a"}, "a"); });
  EXPECT_CONTAINS(msg, (dir / "none.csv").string() + ": file not found");
  msg = ErrorMessage([&] { CsvReader r(dir, {"a"}, "a"); });
  EXPECT_CONTAINS(msg, "is a directory");
}

TEST(CsvWriter, WritesHeaderAndRows) {
  const auto dir = dualspec::testing::ScratchDir("csv");
  CsvWriter writer(dir / "out" / "a.csv", "#timestamp [ns],x,name");
  writer.Timestamp(5).Double(0.1).Text("a");
  writer.EndRow();
  writer.Timestamp(6).Double(-2.0).Text("b.png");
  writer.EndRow();
  writer.Commit();
  EXPECT_EQ(ReadText(dir / "out" / "a.csv"), "#timestamp [ns],x,name\n5,0.1,a\n6,-2,b.png\n");
}

TEST(CsvWriter, RefusesWhatTheReaderWouldReject) {
  const auto dir = dualspec::testing::ScratchDir("csv");
  const auto file = dir / "a.csv";
  std::string msg = ErrorMessage<OutputError>([&] {
    CsvWriter writer(file, "#t,x");
    writer.Timestamp(1).Double(std::nan(""));
    writer.Commit();
  });
  EXPECT_CONTAINS(msg, file.string() + ":2: refusing to write the non-finite value");
  msg = ErrorMessage<OutputError>([&] {
    CsvWriter writer(file, "#t");
    writer.Timestamp(2).EndRow();
    writer.Timestamp(2).EndRow();
  });
  EXPECT_CONTAINS(msg, file.string() + ":3: refusing to write timestamp 2 after 2");
  msg = ErrorMessage<OutputError>([&] { CsvWriter(file, "#s").Text("a,b"); });
  EXPECT_CONTAINS(msg, "refusing to write the text field 'a,b'");
  EXPECT_TRUE(ListDir(dir).empty()) << "nothing may be written on failure";
}

}  // namespace
}  // namespace dualspec::io
