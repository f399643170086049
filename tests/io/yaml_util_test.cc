// The shared YAML helpers: quoting, refusal of non-finite values, strings surviving a round trip.
#include "estimation/io/yaml_util.h"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/io/io_test_util.h"
#include "tests/test_support.h"

namespace dualspec::io {
namespace {

using testing::ErrorMessage;
using testing::ListDir;

TEST(YamlUtil, QuotesOnlyWhatAYaml11ReaderWouldMisread) {
  EXPECT_EQ(YamlQuoteIfNeeded("visible"), "visible");
  EXPECT_EQ(YamlQuoteIfNeeded("/cam0/image_raw"), "/cam0/image_raw");
  EXPECT_EQ(YamlQuoteIfNeeded("yes"), "\"yes\"");  // a bool in YAML 1.1
  EXPECT_EQ(YamlQuoteIfNeeded("Off"), "\"Off\"");
  EXPECT_EQ(YamlQuoteIfNeeded("1.5"), "\"1.5\"");
  EXPECT_EQ(YamlQuoteIfNeeded("a: b"), "\"a: b\"");
  EXPECT_EQ(YamlQuoteIfNeeded(""), "\"\"");
  EXPECT_EQ(YamlQuoteIfNeeded("say \"hi\"\n"), "\"say \\\"hi\\\"\\x0A\"");
}

TEST(YamlUtil, StringsSurviveARoundTrip) {
  const auto dir = dualspec::testing::ScratchDir("yaml");
  const std::vector<std::string> values = {
      "visible", "yes", "1.5", "a: b", "#x", "[1]", "say \"hi\"", "back\\slash", "thermal camera"};
  YamlWriter writer(dir / "s.yaml");
  for (size_t i = 0; i < values.size(); ++i) writer.String(0, "k" + std::to_string(i), values[i]);
  writer.Commit();
  const YamlNode root = YamlNode::LoadFile(dir / "s.yaml");
  for (size_t i = 0; i < values.size(); ++i)
    EXPECT_EQ(root.Get("k" + std::to_string(i), "").AsString(), values[i]);
}

TEST(YamlUtil, NestedLayoutAndNumbers) {
  const auto dir = dualspec::testing::ScratchDir("yaml");
  YamlWriter writer(dir / "n.yaml");
  writer.Comment("two\nlines")
      .Key(0, "outer")
      .Number(1, "x", 1e-5)
      .Integers(1, "size", {640, 512})
      .Matrix(1, "m", Eigen::Matrix2d::Identity());
  EXPECT_EQ(writer.text(),
            "# two\n# lines\nouter:\n  x: 1.0e-05\n  size: [640, 512]\n  m:\n  - [1.0, 0.0]\n"
            "  - [0.0, 1.0]\n");
  writer.Commit();
  const YamlNode outer = YamlNode::LoadFile(dir / "n.yaml").Get("outer", "");
  EXPECT_EQ(outer.Get("x", "").AsDouble(), 1e-5);
  EXPECT_EQ(outer.Get("size", "").AsInt64s(2), (std::vector<int64_t>{640, 512}));
  EXPECT_EQ(outer.Keys(), (std::vector<std::string>{"x", "size", "m"}));
}

TEST(YamlUtil, WriterRefusesNonFiniteValuesAndBadKeys) {
  const auto dir = dualspec::testing::ScratchDir("yaml");
  EXPECT_CONTAINS(ErrorMessage<OutputError>(
                      [&] { YamlWriter(dir / "a.yaml").Number(0, "sigma", std::nan("")); }),
                  "sigma: refusing to write the non-finite value nan");
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] {
                    YamlWriter(dir / "a.yaml").Numbers(0, "v", {1.0, INFINITY});
                  }),
                  "v: refusing to write the non-finite value inf");
  EXPECT_CONTAINS(
      ErrorMessage<OutputError>([&] { YamlWriter(dir / "a.yaml").Number(0, "a b", 1.0); }),
      "refusing to write the key 'a b'");
  EXPECT_TRUE(ListDir(dir).empty());
}

TEST(YamlUtil, KindMismatchMessages) {
  const YamlNode root = YamlNode::LoadString("a: [1, 2]\nb: text\nc:\n", "x.yaml");
  EXPECT_CONTAINS(ErrorMessage([&] { root.Get("a", "").AsDouble(); }),
                  "x.yaml:1: a: expected a number, found a list");
  EXPECT_CONTAINS(ErrorMessage([&] { root.Get("b", "").AsDoubles(); }),
                  "x.yaml:2: b: expected a list, found a single value 'text'");
  EXPECT_CONTAINS(ErrorMessage([&] { root.Get("c", "").AsString(); }),
                  "x.yaml:3: c: expected a text value, found an empty value");
  EXPECT_CONTAINS(ErrorMessage([&] { root.Get("d", "add d: 1"); }),
                  "x.yaml:1: missing key 'd' \u2014 add d: 1");
}

TEST(YamlUtil, MisspeltKeysAndTabsAreNamed) {
  const YamlNode imu =
      YamlNode::LoadString("imu0:\n  update_rate: 200\n  accelerometer_noise_densty: 2e-3\n",
                           "s.yaml")
          .Get("imu0", "");
  EXPECT_CONTAINS(ErrorMessage([&] { imu.Get("accelerometer_noise_density", "add it"); }),
                  "missing key 'accelerometer_noise_density' (there is "
                  "'accelerometer_noise_densty' on line 3: misspelt?)");
  // A key far from every other gets no guess.
  EXPECT_EQ(ErrorMessage([&] { imu.Get("gyroscope_random_walk", ""); }).find("misspelt"),
            std::string::npos);
  EXPECT_CONTAINS(
      ErrorMessage([] { YamlNode::LoadString("imu0:\n\tupdate_rate: 200\n", "t.yaml"); }),
      "is indented with a tab, which YAML forbids");
  // Not text (a PNG given as a camchain, a NUL in a value): the line of the byte, the byte
  // escaped; CRLF line ends are text.
  static const char kNul[] = "type: checkerboard\ncols: 9\0\nrows: 6\n";
  EXPECT_CONTAINS(
      ErrorMessage([] { YamlNode::LoadString(std::string(kNul, sizeof(kNul) - 1), "b.yaml"); }),
      "b.yaml:2: a control character (byte 0x00): not a text file");
  EXPECT_CONTAINS(ErrorMessage([] { YamlNode::LoadString("\x89PNG\r\n\x1a\n\0\0", "c.yaml"); }),
                  "c.yaml:2: a control character (byte 0x1a)");
  EXPECT_NO_THROW(YamlNode::LoadString("a: 1\r\nb: 2\r\n", "crlf.yaml"));
  // UTF-16 (a Windows "Unicode" save) has NUL bytes after its byte-order mark: yaml-cpp reads it.
  std::string utf16 = "\xFF\xFE";
  for (const char ch : std::string("cols: 9\r\n")) utf16 += std::string(1, ch) + '\0';
  EXPECT_EQ(YamlNode::LoadString(utf16, "u16.yaml").Get("cols", "").AsInt(), 9);
  // A CSV file given as YAML is one long scalar: quoted by its start only.
  std::string csv = "#stem,p_x\n";
  for (int k = 0; k < 200; ++k) csv += "view_" + std::to_string(k) + ",0.5\n";
  const std::string message = ErrorMessage([&] { YamlNode::LoadString(csv, "r.csv"); });
  EXPECT_LT(message.size(), 400u) << message;
}

}  // namespace
}  // namespace dualspec::io
