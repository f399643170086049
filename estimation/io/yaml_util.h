// YAML reading and writing shared by the camchain, board and sensors readers/writers.
//
// YamlNode wraps a yaml-cpp node with the file, the key path ("cam1.T_cn_cnm1[2]") and the line,
// so that every accessor can throw an InputError saying exactly where and what. YamlWriter emits
// the block-with-flow-sequences layout Kalibr writes, with floats PyYAML reads as floats.
#pragma once

#include <yaml-cpp/yaml.h>

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "estimation/models/geometry/se3.h"

namespace dualspec::io {

class YamlNode {
 public:
  /// Parses `file`; InputError when it is missing, unreadable, not YAML or not a mapping.
  static YamlNode LoadFile(const std::filesystem::path& file);
  /// Parses `text` as if it were the contents of `file` (messages name `file`).
  static YamlNode LoadString(const std::string& text, const std::filesystem::path& file);

  bool IsMap() const { return node_.IsMap(); }
  bool IsSequence() const { return node_.IsSequence(); }
  bool IsNull() const { return node_.IsNull(); }

  /// Keys of a mapping in file order; InputError when not a mapping or a key is duplicated.
  std::vector<std::string> Keys() const;
  bool Has(const std::string& key) const;
  /// Required entry of a mapping; a missing key is an InputError whose hint is `what_to_do`.
  YamlNode Get(const std::string& key, const std::string& what_to_do) const;
  std::optional<YamlNode> Find(const std::string& key) const;

  /// Elements of a sequence; InputError when not a sequence.
  std::vector<YamlNode> Elements() const;

  double AsDouble() const;       ///< finite number
  int64_t AsInt64() const;       ///< integer (no decimal point)
  int AsInt() const;             ///< integer that fits an int
  std::string AsString() const;  ///< non-empty scalar
  /// Flow or block sequence of finite numbers; when `count` is given, exactly that many.
  std::vector<double> AsDoubles(std::optional<size_t> count = std::nullopt) const;
  /// Sequence of `count` integers.
  std::vector<int64_t> AsInt64s(size_t count) const;
  /// 4x4 matrix written as a list of 4 rows of 4 numbers.
  Eigen::Matrix4d AsMatrix4() const;
  /// AsMatrix4() checked as a rigid transform: last row [0, 0, 0, 1] and an orthonormal rotation
  /// block (rotation_checks.h: projected with a warning if slightly off, rejected beyond).
  SE3d AsTransform() const;

  const std::filesystem::path& file() const { return *file_; }
  const std::string& key_path() const { return key_path_; }
  int line() const { return line_; }
  const YAML::Node& raw() const { return node_; }

  /// InputError at this node: "file:line: key.path: problem — what_to_do".
  [[noreturn]] void Fail(const std::string& problem, const std::string& what_to_do) const;

 private:
  YamlNode(std::shared_ptr<const std::filesystem::path> file, YAML::Node node, std::string key_path,
           int line);
  YamlNode Child(const YAML::Node& node, std::string key_path, int key_line) const;
  std::string ScalarText(const char* expected) const;

  std::shared_ptr<const std::filesystem::path> file_;
  YAML::Node node_;
  std::string key_path_;
  int line_ = 0;
};

/// Builds a YAML document in memory and writes it atomically on Commit(). Indentation is in
/// levels of two spaces. A non-finite number throws OutputError before anything is written.
class YamlWriter {
 public:
  explicit YamlWriter(std::filesystem::path file);

  YamlWriter& Comment(std::string_view text);
  /// "key:" opening a nested mapping or block sequence.
  YamlWriter& Key(int level, std::string_view key);
  YamlWriter& Number(int level, std::string_view key, double value);
  YamlWriter& Integer(int level, std::string_view key, int64_t value);
  YamlWriter& String(int level, std::string_view key, std::string_view value);
  /// A plain YAML boolean (`true` / `false`, unquoted).
  YamlWriter& Bool(int level, std::string_view key, bool value);
  YamlWriter& Numbers(int level, std::string_view key, const std::vector<double>& values);
  /// A flow list whose missing entries are written as null (e.g. a camera that was not used).
  YamlWriter& NumbersOrNull(int level, std::string_view key,
                            const std::vector<std::optional<double>>& values);
  YamlWriter& Integers(int level, std::string_view key, const std::vector<int64_t>& values);
  /// "key:" then one "- [a, b, ...]" line per row (Kalibr's T_cn_cnm1 layout).
  YamlWriter& Matrix(int level, std::string_view key, const Eigen::MatrixXd& m);

  const std::string& text() const { return text_; }
  void Commit();

 private:
  void BeginKey(int level, std::string_view key);
  std::string Flow(const std::vector<double>& values, std::string_view key);

  std::filesystem::path file_;
  std::string text_;
};

/// `value` as a YAML scalar: plain when unambiguous, else double-quoted ("yes", "1.5", "a: b").
std::string YamlQuoteIfNeeded(std::string_view value);

}  // namespace dualspec::io
