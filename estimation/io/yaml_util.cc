#include "estimation/io/yaml_util.h"

#include <glog/logging.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <string_view>

#include "estimation/io/atomic_file.h"
#include "estimation/io/error.h"
#include "estimation/io/numbers.h"
#include "estimation/io/rotation_checks.h"

namespace dualspec::io {
namespace {

constexpr char kMatrixHint[] =
    "write the 4x4 matrix as a list of 4 rows, e.g. - [r11, r12, r13, tx] ... - [0.0, 0.0, 0.0, "
    "1.0]";

int LineOf(const YAML::Node& node) {
  const YAML::Mark mark = node.Mark();
  return mark.line >= 0 ? mark.line + 1 : 0;
}

std::string KindName(const YAML::Node& node) {
  switch (node.Type()) {
    case YAML::NodeType::Null:
      return "an empty value";
    case YAML::NodeType::Scalar:
      return "a single value " + QuotedStart(node.Scalar(), 80);  // a whole CSV file, perhaps
    case YAML::NodeType::Sequence:
      return "a list";
    case YAML::NodeType::Map:
      return "a mapping";
    default:
      return "an undefined value";
  }
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// YamlNode

YamlNode::YamlNode(std::shared_ptr<const std::filesystem::path> file, YAML::Node node,
                   std::string key_path, int line)
    : file_(std::move(file)), node_(std::move(node)), key_path_(std::move(key_path)), line_(line) {}

YamlNode YamlNode::LoadFile(const std::filesystem::path& file) {
  std::error_code ec;
  if (!std::filesystem::exists(file, ec))
    throw InputError(file, 0, "file not found", "check the path (see docs/formats.md)");
  if (std::filesystem::is_directory(file, ec))
    throw InputError(file, 0, "is a directory, not a file", "give the path of the YAML file");
  std::ifstream in(file, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in) throw InputError(file, 0, "cannot read file", "check the file's read permission");
  return LoadString(text.str(), file);
}

YamlNode YamlNode::LoadString(const std::string& text, const std::filesystem::path& file) {
  // YAML is text: a control byte other than tab and line breaks is a binary or corrupt file
  // (yaml-cpp would report it on another line, as a bad escape, with the byte in the message).
  // UTF-16 and UTF-32 (Windows "Unicode" saves) have NUL bytes and a byte-order mark; yaml-cpp
  // decodes them, so they are left to it.
  const auto starts_with = [&text](std::string_view mark) {
    return text.size() >= mark.size() && std::string_view(text).substr(0, mark.size()) == mark;
  };
  using namespace std::string_view_literals;
  const bool wide =
      starts_with("\xFF\xFE"sv) || starts_with("\xFE\xFF"sv) || starts_with("\x00\x00\xFE\xFF"sv);
  int text_line = 1;
  for (size_t i = 0; i < text.size() && !wide; ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (c == '\n') ++text_line;
    if ((c < 0x20 && c != '\t' && c != '\n' && c != '\r') || c == 0x7f) {
      char code[8];
      std::snprintf(code, sizeof(code), "0x%02x", c);
      throw InputError(
          file, text_line,
          std::string("a control character (byte ") + code + "): not a text file, or a corrupt one",
          "give the YAML file itself (docs/formats.md)");
    }
  }
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    const int line = e.mark.line >= 0 ? e.mark.line + 1 : 0;
    // YAML forbids tabs in indentation, and yaml-cpp's message does not say so.
    std::string tab;
    if (line > 0) {
      std::istringstream lines(text);
      std::string content;
      for (int k = 0; k < line && std::getline(lines, content); ++k) {
        const size_t indent_end = content.find_first_not_of(" \t\r");
        // A blank line may hold tabs; an indented one may not.
        if (indent_end != std::string::npos &&
            content.substr(0, indent_end).find('\t') != std::string::npos) {
          tab = " (line " + std::to_string(k + 1) + " is indented with a tab, which YAML forbids)";
          break;
        }
      }
    }
    throw InputError(file, line, "YAML syntax error: " + e.msg + tab,
                     tab.empty() ? "fix the YAML syntax (indentation, ': ' after each key, "
                                   "matching brackets)"
                                 : "indent with spaces");
  }
  if (root.IsNull())
    throw InputError(file, 0, "file is empty", "write the keys listed in docs/formats.md");
  if (!root.IsMap()) {
    throw InputError(file, LineOf(root),
                     "expected a mapping of keys at the top level, found " + KindName(root),
                     "write 'key: value' lines as in docs/formats.md");
  }
  return YamlNode(std::make_shared<const std::filesystem::path>(file), root, "", 1);
}

void YamlNode::Fail(const std::string& problem, const std::string& what_to_do) const {
  throw InputError(*file_, line_, key_path_.empty() ? problem : key_path_ + ": " + problem,
                   what_to_do);
}

YamlNode YamlNode::Child(const YAML::Node& node, std::string key_path, int key_line) const {
  return YamlNode(file_, node, std::move(key_path), key_line);
}

std::vector<std::string> YamlNode::Keys() const {
  if (!node_.IsMap()) {
    Fail("expected a mapping (indented 'key: value' lines), found " + KindName(node_),
         "see docs/formats.md for the layout");
  }
  std::vector<std::string> keys;
  std::set<std::string> seen;
  for (auto it = node_.begin(); it != node_.end(); ++it) {
    const YamlNode key = Child(it->first, key_path_, LineOf(it->first));
    if (!it->first.IsScalar()) key.Fail("a key must be a plain name", "rename the key");
    if (!seen.insert(it->first.Scalar()).second)
      key.Fail("duplicate key '" + it->first.Scalar() + "'", "keep only one of the entries");
    keys.push_back(it->first.Scalar());
  }
  return keys;
}

bool YamlNode::Has(const std::string& key) const { return Find(key).has_value(); }

std::optional<YamlNode> YamlNode::Find(const std::string& key) const {
  Keys();  // mapping check and duplicate detection
  for (auto it = node_.begin(); it != node_.end(); ++it) {
    if (it->first.Scalar() == key) {
      return Child(it->second, key_path_.empty() ? key : key_path_ + "." + key, LineOf(it->first));
    }
  }
  return std::nullopt;
}

namespace {

// Levenshtein distance, for naming the key a missing one was probably misspelt as.
size_t EditDistance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

}  // namespace

YamlNode YamlNode::Get(const std::string& key, const std::string& what_to_do) const {
  std::optional<YamlNode> child = Find(key);
  if (!child) {
    std::string near;
    if (node_.IsMap()) {
      for (auto it = node_.begin(); it != node_.end(); ++it) {
        if (!it->first.IsScalar()) continue;
        const std::string& other = it->first.Scalar();
        // Short keys are too alike to guess from (rows / cols).
        if (key.size() >= 4 && other != key &&
            EditDistance(other, key) <= std::max<size_t>(1, key.size() / 6)) {
          near = " (there is '" + other + "' on line " + std::to_string(LineOf(it->first)) +
                 ": misspelt?)";
          break;
        }
      }
    }
    Fail("missing key '" + key + "'" + near, what_to_do);
  }
  return *child;
}

std::vector<YamlNode> YamlNode::Elements() const {
  if (!node_.IsSequence())
    Fail("expected a list, found " + KindName(node_), "write a list such as [1.0, 2.0]");
  std::vector<YamlNode> elements;
  for (size_t i = 0; i < node_.size(); ++i) {
    const YAML::Node element = node_[i];
    elements.push_back(Child(element, key_path_ + "[" + std::to_string(i) + "]", LineOf(element)));
  }
  return elements;
}

std::string YamlNode::ScalarText(const char* expected) const {
  if (!node_.IsScalar())
    Fail(std::string("expected ") + expected + ", found " + KindName(node_),
         std::string("write ") + expected);
  return node_.Scalar();
}

double YamlNode::AsDouble() const {
  const std::string text = ScalarText("a number");
  const std::string lower = Lower(text);
  // YAML's own spellings of inf and NaN, so that the message says "not finite".
  const bool yaml_non_finite =
      lower == ".inf" || lower == "+.inf" || lower == "-.inf" || lower == ".nan";
  double value = 0.0;
  const ParseStatus status = yaml_non_finite ? ParseStatus::kNonFinite : ParseDouble(text, &value);
  if (status != ParseStatus::kOk) {
    Fail(DescribeParseFailure(status, text), status == ParseStatus::kNonFinite
                                                 ? "replace it with a finite number"
                                                 : "write a plain number such as 0.25 or 1.5e-3");
  }
  return value;
}

int64_t YamlNode::AsInt64() const {
  const std::string text = ScalarText("an integer");
  int64_t value = 0;
  const ParseStatus status = ParseInt64(text, &value);
  if (status != ParseStatus::kOk)
    Fail(DescribeParseFailure(status, text, "an integer"),
         "write a whole number without decimal point");
  return value;
}

int YamlNode::AsInt() const {
  const int64_t value = AsInt64();
  if (value < std::numeric_limits<int>::min() || value > std::numeric_limits<int>::max())
    Fail(std::to_string(value) + " is out of range", "write a smaller integer");
  return static_cast<int>(value);
}

std::string YamlNode::AsString() const {
  const std::string text = ScalarText("a text value");
  if (text.empty()) Fail("empty text", "write a non-empty value");
  return text;
}

std::vector<double> YamlNode::AsDoubles(std::optional<size_t> count) const {
  const std::vector<YamlNode> elements = Elements();
  if (count && elements.size() != *count) {
    Fail(
        "expected " + std::to_string(*count) + " numbers, found " + std::to_string(elements.size()),
        "write a list of " + std::to_string(*count) + " numbers, e.g. [1.0, 2.0, ...]");
  }
  std::vector<double> values;
  for (const YamlNode& element : elements) values.push_back(element.AsDouble());
  return values;
}

std::vector<int64_t> YamlNode::AsInt64s(size_t count) const {
  const std::vector<YamlNode> elements = Elements();
  if (elements.size() != count) {
    Fail(
        "expected " + std::to_string(count) + " integers, found " + std::to_string(elements.size()),
        "write a list of " + std::to_string(count) + " whole numbers");
  }
  std::vector<int64_t> values;
  for (const YamlNode& element : elements) values.push_back(element.AsInt64());
  return values;
}

Eigen::Matrix4d YamlNode::AsMatrix4() const {
  if (!node_.IsSequence()) Fail("expected a 4x4 matrix, found " + KindName(node_), kMatrixHint);
  const std::vector<YamlNode> rows = Elements();
  if (rows.size() == 16 && node_[0].IsScalar())
    Fail("expected 4 rows of 4 numbers, found a flat list of 16", kMatrixHint);
  if (rows.size() != 4) Fail("expected 4 rows, found " + std::to_string(rows.size()), kMatrixHint);
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r) {
    if (!rows[r].node_.IsSequence())
      rows[r].Fail("expected a row of 4 numbers, found " + KindName(rows[r].node_), kMatrixHint);
    const std::vector<YamlNode> entries = rows[r].Elements();
    if (entries.size() != 4)
      rows[r].Fail("expected 4 numbers, found " + std::to_string(entries.size()), kMatrixHint);
    for (int c = 0; c < 4; ++c) m(r, c) = entries[c].AsDouble();
  }
  return m;
}

SE3d YamlNode::AsTransform() const {
  const Eigen::Matrix4d m = AsMatrix4();
  if ((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > kOrthonormalTolerance) {
    Fail("last row of the transform is not [0, 0, 0, 1]",
         "write a homogeneous rigid transform [R t; 0 0 0 1]");
  }
  Eigen::Matrix3d R;
  double deviation = 0.0;
  std::string problem;
  switch (CheckFileRotation(m.topLeftCorner<3, 3>(), &R, &deviation, &problem)) {
    case RotationCheck::kRejected:
      Fail(problem,
           "write a proper rotation (orthonormal, determinant +1) in the upper-left "
           "3x3 block, with at least 7 significant digits");
    case RotationCheck::kProjected:
      LOG(WARNING) << file_->string() << ":" << line_ << ": " << key_path_ << ": " << problem;
      break;
    case RotationCheck::kOk:
      break;
  }
  return SE3d(R, Eigen::Vector3d(m.topRightCorner<3, 1>()));
}

// ---------------------------------------------------------------------------------------------
// YamlWriter

YamlWriter::YamlWriter(std::filesystem::path file) : file_(std::move(file)) {}

YamlWriter& YamlWriter::Comment(std::string_view text) {
  std::istringstream lines{std::string(text)};
  for (std::string line; std::getline(lines, line);) text_ += "# " + line + "\n";
  return *this;
}

void YamlWriter::BeginKey(int level, std::string_view key) {
  const bool plain = !key.empty() && std::all_of(key.begin(), key.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_';
  });
  if (!plain) {
    throw OutputError(file_, 0, "refusing to write the key '" + std::string(key) + "'",
                      "keys must be made of letters, digits and '_'");
  }
  text_.append(static_cast<size_t>(2 * level), ' ');
  text_.append(key);
  text_ += ':';
}

std::string YamlWriter::Flow(const std::vector<double>& values, std::string_view key) {
  std::string text = "[";
  for (size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i])) {
      throw OutputError(
          file_, 0,
          std::string(key) + ": refusing to write the non-finite value " + FormatDouble(values[i]),
          "the data to be written contains NaN or inf; fix the computation that "
          "produced it");
    }
    text += (i ? ", " : "") + FormatYamlDouble(values[i]);
  }
  return text + "]";
}

