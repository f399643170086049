// Strict, locale-independent number parsing and exact number formatting shared by every reader
// and writer (CSV, TUM, YAML). std::from_chars / std::to_chars ignore the C locale, so a user's
// LC_NUMERIC with decimal commas cannot change what a file means.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace dualspec::io {

enum class ParseStatus {
  kOk,
  kEmpty,       ///< nothing to parse
  kMalformed,   ///< not a number, or trailing characters ("1.0abc")
  kNonFinite,   ///< nan, inf
  kOutOfRange,  ///< does not fit the type
};

/// The whole of `text` must be a decimal (or exponent) number; a leading '+' is accepted.
ParseStatus ParseDouble(std::string_view text, double* value);
/// The whole of `text` must be an integer (no decimal point, no exponent).
ParseStatus ParseInt64(std::string_view text, int64_t* value);
/// Seconds as written in TUM files -> integer nanoseconds. Plain decimals ("1403636579.758555392")
/// are converted with integer arithmetic, so 9 decimals round-trip exactly and further decimals
/// round to the nearest ns; exponent forms ("1.4e9") go through double (about 0.2 us at 1e9 s).
ParseStatus ParseSecondsToNanoseconds(std::string_view text, int64_t* t_ns);

/// `text` in single quotes for a message; beyond `max_chars`, its start and its length
/// ("'AAAA...' (5000 characters)"): a corrupt field or a pasted path can be megabytes long.
std::string QuotedStart(std::string_view text, size_t max_chars);

/// Problem text for an error message, e.g. "'1.0abc' is not a number" (`expected` = "a number"
/// or "an integer").
std::string DescribeParseFailure(ParseStatus status, std::string_view text,
                                 const char* expected = "a number");

/// Shortest text that parses back to exactly `value` (e.g. "0.1", "1e-05", "100").
std::string FormatDouble(double value);
/// `value` with `decimals` digits after the point, for messages and reports ("0.44").
std::string FormatFixed(double value, int decimals);
/// Like FormatDouble, but always with a '.' and a signed exponent ("100.0", "1.0e-05"), which
/// YAML 1.1 readers (PyYAML, hence Kalibr) need in order to see a float and not a string.
std::string FormatYamlDouble(double value);
/// Integer nanoseconds as seconds with exactly 9 decimals ("-0.500000000"), without going
/// through double, so that ParseSecondsToNanoseconds gives back the same integer.
std::string FormatNanosecondsAsSeconds(int64_t t_ns);

}  // namespace dualspec::io
