#include "estimation/io/output_set.h"

#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <fstream>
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

OutputSet::OutputSet(fs::path out_dir, std::vector<OwnedFiles> owned)
    : out_(std::move(out_dir)), owned_(std::move(owned)) {
  std::error_code ec;
  if (!fs::exists(out_, ec)) {
    // The topmost missing folder: on failure everything this run created goes again.
    fs::path root = fs::absolute(out_, ec).lexically_normal();
    while (root.has_parent_path() && root.parent_path() != root &&
           !fs::exists(root.parent_path(), ec))
      root = root.parent_path();
    fs::create_directories(out_, ec);
    if (ec) throw OutputError(out_, 0, "cannot create the folder: " + ec.message(), kWhatToDo);
    created_root_ = root;
  } else if (!fs::is_directory(out_, ec)) {
    throw OutputError(out_, 0, "exists and is not a folder", "choose another OUT");
  }
  RemoveAbandonedStaging();
  // A fresh folder of its own (pid and a random number: two runs into one OUT, or two
  // containers with the same pid, never share one); an existing one is never reused or removed.
  std::random_device random;
  for (int attempt = 0; attempt < 100 && staging_.empty(); ++attempt) {
    const fs::path candidate =
        out_ / (".dualspec-staging-" + std::to_string(::getpid()) + "-" + std::to_string(random()));
    if (fs::create_directory(candidate, ec)) staging_ = candidate;
  }
  if (staging_.empty()) {
    RemoveCreatedFolders();
    throw OutputError(out_, 0, "cannot create a staging folder in it", kWhatToDo);
  }
}

OutputSet::~OutputSet() {
  std::error_code ec;
  if (!staging_.empty()) fs::remove_all(staging_, ec);
  if (!committed_) RemoveCreatedFolders();
}

void OutputSet::RemoveAbandonedStaging() {
  // A run killed outright (SIGKILL, SIGINT) leaves its staging folder. Removed only when its
  // process is gone (this machine's pid) and it is an hour old, so that a live run elsewhere
  // (another container writing into the same OUT) is never touched.
  static const std::regex kName("\\.dualspec-staging-([0-9]+)-[0-9]+");
  std::error_code ec;
  const auto now = fs::file_time_type::clock::now();
  std::vector<fs::path> abandoned;
  for (auto it = fs::directory_iterator(out_, ec); !ec && it != fs::directory_iterator();
       it.increment(ec)) {
    std::smatch match;
    const std::string name = it->path().filename().string();
    std::error_code kind;
    if (!std::regex_match(name, match, kName) || it->is_symlink(kind) || !it->is_directory(kind))
      continue;
    const long pid = std::stol(match[1].str());
    const bool gone = pid > 0 && ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
    const auto written = fs::last_write_time(it->path(), kind);
    if (gone && !kind && now - written > std::chrono::hours(1)) abandoned.push_back(it->path());
  }
  for (const fs::path& dir : abandoned) fs::remove_all(dir, ec);
}

void OutputSet::RemoveCreatedFolders() {
  if (created_root_.empty()) return;
  std::error_code ec;
  // From OUT up to the topmost created folder, each only if empty (nothing else was put there).
  for (fs::path dir = fs::absolute(out_, ec).lexically_normal(); !ec; dir = dir.parent_path()) {
    if (!fs::is_empty(dir, ec) || ec || !fs::remove(dir, ec)) break;
    if (dir == created_root_ || !dir.has_parent_path() || dir.parent_path() == dir) break;
  }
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
  // Every move must succeed once the first is made: check them all first.
  struct stat staging_stat {};
  if (::stat(staging_.c_str(), &staging_stat) != 0)
    throw OutputError(staging_, 0, "cannot examine the staging folder", kWhatToDo);
  for (const fs::path& name : written) {
    const fs::path target = out_ / name;
    if (fs::is_directory(target, ec))
      throw OutputError(target, 0, "is a folder; nothing was written", "move it out of OUT");
    fs::path existing = target.parent_path();
    while (!fs::exists(existing, ec) && existing != out_) existing = existing.parent_path();
    struct stat at {};
    if (!fs::is_directory(existing, ec) || ::stat(existing.c_str(), &at) != 0)
      throw OutputError(existing, 0, "is not a folder; nothing was written",
                        "move it out of OUT, or choose another OUT");
    if (at.st_dev != staging_stat.st_dev)
      throw OutputError(existing, 0,
                        "is on another file system than OUT (a link or mount inside OUT); nothing "
                        "was written",
                        "replace the link by a folder, or choose another OUT");
  }
  for (const fs::path& name : written) {
    const fs::path target = out_ / name;
    fs::create_directories(target.parent_path(), ec);
    if (!ec) fs::rename(staging_ / name, target, ec);
    if (ec)
      throw OutputError(target, 0, "cannot move the result in place: " + ec.message(), kWhatToDo);
  }
  // What an earlier run left under the owned names and this one did not write. Only regular
  // files directly in the named folders, never through a link; anything unclear is kept.
  const std::set<fs::path> fresh(written.begin(), written.end());
  for (const OwnedFiles& owned : owned_) {
    const fs::path folder = owned.folder.empty() ? out_ : out_ / owned.folder;
    const fs::file_status status = fs::symlink_status(folder, ec);
    if (ec || !fs::is_directory(status)) continue;  // missing, or a link: left alone
    const std::regex pattern(owned.name_pattern);
    std::vector<fs::path> stale;
    for (auto it = fs::directory_iterator(folder, ec); !ec && it != fs::directory_iterator();
         it.increment(ec)) {
      std::error_code kind;
      if (it->is_symlink(kind) || !it->is_regular_file(kind) || kind) continue;
      const std::string file_name = it->path().filename().string();
      if (!std::regex_match(file_name, pattern)) continue;
      if (fresh.count(it->path().lexically_relative(out_))) continue;
      if (!owned.first_line_contains.empty()) {
        std::ifstream in(it->path());
        std::string first;
        std::getline(in, first);
        if (first.find(owned.first_line_contains) == std::string::npos) continue;
      }
      stale.push_back(it->path());
    }
    if (ec) continue;
    for (const fs::path& file : stale) fs::remove(file, ec);
  }
  committed_ = true;
  fs::remove_all(staging_, ec);
}

std::string WithoutStagingFolders(std::string message) {
  static const std::regex kStaging("/?\\.dualspec-staging-[0-9]+-[0-9]+");
  return std::regex_replace(message, kStaging, "");
}

}  // namespace dualspec::io
