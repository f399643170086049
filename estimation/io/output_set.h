// The files of one command's result, written all or nothing (docs/formats.md, "Atomic writes").
// Each file is written atomically on its own; a command that writes several also needs that a
// failure half-way (a full disk, a value the last writer refuses) leaves OUT as it was. The
// writers write into a staging folder inside OUT; Commit() moves what they wrote into place.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <string>
#include <vector>

namespace dualspec::io {

/// Files a command writes that an earlier run may have left and this one may not rewrite: the
/// files directly in `folder` (relative to OUT, "" = OUT itself; not its subfolders) whose name
/// matches `name_pattern` (ECMAScript regex, whole name) and, when `head_contains` is not empty,
/// one of whose first kOwnedHeadLines lines contains it (so a user's own file of that name is
/// never taken).
struct OwnedFiles {
  std::string folder;
  std::string name_pattern;
  std::string head_contains;
};
inline constexpr int kOwnedHeadLines = 3;

class OutputSet {
 public:
  /// Creates OUT (when missing, with its missing parents) and a staging folder
  /// OUT/.dualspec-staging-<pid>-<random> of its own. Commit() removes the `owned` files this run
  /// did not write, so that OUT holds one run's result (no metrics.yaml of an earlier run beside
  /// a new trajectory, no images of a larger earlier simulated set). OutputError when the folders
  /// cannot be made.
  explicit OutputSet(std::filesystem::path out_dir, std::vector<OwnedFiles> owned = {});
  /// Without Commit(): removes the staging folder, and OUT if this object created it and it is
  /// empty again. The same happens when the process gets SIGINT, SIGTERM, SIGHUP or SIGPIPE (then
  /// it dies of the signal); during Commit() the signal waits until every file is in place.
  ~OutputSet();
  OutputSet(const OutputSet&) = delete;
  OutputSet& operator=(const OutputSet&) = delete;

  /// Where the writers write: the staging folder (same layout as OUT).
  const std::filesystem::path& dir() const { return staging_; }
  const std::filesystem::path& out_dir() const { return out_; }

  /// Checks that every staged file can be moved into place (its folder in OUT is a folder on the
  /// staging folder's file system, the target is not a folder), then moves each (a rename, so each
  /// is replaced at once), removes the owned files not written, then the staging folder.
  /// OutputError, with nothing moved, when a check fails.
  void Commit();

 private:
  void RemoveAbandonedStaging();
  void RemoveCreatedFolders();

  std::filesystem::path out_;
  std::filesystem::path staging_;
  std::vector<OwnedFiles> owned_;
  std::filesystem::path resolved_out_;  ///< OUT absolute, links resolved (weakly_canonical)
  std::filesystem::path created_root_;  ///< the topmost folder this object created, if any
  bool committed_ = false;
  int interrupt_slot_ = -1;  ///< registration for clean-up on SIGINT/SIGTERM/SIGHUP
};

/// While it lives, `folder` (a temporary folder of this process, made before) is removed with all
/// it holds if the process gets SIGINT, SIGTERM or SIGHUP, as OutputSet's staging folder is.
class RemovedOnInterrupt {
 public:
  explicit RemovedOnInterrupt(const std::filesystem::path& folder);
  ~RemovedOnInterrupt();
  RemovedOnInterrupt(const RemovedOnInterrupt&) = delete;
  RemovedOnInterrupt& operator=(const RemovedOnInterrupt&) = delete;

 private:
  int slot_ = -1;
};

/// While it lives, `child` (a report script this process spawned and waits for) gets SIGTERM
/// when this process gets SIGINT, SIGTERM or SIGHUP: a supervisor's signal reaches the tool's pid
/// only, and the script would run on, orphaned. One child at a time.
class TerminatedOnInterrupt {
 public:
  explicit TerminatedOnInterrupt(pid_t child);
  ~TerminatedOnInterrupt();
  TerminatedOnInterrupt(const TerminatedOnInterrupt&) = delete;
  TerminatedOnInterrupt& operator=(const TerminatedOnInterrupt&) = delete;
};

/// `message` with every staging folder taken out of its paths ("OUT/.dualspec-staging-12-34/a.csv"
/// reads "OUT/a.csv"): an error names the file as the user will find it.
std::string WithoutStagingFolders(std::string message);

}  // namespace dualspec::io
