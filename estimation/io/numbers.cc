#include "estimation/io/numbers.h"

#include <sstream>

#include <charconv>
#include <cmath>
#include <limits>

namespace dualspec::io {
namespace {

constexpr int64_t kNsPerSecond = 1000000000;

bool IsDigit(char c) { return c >= '0' && c <= '9'; }

// from_chars rejects a leading '+', which other tools do write; "+-1" and "++1" stay malformed.
bool StripPlus(std::string_view* body) {
  if (body->front() != '+') return true;
  body->remove_prefix(1);
  return !body->empty() && body->front() != '+' && body->front() != '-';
}

}  // namespace

ParseStatus ParseDouble(std::string_view text, double* value) {
  if (text.empty()) return ParseStatus::kEmpty;
  std::string_view body = text;
  if (!StripPlus(&body)) return ParseStatus::kMalformed;
  double parsed = 0.0;
  const auto [end, ec] = std::from_chars(body.data(), body.data() + body.size(), parsed);
  if (ec == std::errc::result_out_of_range) return ParseStatus::kOutOfRange;
  if (ec != std::errc() || end != body.data() + body.size()) return ParseStatus::kMalformed;
  if (!std::isfinite(parsed)) return ParseStatus::kNonFinite;
  *value = parsed;
  return ParseStatus::kOk;
}

ParseStatus ParseInt64(std::string_view text, int64_t* value) {
  if (text.empty()) return ParseStatus::kEmpty;
  std::string_view body = text;
  if (!StripPlus(&body)) return ParseStatus::kMalformed;
  int64_t parsed = 0;
  const auto [end, ec] = std::from_chars(body.data(), body.data() + body.size(), parsed);
  if (ec == std::errc::result_out_of_range) return ParseStatus::kOutOfRange;
  if (ec != std::errc() || end != body.data() + body.size()) return ParseStatus::kMalformed;
  *value = parsed;
  return ParseStatus::kOk;
}

ParseStatus ParseSecondsToNanoseconds(std::string_view text, int64_t* t_ns) {
  if (text.empty()) return ParseStatus::kEmpty;
  size_t i = 0;
  bool negative = false;
  if (text[i] == '+' || text[i] == '-') negative = text[i++] == '-';
  const size_t int_begin = i;
  while (i < text.size() && IsDigit(text[i])) ++i;
  const size_t int_end = i;
  size_t frac_begin = i, frac_end = i;
  if (i < text.size() && text[i] == '.') {
    frac_begin = ++i;
    while (i < text.size() && IsDigit(text[i])) ++i;
    frac_end = i;
  }
  const bool plain_decimal = i == text.size() && (int_end > int_begin || frac_end > frac_begin);
  if (!plain_decimal) {
    // Exponent form or garbage: let the strict double parser decide.
    double seconds = 0.0;
    const ParseStatus status = ParseDouble(text, &seconds);
    if (status != ParseStatus::kOk) return status;
    const double ns = std::round(seconds * 1e9);
    if (!(std::abs(ns) < 9.2e18)) return ParseStatus::kOutOfRange;
    *t_ns = static_cast<int64_t>(ns);
    return ParseStatus::kOk;
  }
  // Integer arithmetic on the magnitude, checked against int64 overflow at each step.
  constexpr uint64_t kMax = static_cast<uint64_t>(std::numeric_limits<int64_t>::max());
  uint64_t seconds = 0;
  for (size_t k = int_begin; k < int_end; ++k) {
    seconds = seconds * 10 + static_cast<uint64_t>(text[k] - '0');
    if (seconds > kMax / kNsPerSecond) return ParseStatus::kOutOfRange;
  }
  uint64_t fraction = 0;
  size_t digits = 0;
  for (size_t k = frac_begin; k < frac_end && digits < 9; ++k, ++digits)
    fraction = fraction * 10 + static_cast<uint64_t>(text[k] - '0');
  for (; digits < 9; ++digits) fraction *= 10;
  // Round to the nearest ns on the first dropped decimal (half away from zero).
  if (frac_end - frac_begin > 9 && text[frac_begin + 9] >= '5') ++fraction;
  const uint64_t magnitude = seconds * kNsPerSecond + fraction;
  if (magnitude > kMax) return ParseStatus::kOutOfRange;
  *t_ns = negative ? -static_cast<int64_t>(magnitude) : static_cast<int64_t>(magnitude);
  return ParseStatus::kOk;
}

std::string QuotedStart(std::string_view text, size_t max_chars) {
  if (text.size() <= max_chars) return "'" + std::string(text) + "'";
  return "'" + std::string(text.substr(0, max_chars)) + "...' (" + std::to_string(text.size()) +
         " characters)";
}

std::string DescribeParseFailure(ParseStatus status, std::string_view text, const char* expected) {
  const std::string quoted = QuotedStart(text, 40);
  switch (status) {
    case ParseStatus::kOk:
      return quoted + " is valid";
    case ParseStatus::kEmpty:
      return "empty field";
    case ParseStatus::kMalformed:
      return quoted + " is not " + expected;
    case ParseStatus::kNonFinite:
      return quoted + " is not finite";
    case ParseStatus::kOutOfRange:
      return quoted + " is out of range";
  }
  return quoted + " cannot be parsed";
}

std::string FormatFixed(double value, int decimals) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(decimals);
  s << value;
  return s.str();
}

std::string FormatDouble(double value) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

std::string FormatYamlDouble(double value) {
  if (std::isnan(value)) return ".nan";
  if (std::isinf(value)) return value > 0 ? ".inf" : "-.inf";
  std::string text = FormatDouble(value);
  const size_t e = text.find('e');
  std::string mantissa = text.substr(0, e);
  std::string exponent = e == std::string::npos ? "" : text.substr(e + 1);
  if (mantissa.find('.') == std::string::npos) mantissa += ".0";
  if (!exponent.empty() && exponent.front() != '-' && exponent.front() != '+')
    exponent = "+" + exponent;
  return exponent.empty() ? mantissa : mantissa + "e" + exponent;
}

std::string FormatNanosecondsAsSeconds(int64_t t_ns) {
  // Unsigned negation is exact even for INT64_MIN.
  const uint64_t magnitude =
      t_ns < 0 ? 0 - static_cast<uint64_t>(t_ns) : static_cast<uint64_t>(t_ns);
  std::string fraction = std::to_string(magnitude % kNsPerSecond);
  fraction.insert(0, 9 - fraction.size(), '0');
  return (t_ns < 0 ? "-" : "") + std::to_string(magnitude / kNsPerSecond) + "." + fraction;
}

}  // namespace dualspec::io
