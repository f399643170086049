#include "estimation/io/json_writer.h"

#include <cmath>
#include <cstdio>
#include <iomanip>

namespace dualspec::io {

JsonWriter& JsonWriter::Key(const std::string& key) {
  String(key);
  out_ << ":";
  fresh_ = true;
  return *this;
}

JsonWriter& JsonWriter::Begin(char bracket) {
  Comma();
  out_ << bracket;
  fresh_ = true;
  return *this;
}

JsonWriter& JsonWriter::End(char bracket) {
  out_ << bracket;
  fresh_ = false;
  return *this;
}

JsonWriter& JsonWriter::Number(double value) {
  Comma();
  if (std::isfinite(value)) {
    out_ << std::setprecision(10) << value;  // for plots; the CSV and YAML files are of record
  } else {
    out_ << "null";
  }
  fresh_ = false;
  return *this;
}

JsonWriter& JsonWriter::Bool(bool value) {
  Comma();
  out_ << (value ? "true" : "false");
  fresh_ = false;
  return *this;
}

JsonWriter& JsonWriter::Null() {
  Comma();
  out_ << "null";
  fresh_ = false;
  return *this;
}

JsonWriter& JsonWriter::String(const std::string& text) {
  Comma();
  out_ << '"';
  for (const char ch : text) {
    switch (ch) {
      case '"':
        out_ << "\\\"";
        break;
      case '\\':
        out_ << "\\\\";
        break;
      case '\n':
        out_ << "\\n";
        break;
      case '\t':
        out_ << "\\t";
        break;
      default:
        if (static_cast<unsigned char>(ch) < 0x20) {
          char buffer[8];
          std::snprintf(buffer, sizeof(buffer), "\\u%04x", static_cast<unsigned char>(ch));
          out_ << buffer;
        } else {
          out_ << ch;
        }
    }
  }
  out_ << '"';
  fresh_ = false;
  return *this;
}

JsonWriter& JsonWriter::Numbers(const std::vector<double>& values) {
  Begin('[');
  for (double v : values) Number(v);
  return End(']');
}

void JsonWriter::Comma() {
  if (!fresh_) out_ << ",";
  fresh_ = false;
}

}  // namespace dualspec::io
