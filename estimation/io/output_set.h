// The files of one command's result, written all or nothing (docs/formats.md, "Atomic writes").
// Each file is written atomically on its own; a command that writes several also needs that a
// failure half-way (a full disk, a value the last writer refuses) leaves OUT as it was. The
// writers write into a staging folder inside OUT; Commit() moves what they wrote into place.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace dualspec::io {

class OutputSet {
 public:
  /// Creates OUT (when missing) and the staging folder OUT/.dualspec-staging-<pid>-<random>.
  /// `owned`: the names (relative to OUT) of the files and folders this command writes; Commit()
  /// removes every file under them that this run did not write, so that OUT holds one run's result
  /// (no metrics.yaml of an earlier run beside a new trajectory, no extra images of a larger
  /// earlier set). OutputError when the folders cannot be made.
  explicit OutputSet(std::filesystem::path out_dir, std::vector<std::string> owned = {});
  /// Without Commit(): removes the staging folder, and OUT if this object created it and it is
  /// empty again.
  ~OutputSet();
  OutputSet(const OutputSet&) = delete;
  OutputSet& operator=(const OutputSet&) = delete;

  /// Where the writers write: the staging folder (same layout as OUT).
  const std::filesystem::path& dir() const { return staging_; }
  const std::filesystem::path& out_dir() const { return out_; }

  /// Moves every file written into the staging folder to the same place in OUT (a rename on one
  /// file system, so each is replaced at once), removes the owned names not written, then the
  /// staging folder. OutputError if a move fails (files moved before it stay moved).
  void Commit();

 private:
  std::filesystem::path out_;
  std::filesystem::path staging_;
  std::vector<std::string> owned_;
  bool created_out_ = false;
  bool committed_ = false;
};

/// `message` with every staging folder taken out of its paths ("OUT/.dualspec-staging-12-34/a.csv"
/// reads "OUT/a.csv"): an error names the file as the user will find it.
std::string WithoutStagingFolders(std::string message);

}  // namespace dualspec::io
