#include "estimation/io/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <streambuf>
#include <system_error>

#include "estimation/io/error.h"

namespace dualspec::io {
namespace {

constexpr char kCheckOutputHint[] =
    "check that the output directory exists and is writable and that the disk is not full, or "
    "choose another output path";

std::string ErrnoText(int error_number) { return std::strerror(error_number); }

}  // namespace

class AtomicFileWriter::Buffer : public std::streambuf {
 public:
  explicit Buffer(int fd) : fd_(fd) { setp(data_, data_ + sizeof(data_)); }
  int error() const { return error_; }

 protected:
  int_type overflow(int_type c) override {
    if (!Drain()) return traits_type::eof();
    if (!traits_type::eq_int_type(c, traits_type::eof())) {
      *pptr() = traits_type::to_char_type(c);
      pbump(1);
    }
    return traits_type::not_eof(c);
  }
  int sync() override { return Drain() ? 0 : -1; }

 private:
  bool Drain() {
    const char* p = pbase();
    while (p < pptr()) {
      const ssize_t n = ::write(fd_, p, static_cast<size_t>(pptr() - p));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        error_ = n < 0 ? errno : EIO;
        return false;
      }
      p += n;
    }
    setp(data_, data_ + sizeof(data_));
    return true;
  }

  int fd_;
  int error_ = 0;
  char data_[1 << 16];
};

AtomicFileWriter::AtomicFileWriter(std::filesystem::path path) : path_(std::move(path)) {
  const std::filesystem::path dir = path_.parent_path();
  if (!dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec)
      throw OutputError(path_, 0, "cannot create directory " + dir.string() + ": " + ec.message(),
                        kCheckOutputHint);
  }
  // Same directory as the destination, so that rename() is atomic (same file system). The name
  // starts with '.' so that globbing tools skip a leftover after a crash.
  static std::atomic<unsigned> counter{0};
  for (int attempt = 0; attempt < 100 && fd_ < 0; ++attempt) {
    temp_path_ = path_;
    temp_path_.replace_filename("." + path_.filename().string() + ".tmp." +
                                std::to_string(::getpid()) + "." + std::to_string(counter++));
    fd_ = ::open(temp_path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd_ < 0 && errno != EEXIST) break;
  }
  if (fd_ < 0) {
    const int error_number = errno;
    throw OutputError(
        path_, 0,
        "cannot create temporary file " + temp_path_.string() + ": " + ErrnoText(error_number),
        kCheckOutputHint);
  }
  try {
    buffer_ = std::make_unique<Buffer>(fd_);
    stream_ = std::make_unique<std::ostream>(buffer_.get());
  } catch (...) {
    Discard();  // the destructor does not run for a throwing constructor
    throw;
  }
}

AtomicFileWriter::~AtomicFileWriter() {
  if (!committed_) Discard();
}

std::ostream& AtomicFileWriter::stream() { return *stream_; }

void AtomicFileWriter::Discard() noexcept {
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
  if (!temp_path_.empty()) {
    ::unlink(temp_path_.c_str());
    temp_path_.clear();
  }
}

void AtomicFileWriter::Fail(const std::string& problem, int error_number) {
  Discard();
  throw OutputError(path_, 0, problem + ": " + ErrnoText(error_number), kCheckOutputHint);
}

void AtomicFileWriter::Commit() {
  if (committed_ || fd_ < 0) {
    throw OutputError(path_, 0, "internal error: Commit() called twice or after a failure",
                      "report this as a bug");
  }
  stream_->flush();
  if (!*stream_ || buffer_->error() != 0)
    Fail("cannot write " + temp_path_.string(), buffer_->error() != 0 ? buffer_->error() : EIO);
  struct stat existing;
  if (::stat(path_.c_str(), &existing) == 0 && S_ISREG(existing.st_mode))
    ::fchmod(fd_, existing.st_mode & 07777);  // best effort: keep the replaced file's mode
  if (::fsync(fd_) != 0) Fail("cannot flush " + temp_path_.string() + " to disk", errno);
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) Fail("cannot close " + temp_path_.string(), errno);
  if (::rename(temp_path_.c_str(), path_.c_str()) != 0)
    Fail("cannot rename " + temp_path_.string() + " to " + path_.string(), errno);
  committed_ = true;
  temp_path_.clear();
  // Make the rename itself durable. Some file systems refuse fsync on a directory; the file's
  // content is already safe then, so that is not an error.
  const std::filesystem::path dir = path_.parent_path().empty() ? "." : path_.parent_path();
  const int dir_fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
}

void WriteFileAtomically(const std::filesystem::path& path, const std::string& contents) {
  AtomicFileWriter writer(path);
  writer.stream().write(contents.data(), static_cast<std::streamsize>(contents.size()));
  writer.Commit();
}

}  // namespace dualspec::io
