#include "estimation/io/output_set.h"

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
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

// ---- Interrupted runs (SIGINT, SIGTERM, SIGHUP) -------------------------------------------
// The handler removes every live staging folder, and the folders its run created, then dies of
// the signal as it would have. It uses system calls only (openat, getdents64, unlinkat): no
// allocation, no locks, so it cannot deadlock on a lock the interrupted thread holds. While a
// Commit() is moving files into place the signal waits until the moves are done (the result
// lands whole), then takes effect.

enum SlotState : int { kFree = 0, kClaimed, kLive, kCommitting, kCleaning };

struct InterruptSlot {
  std::atomic<int> state{kFree};
  std::array<char, PATH_MAX> staging{};
  std::array<char, PATH_MAX> out{};           // absolute, normalised
  std::array<char, PATH_MAX> created_root{};  // "" when OUT existed
};

constexpr size_t kInterruptSlots = 16;
std::array<InterruptSlot, kInterruptSlots> interrupt_slots;
std::atomic<int> pending_signal{0};
std::atomic<pid_t> interrupt_child{0};  ///< a report script running for this process, or 0

// Removes `name` in `parent_fd` and, if it is a folder (not a link), all it holds. Depth-bounded;
// several passes because removing entries while reading a folder may skip some.
void RemoveTreeAt(int parent_fd, const char* name, int depth) {
  if (::unlinkat(parent_fd, name, 0) == 0 || errno == ENOENT || depth > 16) return;
  const int fd = ::openat(parent_fd, name, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) return;
  alignas(alignof(struct dirent64)) char buffer[2048];
  for (int pass = 0; pass < 4; ++pass) {
    ::lseek(fd, 0, SEEK_SET);
    for (;;) {
      const ssize_t n = ::getdents64(fd, buffer, sizeof buffer);
      if (n <= 0) break;
      for (ssize_t offset = 0; offset < n;) {
        const auto* entry = reinterpret_cast<const struct dirent64*>(buffer + offset);
        offset += entry->d_reclen;
        if (std::strcmp(entry->d_name, ".") == 0 || std::strcmp(entry->d_name, "..") == 0) continue;
        RemoveTreeAt(fd, entry->d_name, depth + 1);
      }
    }
    if (::unlinkat(parent_fd, name, AT_REMOVEDIR) == 0 || errno != ENOTEMPTY) break;
  }
  ::close(fd);
}

// rmdir from OUT up to the topmost folder the run created, each only while empty.
void RemoveEmptyCreatedFolders(const InterruptSlot& slot) {
  if (slot.created_root[0] == '\0') return;
  char dir[PATH_MAX];
  std::memcpy(dir, slot.out.data(), PATH_MAX);
  const size_t root_length = std::strlen(slot.created_root.data());
  for (size_t length = std::strlen(dir); length >= root_length && length > 1;) {
    if (::rmdir(dir) != 0) return;
    while (length > 0 && dir[length - 1] != '/') --length;  // up one level
    if (length > 1) --length;
    dir[length] = '\0';
  }
}

// Held by the one thread that cleans up (a handler, or DieOfPendingSignal); another signal's
// handler on another thread waits for it instead of ending the process half-way.
std::atomic<bool> cleaning{false};

void SleepBriefly() {
  struct timespec pause {
    0, 1000000
  };  // 1 ms; nanosleep is async-signal-safe
  ::nanosleep(&pause, nullptr);
}

// Claims every live slot and removes its folders; the caller then ends the process. False, with
// nothing removed, while a Commit() is moving files (a signal may run on another thread than the
// one committing).
bool CleanUpLiveOutputs() {
  while (cleaning.exchange(true)) SleepBriefly();  // the holder ends the process, or gives up
  bool claimed[kInterruptSlots] = {};
  for (size_t i = 0; i < interrupt_slots.size(); ++i) {
    int expected = kLive;
    claimed[i] = interrupt_slots[i].state.compare_exchange_strong(expected, kCleaning);
    if (!claimed[i] && expected == kCommitting) {
      for (size_t j = 0; j < i; ++j)
        if (claimed[j]) interrupt_slots[j].state.store(kLive);
      cleaning.store(false);
      return false;
    }
  }
  for (size_t i = 0; i < interrupt_slots.size(); ++i) {
    if (!claimed[i]) continue;
    if (interrupt_slots[i].staging[0] != '\0')
      RemoveTreeAt(AT_FDCWD, interrupt_slots[i].staging.data(), 0);
    RemoveEmptyCreatedFolders(interrupt_slots[i]);
  }
  return true;  // `cleaning` stays held: nothing may run the clean-up again
}

// SIGPIPE too: a run piped into `head` dies of it when the reader goes, staging and all.
constexpr int kTerminatingSignals[] = {SIGINT, SIGTERM, SIGHUP, SIGPIPE};

// Every terminating signal back to its default first: one still pending kills at once instead of
// running the handler again.
void DieOf(int signal_number) {
  for (const int s : kTerminatingSignals) ::signal(s, SIG_DFL);
  ::raise(signal_number);
}

