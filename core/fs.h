#pragma once
// File-system helpers that keep the "nothing half-written" promise, and the one check of
// what an output path may be (docs/formats.md, "Output paths").

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace photorig::core {

// The one rule for every file photorig writes: the target is absent or a regular file (not a
// symbolic link, device node, FIFO, socket or folder), in an existing folder, and is none of
// `inputs` (the data set's own images, descriptor, mask ...; compared by inode and by path).
// InputError naming `option` (e.g. "-o", "--report") and the path otherwise. Commands call it
// for each output before doing any work; the atomic writers below check the target again.
void CheckOutputPath(const std::filesystem::path& path, std::string_view option,
                     const std::vector<std::filesystem::path>& inputs = {});

// Writes `contents` to `path` atomically: a temporary file beside it (unpredictable name,
// created with O_CREAT|O_EXCL|O_NOFOLLOW, so a planted file or symbolic link is never
// followed), fsync, rename, fsync of the directory. A crash leaves either the old file or the
// new one. InputError when the target is not a regular file (CheckOutputPath).
void WriteFileAtomic(const std::filesystem::path& path, std::string_view contents);

// Reads a whole file; InputError naming it when absent or unreadable.
std::string ReadFile(const std::filesystem::path& path);

// For writers that produce a file through a library (OpenEXR, OIIO, libpng, OpenCV) that
// opens it by name: temp_path() lies in a private folder (mode 0700, unpredictable name,
// created by mkdir, which never follows a link) beside the target, so nobody else can plant
// anything where the library writes; Commit() renames it into place and removes the folder.
// Destroying an uncommitted AtomicFile removes both. InputError at construction and at
// Commit() when the target is not a regular file (CheckOutputPath).
class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  // Same file name as the final path, so format detection by extension still works.
  const std::filesystem::path& temp_path() const { return temp_; }
  void Commit();

 private:
  std::filesystem::path path_;
  std::filesystem::path dir_;  // the private folder
  std::filesystem::path temp_;
  bool committed_ = false;
};

// fsync() a file or directory by path; SystemError on failure.
void SyncPath(const std::filesystem::path& path);

}  // namespace photorig::core
