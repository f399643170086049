#include "estimation/io/output_set.h"

#include <unistd.h>

#include <random>
#include <regex>
#include <set>
#include <system_error>

#include "estimation/io/error.h"

namespace dualspec::io {
namespace {

namespace fs = std::filesystem;

constexpr char kWhatToDo[] = "check that OUT is writable and the disk has space";

}  // namespace

OutputSet::OutputSet(fs::path out_dir, std::vector<std::string> owned)
    : out_(std::move(out_dir)), owned_(std::move(owned)) {
  std::error_code ec;
  if (!fs::exists(out_, ec)) {
    fs::create_directories(out_, ec);
    if (ec) throw OutputError(out_, 0, "cannot create the folder: " + ec.message(), kWhatToDo);
    created_out_ = true;
  } else if (!fs::is_directory(out_, ec)) {
    throw OutputError(out_, 0, "exists and is not a folder", "choose another OUT");
  }
  // A fresh folder of its own (pid and a random number: two runs into one OUT, or two
  // containers with the same pid, never share one); an existing one is never reused or removed.
  std::random_device random;
  for (int attempt = 0; attempt < 100 && staging_.empty(); ++attempt) {
    const fs::path candidate =
        out_ / (".dualspec-staging-" + std::to_string(::getpid()) + "-" + std::to_string(random()));
    if (fs::create_directory(candidate, ec)) staging_ = candidate;
  }
  if (staging_.empty()) {
    if (created_out_) fs::remove(out_, ec);
    throw OutputError(out_, 0, "cannot create a staging folder in it", kWhatToDo);
  }
}

OutputSet::~OutputSet() {
  std::error_code ec;
  if (!staging_.empty()) fs::remove_all(staging_, ec);
  if (!committed_ && created_out_ && fs::is_empty(out_, ec)) fs::remove(out_, ec);
}

void OutputSet::Commit() {
  std::error_code ec;
  std::vector<fs::path> written;  // relative to the staging folder
  for (auto it = fs::recursive_directory_iterator(staging_, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (it->is_regular_file(ec)) written.push_back(it->path().lexically_relative(staging_));
  }
  if (ec)
    throw OutputError(staging_, 0, "cannot list the staged files: " + ec.message(), kWhatToDo);
  for (const fs::path& name : written) {
    const fs::path target = out_ / name;
    fs::create_directories(target.parent_path(), ec);
    if (!ec) fs::rename(staging_ / name, target, ec);
    if (ec)
      throw OutputError(target, 0, "cannot move the result in place: " + ec.message(), kWhatToDo);
  }
  // What an earlier run left under the owned names (files, or every file in an owned folder)
  // and this one did not write.
  std::set<fs::path> fresh(written.begin(), written.end());
  for (const std::string& name : owned_) {
    const fs::path path = out_ / name;
    const fs::file_status status = fs::symlink_status(path, ec);
    if (ec || !fs::exists(status)) continue;
    if (fs::is_symlink(status)) continue;  // never clean through a link to elsewhere
    if (fs::is_directory(status)) {
      // Files only (the iterator does not follow links), named lexically as they were written;
      // anything that cannot be examined is kept.
      std::vector<fs::path> stale;
      for (auto it = fs::recursive_directory_iterator(path, ec);
           !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
        std::error_code kind;
        if (it->is_symlink(kind) || !it->is_regular_file(kind) || kind) continue;
        if (!fresh.count(it->path().lexically_relative(out_))) stale.push_back(it->path());
      }
      if (ec) continue;
      for (const fs::path& file : stale) fs::remove(file, ec);
      if (fs::is_empty(path, ec) && !ec) fs::remove(path, ec);
    } else if (fs::is_regular_file(status) && !fresh.count(fs::path(name).lexically_normal())) {
      fs::remove(path, ec);
    }
  }
  committed_ = true;
  fs::remove_all(staging_, ec);
}

std::string WithoutStagingFolders(std::string message) {
  static const std::regex kStaging("/?\\.dualspec-staging-[0-9]+-[0-9]+");
  return std::regex_replace(message, kStaging, "");
}

}  // namespace dualspec::io
