#include "estimation/io/error.h"

namespace dualspec::io {
namespace {

std::string Format(const std::filesystem::path& file, int line, const std::string& problem,
                   const std::string& what_to_do) {
  std::string text = file.string();
  if (line > 0) text += ":" + std::to_string(line);
  text += ": " + problem;
  if (!what_to_do.empty()) text += " \u2014 " + what_to_do;
  return text;
}

}  // namespace

FileError::FileError(const std::filesystem::path& file, int line, const std::string& problem,
                     const std::string& what_to_do)
    : std::runtime_error(Format(file, line, problem, what_to_do)),
      file_(file.string()),
      line_(line),
      problem_(problem),
      what_to_do_(what_to_do) {}

}  // namespace dualspec::io