extern "C" void OnTerminatingSignal(int signal_number) {
  const int saved_errno = errno;
  // Stored first: a Commit() ending now sees it (it marks its slot live, then reads this).
  pending_signal.store(signal_number);
  // A supervisor's SIGTERM reaches this process only, not its group: pass it on.
  if (const pid_t child = interrupt_child.load(); child > 0) ::kill(child, SIGTERM);
  if (CleanUpLiveOutputs()) DieOf(signal_number);
  errno = saved_errno;  // the Commit() finishes, then dies of it
}

void InstallInterruptHandlersOnce() {
  static const bool installed = [] {
    for (const int signal_number : kTerminatingSignals) {
      struct sigaction current {};
      // A signal the caller ignores (nohup, a job control shell) stays ignored.
      if (::sigaction(signal_number, nullptr, &current) != 0 || current.sa_handler != SIG_DFL)
        continue;
      struct sigaction action {};
      action.sa_handler = OnTerminatingSignal;
      sigemptyset(&action.sa_mask);
      for (const int blocked : kTerminatingSignals) sigaddset(&action.sa_mask, blocked);
      ::sigaction(signal_number, &action, nullptr);
    }
    return true;
  }();
  (void)installed;
}

bool CopyPath(const fs::path& path, std::array<char, PATH_MAX>& to) {
  const std::string text = path.string();
  if (text.size() >= to.size()) return false;
  std::memcpy(to.data(), text.c_str(), text.size() + 1);
  return true;
}

// A slot for this run's folders, or -1 (all taken, or a path too long: then an interrupt leaves
// them for the next run's hourly clean-up). Taken before any folder is made, so that no
// interrupt finds a folder of this run unregistered; the staging folder is named next.
int RegisterForInterrupts(const fs::path& out, const fs::path& created_root) {
  InstallInterruptHandlersOnce();
  std::string out_text = out.string();  // absolute and resolved (OutputSet::resolved_out_)
  while (out_text.size() > 1 && out_text.back() == '/') out_text.pop_back();
  for (size_t index = 0; index < interrupt_slots.size(); ++index) {
    InterruptSlot& slot = interrupt_slots[index];
    int expected = kFree;
    if (!slot.state.compare_exchange_strong(expected, kClaimed)) continue;
    slot.staging[0] = '\0';
    if (!CopyPath(out_text, slot.out) || !CopyPath(created_root, slot.created_root)) {
      slot.state.store(kFree);
      return -1;
    }
    slot.state.store(kLive, std::memory_order_release);
    return static_cast<int>(index);
  }
  return -1;
}

// Live → `to`; waits while a signal handler holds the slot (it then ends the process, or gives
// the slot back because another set is committing).
void TakeLiveSlot(int index, SlotState to) {
  if (index < 0) return;
  std::atomic<int>& state = interrupt_slots[static_cast<size_t>(index)].state;
  for (int expected = kLive; !state.compare_exchange_strong(expected, to); expected = kLive)
    SleepBriefly();
}

// Names the staging folder before it is made (an interrupt then finds it, or nothing).
void SetStagingFolder(int index, const fs::path& staging) {
  if (index < 0) return;
  InterruptSlot& slot = interrupt_slots[static_cast<size_t>(index)];
  TakeLiveSlot(index, kClaimed);
  if (!CopyPath(staging, slot.staging)) slot.staging[0] = '\0';
  slot.state.store(kLive, std::memory_order_release);
}

void SetSlotState(int index, SlotState state) {
  if (index >= 0) interrupt_slots[static_cast<size_t>(index)].state.store(state);
}

// After a Commit(): a signal that arrived during it takes effect now.
void DieOfPendingSignal() {
  const int signal_number = pending_signal.load();
  if (signal_number == 0) return;
  // Blocked here meanwhile: a handler on this thread would wait for the clean-up it interrupted.
  sigset_t blocked, previous;
  sigemptyset(&blocked);
  for (const int s : kTerminatingSignals) sigaddset(&blocked, s);
  ::pthread_sigmask(SIG_BLOCK, &blocked, &previous);
  if (CleanUpLiveOutputs()) DieOf(signal_number);  // pending on this thread until unblocked
  ::pthread_sigmask(SIG_SETMASK, &previous, nullptr);
}

}  // namespace