YamlWriter& YamlWriter::Key(int level, std::string_view key) {
  BeginKey(level, key);
  text_ += '\n';
  return *this;
}

YamlWriter& YamlWriter::Number(int level, std::string_view key, double value) {
  const std::string flow = Flow({value}, key);  // finiteness check
  BeginKey(level, key);
  text_ += " " + flow.substr(1, flow.size() - 2) + "\n";
  return *this;
}

YamlWriter& YamlWriter::Integer(int level, std::string_view key, int64_t value) {
  BeginKey(level, key);
  text_ += " " + std::to_string(value) + "\n";
  return *this;
}

YamlWriter& YamlWriter::Bool(int level, std::string_view key, bool value) {
  BeginKey(level, key);
  text_ += value ? " true\n" : " false\n";
  return *this;
}

YamlWriter& YamlWriter::String(int level, std::string_view key, std::string_view value) {
  BeginKey(level, key);
  text_ += " " + YamlQuoteIfNeeded(value) + "\n";
  return *this;
}

YamlWriter& YamlWriter::Numbers(int level, std::string_view key,
                                const std::vector<double>& values) {
  const std::string flow = Flow(values, key);
  BeginKey(level, key);
  text_ += " " + flow + "\n";
  return *this;
}

YamlWriter& YamlWriter::NumbersOrNull(int level, std::string_view key,
                                      const std::vector<std::optional<double>>& values) {
  std::string flow = "[";
  for (size_t i = 0; i < values.size(); ++i) {
    flow += i ? ", " : "";
    if (!values[i]) {
      flow += "null";
    } else {
      const std::string one = Flow({*values[i]}, key);
      flow += one.substr(1, one.size() - 2);
    }
  }
  BeginKey(level, key);
  text_ += " " + flow + "]\n";
  return *this;
}

