#pragma once
// File-system helpers that keep the "nothing half-written" promise.

#include <filesystem>
#include <string>
#include <string_view>

namespace photorig::core {

// Writes `contents` to `path` atomically: a temporary file beside it, fsync, rename,
// fsync of the directory. A crash leaves either the old file or the new one.
void WriteFileAtomic(const std::filesystem::path& path, std::string_view contents);

// Reads a whole file; InputError naming it when absent or unreadable.
std::string ReadFile(const std::filesystem::path& path);

// For writers that produce a file through a library (OIIO): write to temp_path(), then
// Commit() renames it into place. Destroying an uncommitted AtomicFile removes the temporary.
class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  // Same extension as the final path, so format detection by extension still works.
  const std::filesystem::path& temp_path() const { return temp_; }
  void Commit();

 private:
  std::filesystem::path path_;
  std::filesystem::path temp_;
  bool committed_ = false;
};

// fsync() a file or directory by path; SystemError on failure.
void SyncPath(const std::filesystem::path& path);

}  // namespace photorig::core