OutputSet::OutputSet(fs::path out_dir, std::vector<OwnedFiles> owned)
    : out_(std::move(out_dir)), owned_(std::move(owned)) {
  std::error_code ec;
  const bool out_exists = fs::exists(out_, ec);
  // A link to nowhere would fail below as "File exists": name it as what it is.
  if (!out_exists && fs::is_symlink(fs::symlink_status(out_, ec)))
    throw OutputError(
        out_, 0,
        "is a link that does not resolve (to '" + fs::read_symlink(out_, ec).string() + "')",
        "create the folder it points to, remove the link, or choose another OUT");
  // OUT as the system resolves it (links followed before "..", unlike lexically_normal): the
  // folders removed on failure or interrupt are the ones this run made, never others.
  resolved_out_ = fs::weakly_canonical(fs::absolute(out_, ec), ec);
  if (ec) resolved_out_ = fs::absolute(out_, ec).lexically_normal();
  if (!resolved_out_.has_filename()) resolved_out_ = resolved_out_.parent_path();
  if (!out_exists) {
    // The topmost missing folder: on failure everything this run created goes again.
    fs::path root = resolved_out_;
    while (root.has_parent_path() && root.parent_path() != root &&
           !fs::exists(root.parent_path(), ec))
      root = root.parent_path();
    created_root_ = root;
  } else if (!fs::is_directory(out_, ec)) {
    throw OutputError(out_, 0, "exists and is not a folder", "choose another OUT");
  }
  interrupt_slot_ = RegisterForInterrupts(resolved_out_, created_root_);
  struct FreeSlotOnThrow {
    const int& slot;
    const fs::path& staging;
    ~FreeSlotOnThrow() {
      if (staging.empty()) TakeLiveSlot(slot, kFree);
    }
  } free_slot_on_throw{interrupt_slot_, staging_};
  if (!out_exists) {
    fs::create_directories(out_, ec);
    if (ec) {
      const std::string reason = ec.message();
      RemoveCreatedFolders();  // the parents it made before failing
      throw OutputError(out_, 0, "cannot create the folder: " + reason, kWhatToDo);
    }
  }
  RemoveAbandonedStaging();
  // A fresh folder of its own (pid and a random number: two runs into one OUT, or two
  // containers with the same pid, never share one); an existing one is never reused or removed.
  std::random_device random;
  for (int attempt = 0; attempt < 100 && staging_.empty(); ++attempt) {
    const fs::path candidate =
        out_ / (".dualspec-staging-" + std::to_string(::getpid()) + "-" + std::to_string(random()));
    SetStagingFolder(interrupt_slot_, resolved_out_ / candidate.filename());
    if (fs::create_directory(candidate, ec)) staging_ = candidate;
  }
  if (staging_.empty()) {
    RemoveCreatedFolders();
    throw OutputError(
        out_, 0,
        "cannot create a staging folder in it" + (ec ? ": " + ec.message() : std::string()),
        kWhatToDo);
  }
}

OutputSet::~OutputSet() {
  std::error_code ec;
  if (!staging_.empty()) fs::remove_all(staging_, ec);
  if (!committed_) RemoveCreatedFolders();
  TakeLiveSlot(interrupt_slot_, kFree);  // waits while a handler holds it (the process ends)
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
    // A pid too long for pid_t is no process of ours: skipped (std::stol would throw).
    const std::string digits = match[1].str();
    if (digits.size() > 9) continue;
    const long pid = std::stol(digits);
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
  for (fs::path dir = resolved_out_; !ec; dir = dir.parent_path()) {
    if (!fs::is_empty(dir, ec) || ec || !fs::remove(dir, ec)) break;
    if (dir == created_root_ || !dir.has_parent_path() || dir.parent_path() == dir) break;
  }
}

void OutputSet::Commit() {
  // An interrupt during the moves waits for them (see OnTerminatingSignal).
  TakeLiveSlot(interrupt_slot_, kCommitting);
  struct AfterCommit {
    int slot;
    ~AfterCommit() {
      SetSlotState(slot, kLive);
      DieOfPendingSignal();
    }
  } after_commit{interrupt_slot_};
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
      if (!owned.head_contains.empty()) {
        std::ifstream in(it->path());
        bool ours = false;
        std::string line;
        for (int n = 0; n < kOwnedHeadLines && !ours && std::getline(in, line); ++n)
          ours = line.find(owned.head_contains) != std::string::npos;
        if (!ours) continue;
      }
      stale.push_back(it->path());
    }
    if (ec) continue;
    for (const fs::path& file : stale) fs::remove(file, ec);
  }
  committed_ = true;
  fs::remove_all(staging_, ec);
}

RemovedOnInterrupt::RemovedOnInterrupt(const fs::path& folder) {
  std::error_code ec;
  const fs::path resolved = fs::weakly_canonical(fs::absolute(folder, ec), ec);
  if (ec) return;
  slot_ = RegisterForInterrupts(resolved, fs::path());  // nothing above it was created
  SetStagingFolder(slot_, resolved);
}

RemovedOnInterrupt::~RemovedOnInterrupt() { TakeLiveSlot(slot_, kFree); }

std::string WithoutStagingFolders(std::string message) {
  static const std::regex kStaging("/?\\.dualspec-staging-[0-9]+-[0-9]+");
  return std::regex_replace(message, kStaging, "");
}

TerminatedOnInterrupt::TerminatedOnInterrupt(pid_t child) {
  InstallInterruptHandlersOnce();
  interrupt_child.store(child);
}

TerminatedOnInterrupt::~TerminatedOnInterrupt() { interrupt_child.store(0); }

}  // namespace dualspec::io
