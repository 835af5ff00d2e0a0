#pragma once
// Directories held open by file descriptor, so that every path photorigd writes resolves
// under its data root (docs/capture.md, "Where photorigd writes").
//
// A DirFd is opened either as a root (the path the operator chose) or as a child of another
// DirFd, one name at a time, with openat2(RESOLVE_BENEATH | RESOLVE_NO_SYMLINKS) (openat
// with O_NOFOLLOW on kernels before 5.6): a symbolic link, or anything but a directory, is
// refused. The descriptor pins the directory: renaming it or planting a link in its place
// later does not redirect what is written through it. Code that takes paths (OpenImageIO,
// core::WriteFileAtomic) is given FdPath(name) = /proc/self/fd/N/name, which the kernel
// resolves through the descriptor itself, not through the directory's name; the final name
// is then written by rename, which replaces a link planted there instead of following it.
//
// Ownership: move-only; the descriptor closes with the object.

#include <cstddef>
#include <filesystem>
#include <string>

namespace photorig::capture {

// A single path component photorigd may create: 1-128 characters of [A-Za-z0-9._-], not
// starting with '.' (so no "..", no hidden temporaries) and with no '/'.
bool IsSafeFileName(const std::string& name);

class DirFd {
 public:
  enum class Kind { kMissing, kFile, kDirectory, kSymlink, kOther };

  DirFd() = default;
  ~DirFd();
  DirFd(DirFd&& other) noexcept;
  DirFd& operator=(DirFd&& other) noexcept;
  DirFd(const DirFd&) = delete;
  DirFd& operator=(const DirFd&) = delete;

  // Opens the directory at `path` (it may be reached through links: the operator chose it).
  // SystemError when it cannot be opened, or when /proc/self/fd is not available.
  static DirFd OpenRoot(const std::filesystem::path& path);

  // Opens the child directory `name` (IsSafeFileName), creating it (mode 0755) first when
  // `create`. InputError naming the path when `name` is unsafe, a symbolic link or not a
  // directory; SystemError for other OS failures (ENOENT when absent and !create).
  DirFd OpenDir(const std::string& name, bool create) const;

  // What `name` is in this directory, not following a symbolic link.
  Kind KindOf(const std::string& name) const;
  bool IsEmpty() const;

  // The regular file `name`, read through O_NOFOLLOW: InputError naming the path when it is a
  // symbolic link, not a regular file or longer than `max_bytes`; SystemError when absent or
  // unreadable.
  std::string ReadFile(const std::string& name, std::size_t max_bytes = 256u << 20) const;

  // /proc/self/fd/N (or /proc/self/fd/N/name): a path that resolves through the descriptor.
  // Valid while this DirFd lives.
  std::filesystem::path FdPath(const std::string& name = "") const;
  // `text` with every FdPath() prefix replaced by path() (for messages).
  std::string Readable(std::string text) const;

  // The path this directory was opened as (for messages).
  const std::filesystem::path& path() const { return path_; }
  int fd() const { return fd_; }
  bool valid() const { return fd_ >= 0; }

 private:
  DirFd(int fd, std::filesystem::path path);
  int fd_ = -1;
  std::filesystem::path path_;
};

}  // namespace photorig::capture
