#include "core/fs.h"

#include <fcntl.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <sstream>

#include "core/error.h"

namespace photorig::core {
namespace {

std::filesystem::path DirOf(const std::filesystem::path& path) {
  return path.has_parent_path() ? path.parent_path() : std::filesystem::path(".");
}

// 16 hex digits from the kernel's random source: a temporary's name nobody can predict.
std::string RandomHex() {
  uint64_t v = 0;
  std::size_t got = 0;
  while (got < sizeof v) {
    const ssize_t n = ::getrandom(reinterpret_cast<char*>(&v) + got, sizeof v - got, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      ThrowErrno("getrandom");
    }
    got += static_cast<std::size_t>(n);
  }
  char s[17];
  std::snprintf(s, sizeof s, "%016llx", static_cast<unsigned long long>(v));
  return s;
}

// ".<stem>.tmp<random><ext>" beside `path`.
std::filesystem::path TempName(const std::filesystem::path& path, bool keep_extension) {
  std::filesystem::path temp = path;
  temp.replace_filename("." + path.stem().string() + ".tmp" + RandomHex() +
                        (keep_extension ? path.extension().string() : std::string()));
  return temp;
}

// What a non-regular file is, for messages.
const char* KindOf(mode_t mode) {
  if (S_ISLNK(mode)) return "a symbolic link";
  if (S_ISDIR(mode)) return "a folder";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISSOCK(mode)) return "a socket";
  return "not a regular file";
}

// InputError unless `path` is absent or a regular file (lstat: a link is refused, not followed).
void RefuseNonRegular(const std::filesystem::path& path, std::string_view option) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) return;  // absent (or unreachable: the write will say)
  if (S_ISREG(st.st_mode)) return;
  throw InputError({path.string(), 0, 0, std::string(option)},
                   std::string("output is ") + KindOf(st.st_mode) +
                       "; photorig writes only new or regular files (choose another path)");
}

}  // namespace

void CheckOutputPath(const std::filesystem::path& path, std::string_view option,
                     const std::vector<std::filesystem::path>& inputs) {
  if (path.empty()) throw InputError({"", 0, 0, std::string(option)}, "empty output path");
  if (!path.has_filename())
    throw InputError({path.string(), 0, 0, std::string(option)}, "output names a folder; expected a file name");
  RefuseNonRegular(path, option);
  std::error_code ec;
  const std::filesystem::path dir = DirOf(path);
  if (!std::filesystem::is_directory(dir, ec))
    throw InputError({path.string(), 0, 0, std::string(option)},
                     "the folder '" + dir.string() + "' does not exist (photorig does not create it)");
  if (!std::filesystem::exists(path, ec)) return;
  for (const auto& input : inputs) {
    if (std::filesystem::equivalent(path, input, ec))
      throw InputError({path.string(), 0, 0, std::string(option)},
                       "output is one of the data set's own files (" + input.string() +
                           "); photorig never overwrites its inputs (choose another path)");
  }
}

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
  RefuseNonRegular(path, "output");
  std::filesystem::path temp;
  int fd = -1;
  for (int attempt = 0; fd < 0; ++attempt) {
    temp = TempName(path, false);
    // O_EXCL: never an existing file; O_NOFOLLOW: never through a link, even a dangling one.
    fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (fd < 0 && (errno != EEXIST || attempt >= 16)) ThrowErrno("create " + temp.string());
  }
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

AtomicFile::AtomicFile(std::filesystem::path path) : path_(std::move(path)) {
  RefuseNonRegular(path_, "output");
  for (int attempt = 0;; ++attempt) {
    dir_ = TempName(path_, false);
    if (::mkdir(dir_.c_str(), 0700) == 0) break;
    if (errno != EEXIST || attempt >= 16) ThrowErrno("create " + dir_.string());
  }
  temp_ = dir_ / path_.filename();
}

AtomicFile::~AtomicFile() {
  if (!committed_) {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);  // a link there would be removed, not followed
  }
}

void AtomicFile::Commit() {
  RefuseNonRegular(path_, "output");
  SyncPath(temp_);
  if (::rename(temp_.c_str(), path_.c_str()) != 0) ThrowErrno("rename " + temp_.string() + " -> " + path_.string());
  committed_ = true;
  ::rmdir(dir_.c_str());
  SyncPath(DirOf(path_));
}

}  // namespace photorig::core
