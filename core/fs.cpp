#include "core/fs.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "core/error.h"

namespace photorig::core {
namespace {

std::filesystem::path TempBeside(const std::filesystem::path& path) {
  static std::atomic<unsigned> counter{0};
  std::filesystem::path temp = path;
  temp.replace_filename("." + path.stem().string() + ".tmp" + std::to_string(getpid()) + "_" +
                        std::to_string(counter++) + path.extension().string());
  return temp;
}

std::filesystem::path DirOf(const std::filesystem::path& path) {
  return path.has_parent_path() ? path.parent_path() : std::filesystem::path(".");
}

}  // namespace

void SyncPath(const std::filesystem::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) ThrowErrno("open " + path.string());
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    ThrowErrno("fsync " + path.string(), err);
  }
  ::close(fd);
}

void WriteFileAtomic(const std::filesystem::path& path, std::string_view contents) {
  const std::filesystem::path temp = TempBeside(path);
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) ThrowErrno("create " + temp.string());
  std::size_t written = 0;
  while (written < contents.size()) {
    const ssize_t n = ::write(fd, contents.data() + written, contents.size() - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      ::unlink(temp.c_str());
      ThrowErrno("write " + temp.string(), err);
    }
    written += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const int err = errno;
    ::unlink(temp.c_str());
    ThrowErrno("fsync " + temp.string(), err);
  }
  if (::rename(temp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(temp.c_str());
    ThrowErrno("rename " + temp.string() + " -> " + path.string(), err);
  }
  SyncPath(DirOf(path));
}

std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) ThrowInput(path, 0, "cannot open file (missing or unreadable)");
  std::ostringstream s;
  s << in.rdbuf();
  if (in.bad()) ThrowInput(path, 0, "read error");
  return s.str();
}

AtomicFile::AtomicFile(std::filesystem::path path) : path_(std::move(path)), temp_(TempBeside(path_)) {}

AtomicFile::~AtomicFile() {
  if (!committed_) {
    std::error_code ec;
    std::filesystem::remove(temp_, ec);
  }
}

void AtomicFile::Commit() {
  SyncPath(temp_);
  if (::rename(temp_.c_str(), path_.c_str()) != 0) ThrowErrno("rename " + temp_.string() + " -> " + path_.string());
  committed_ = true;
  SyncPath(DirOf(path_));
}

}  // namespace photorig::core