YamlWriter& YamlWriter::Integers(int level, std::string_view key,
                                 const std::vector<int64_t>& values) {
  BeginKey(level, key);
  text_ += " [";
  for (size_t i = 0; i < values.size(); ++i) text_ += (i ? ", " : "") + std::to_string(values[i]);
  text_ += "]\n";
  return *this;
}

YamlWriter& YamlWriter::Matrix(int level, std::string_view key, const Eigen::MatrixXd& m) {
  std::string rows;
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    std::vector<double> row(static_cast<size_t>(m.cols()));
    for (Eigen::Index c = 0; c < m.cols(); ++c) row[static_cast<size_t>(c)] = m(r, c);
    rows.append(static_cast<size_t>(2 * level), ' ');
    rows += "- " + Flow(row, key) + "\n";
  }
  Key(level, key);
  text_ += rows;
  return *this;
}

void YamlWriter::Commit() { WriteFileAtomically(file_, text_); }

std::string YamlQuoteIfNeeded(std::string_view value) {
  static const std::set<std::string> kYaml11Words = {"y",     "yes", "n",   "no",   "true",
                                                     "false", "on",  "off", "null", "~"};
  const auto plain_char = [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '/' ||
           c == '-';
  };
  const bool plain = !value.empty() &&
                     (std::isalpha(static_cast<unsigned char>(value.front())) ||
                      value.front() == '_' || value.front() == '/') &&
                     std::all_of(value.begin(), value.end(), plain_char) &&
                     !kYaml11Words.count(Lower(std::string(value)));
  if (plain) return std::string(value);
  std::string quoted = "\"";
  for (const char c : value) {
    if (c == '"' || c == '\\') {
      quoted += '\\';
      quoted += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      static const char kHex[] = "0123456789ABCDEF";
      quoted += "\\x";
      quoted += kHex[(c >> 4) & 0xF];
      quoted += kHex[c & 0xF];
    } else {
      quoted += c;
    }
  }
  return quoted + "\"";
}

}  // namespace dualspec::io
