#include "capture/dir_fd.h"

#include <dirent.h>
#include <fcntl.h>
#include <linux/openat2.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <utility>

#include "core/error.h"

namespace photorig::capture {
namespace fs = std::filesystem;

namespace {

// openat2 beneath `dirfd` with no link anywhere (the name is one component already, so this
// is belt and braces); ENOSYS (kernel < 5.6, some sandboxes): openat + O_NOFOLLOW, which
// refuses a link as the only component.
int OpenBeneath(int dirfd, const std::string& name, int flags, mode_t mode = 0) {
  open_how how{};
  how.flags = static_cast<uint64_t>(flags | O_NOFOLLOW | O_CLOEXEC);
  how.mode = (flags & O_CREAT) ? mode : 0;
  how.resolve = RESOLVE_BENEATH | RESOLVE_NO_SYMLINKS | RESOLVE_NO_MAGICLINKS;
  static std::atomic<bool> have_openat2{true};
  if (have_openat2.load(std::memory_order_relaxed)) {
    const long fd = ::syscall(SYS_openat2, dirfd, name.c_str(), &how, sizeof(how));
    if (fd >= 0 || (errno != ENOSYS && errno != EPERM)) return static_cast<int>(fd);
    have_openat2.store(false, std::memory_order_relaxed);  // seccomp filters answer EPERM or ENOSYS
  }
  return ::openat(dirfd, name.c_str(), flags | O_NOFOLLOW | O_CLOEXEC, mode);
}

}  // namespace

bool IsSafeFileName(const std::string& name) {
  if (name.empty() || name.size() > 128 || name[0] == '.') return false;
  for (unsigned char c : name) {
    const bool ok =
        (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

DirFd::DirFd(int fd, fs::path path) : fd_(fd), path_(std::move(path)) {}

DirFd::~DirFd() {
  if (fd_ >= 0) ::close(fd_);
}

DirFd::DirFd(DirFd&& other) noexcept : fd_(std::exchange(other.fd_, -1)), path_(std::move(other.path_)) {}

DirFd& DirFd::operator=(DirFd&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(other.fd_, -1);
    path_ = std::move(other.path_);
  }
  return *this;
}

DirFd DirFd::OpenRoot(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) core::ThrowErrno("open directory " + path.string());
  DirFd d(fd, path);
  struct stat st {};
  if (::stat(d.FdPath().c_str(), &st) != 0) {
    core::ThrowErrno("photorigd writes through /proc/self/fd, which is not available (is /proc mounted?)");
  }
  return d;
}

DirFd DirFd::OpenDir(const std::string& name, bool create) const {
  const fs::path shown = path_ / name;
  if (!IsSafeFileName(name)) {
    throw core::InputError({shown.string(), 0, 0, ""}, "not a plain file name ([A-Za-z0-9._-], not starting with '.')");
  }
  if (create && ::mkdirat(fd_, name.c_str(), 0755) != 0 && errno != EEXIST) core::ThrowErrno("mkdir " + shown.string());
  const int fd = OpenBeneath(fd_, name, O_RDONLY | O_DIRECTORY);
  if (fd < 0) {
    const int err = errno;
    if (err == ELOOP || err == EXDEV) {
      throw core::InputError({shown.string(), 0, 0, ""},
                             "is a symbolic link; photorigd writes only under its data root and follows no link there");
    }
    if (err == ENOTDIR) throw core::InputError({shown.string(), 0, 0, ""}, "exists and is not a directory");
    core::ThrowErrno("open directory " + shown.string(), err);
  }
  return DirFd(fd, shown);
}

DirFd::Kind DirFd::KindOf(const std::string& name) const {
  struct stat st {};
  if (::fstatat(fd_, name.c_str(), &st, AT_SYMLINK_NOFOLLOW) != 0) {
    return errno == ENOENT ? Kind::kMissing : Kind::kOther;
  }
  if (S_ISLNK(st.st_mode)) return Kind::kSymlink;
  if (S_ISREG(st.st_mode)) return Kind::kFile;
  if (S_ISDIR(st.st_mode)) return Kind::kDirectory;
  return Kind::kOther;
}

bool DirFd::IsEmpty() const {
  const int fd = ::openat(fd_, ".", O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) core::ThrowErrno("open directory " + path_.string());
  DIR* dir = ::fdopendir(fd);
  if (dir == nullptr) {
    const int err = errno;
    ::close(fd);
    core::ThrowErrno("read directory " + path_.string(), err);
  }
  bool empty = true;
  while (const dirent* e = ::readdir(dir)) {
    const std::string n = e->d_name;
    if (n != "." && n != "..") {
      empty = false;
      break;
    }
  }
  ::closedir(dir);
  return empty;
}

std::string DirFd::ReadFile(const std::string& name, std::size_t max_bytes) const {
  const fs::path shown = path_ / name;
  const int fd = OpenBeneath(fd_, name, O_RDONLY | O_NONBLOCK);
  if (fd < 0) {
    const int err = errno;
    if (err == ELOOP || err == EXDEV) {
      throw core::InputError({shown.string(), 0, 0, ""}, "is a symbolic link; photorigd follows no link in a capture");
    }
    core::ThrowErrno("open " + shown.string(), err);
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw core::InputError({shown.string(), 0, 0, ""}, "is not a regular file");
  }
  if (static_cast<std::size_t>(st.st_size) > max_bytes) {
    ::close(fd);
    throw core::InputError({shown.string(), 0, 0, ""}, "is larger than " + std::to_string(max_bytes) + " bytes");
  }
  std::string text;
  char buf[65536];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof(buf));
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      core::ThrowErrno("read " + shown.string(), err);
    }
    if (n == 0) break;
    text.append(buf, static_cast<std::size_t>(n));
    if (text.size() > max_bytes) {
      ::close(fd);
      throw core::InputError({shown.string(), 0, 0, ""}, "is larger than " + std::to_string(max_bytes) + " bytes");
    }
  }
  ::close(fd);
  return text;
}

fs::path DirFd::FdPath(const std::string& name) const {
  fs::path p = "/proc/self/fd/" + std::to_string(fd_);
  return name.empty() ? p : p / name;
}

std::string DirFd::Readable(std::string text) const {
  const std::string prefix = FdPath().string();
  const std::string shown = path_.string();
  std::size_t at = text.find(prefix);
  while (at != std::string::npos) {
    // Only a whole component: /proc/self/fd/1 must not match /proc/self/fd/12.
    const std::size_t end = at + prefix.size();
    if (end < text.size() && text[end] >= '0' && text[end] <= '9') {
      at = text.find(prefix, end);
      continue;
    }
    text.replace(at, prefix.size(), shown);
    at = text.find(prefix, at + shown.size());
  }
  return text;
}

}  // namespace photorig::capture
