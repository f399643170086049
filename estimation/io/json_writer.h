// A small streaming JSON writer for the data the HTML reports read (calibration, compare): commas
// placed by the writer, strings escaped (quotes, backslash, every control character), numbers to
// 10 significant digits and non-finite ones as null (JSON has no NaN).
#pragma once

#include <sstream>
#include <string>
#include <vector>

namespace dualspec::io {

class JsonWriter {
 public:
  /// An object key; the value written next follows it without a comma.
  JsonWriter& Key(const std::string& key);
  /// Opens ('{' or '[') or closes ('}' or ']') an object or array.
  JsonWriter& Begin(char bracket);
  JsonWriter& End(char bracket);
  JsonWriter& Number(double value);
  JsonWriter& Bool(bool value);
  JsonWriter& Null();
  JsonWriter& String(const std::string& text);
  JsonWriter& Numbers(const std::vector<double>& values);

  std::string str() const { return out_.str(); }

 private:
  void Comma();
  std::ostringstream out_;
  bool fresh_ = true;  ///< nothing written yet at this level, or a key just written
};

}  // namespace dualspec::io
