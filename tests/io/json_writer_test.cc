// io::JsonWriter: commas and nesting, escaping of quotes, backslashes and control characters,
// non-finite numbers as null; checked by parsing the text back (yaml-cpp reads JSON).
#include "estimation/io/json_writer.h"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <string>

namespace dualspec::io {
namespace {

TEST(JsonWriter, NestingAndCommas) {
  JsonWriter j;
  j.Begin('{').Key("a").Number(1.5).Key("list").Numbers({1, 2, 3}).Key("empty").Begin('[').End(']');
  j.Key("nested").Begin('{').Key("flag").Bool(true).Key("none").Null().End('}').End('}');
  EXPECT_EQ(j.str(),
            "{\"a\":1.5,\"list\":[1,2,3],\"empty\":[],\"nested\":{\"flag\":true,\"none\":null}}");
  const YAML::Node node = YAML::Load(j.str());
  EXPECT_EQ(node["list"][2].as<int>(), 3);
  EXPECT_TRUE(node["nested"]["flag"].as<bool>());
}

TEST(JsonWriter, StringsAreEscapedAndNonFiniteNumbersAreNull) {
  const std::string nasty =
      std::string("quote \" back \\ line\nbreak tab\t cr\r nul") + '\0' + " bell\x07 end";
  JsonWriter j;
  j.Begin('[').String(nasty).Number(NAN).Number(INFINITY).Number(-0.1234567890123).End(']');
  const std::string text = j.str();
  for (const char ch : text) EXPECT_GE(static_cast<unsigned char>(ch), 0x20) << text;
  EXPECT_NE(text.find("\\u0000"), std::string::npos) << text;
  EXPECT_NE(text.find(",null,null,"), std::string::npos) << text;
  const YAML::Node node = YAML::Load(text);
  EXPECT_EQ(node[0].as<std::string>(), nasty);
  EXPECT_NEAR(node[3].as<double>(), -0.1234567890123, 1e-10);  // 10 significant digits
}

}  // namespace
}  // namespace dualspec::io
