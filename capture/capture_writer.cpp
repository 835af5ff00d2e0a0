#include "capture/capture_writer.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>

#include "capture/thread_priority.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/log.h"

namespace photorig::capture {

bool CaptureWriterOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (image_format != "png" && image_format != "tiff" && image_format != "exr") {
    return fail("image_format: \"" + image_format + "\" is not one of png, tiff, exr");
  }
  if (png_compression < 0 || png_compression > 9) return fail("png_compression: not in [0, 9]");
  if (tiff_compression != "none" && tiff_compression != "zip" && tiff_compression != "lzw") {
    return fail("tiff_compression: \"" + tiff_compression + "\" is not one of none, zip, lzw");
  }
  if (encode_threads < 1 || encode_threads > 8) return fail("encode_threads: not in [1, 8]");
  if (encode_nice < 0 || encode_nice > 19) return fail("encode_nice: not in [0, 19]");
  if (queue_depth < 1 || queue_depth > 64) return fail("queue_depth: not in [1, 64]");
  return true;
}

CaptureWriter::CaptureWriter(DirFd dir, core::CaptureSet set, CaptureWriterOptions options)
    : dir_(std::move(dir)), options_(std::move(options)), set_(std::move(set)) {
  std::string why;
  if (!options_.IsValid(&why)) throw core::InputError({"", 0, 0, "writer"}, why);
  for (std::size_t i = 0; i < set_.states.size(); ++i) {
    if (!IsSafeFileName(set_.states[i].name)) {
      throw core::InputError({(dir_.path() / "capture.json").string(), 0, 0, "/states/" + std::to_string(i) + "/name"},
                             "a state name is a plain file name ([A-Za-z0-9._-], not starting with '.')");
    }
  }
  frames_ = dir_.OpenDir("frames", true);
  SaveJson("running", "", nlohmann::json::object());
  for (int i = 0; i < options_.encode_threads; ++i) threads_.emplace_back([this] { Loop(); });
}

CaptureWriter::~CaptureWriter() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
}

void CaptureWriter::Push(StateResult&& result) {
  std::unique_lock lock(mutex_);
  cv_.wait(lock, [&] { return error_ || static_cast<int>(queue_.size()) < options_.queue_depth; });
  if (error_) std::rethrow_exception(error_);
  queue_.push_back(std::move(result));
  cv_.notify_all();
}

void CaptureWriter::Loop() {
  LowerThisThreadPriority(options_.encode_nice);
  std::unique_lock lock(mutex_);
  for (;;) {
    cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
    if (queue_.empty()) return;  // stop_ and drained
    StateResult r = std::move(queue_.front());
    queue_.pop_front();
    ++busy_;
    cv_.notify_all();
    const bool failed = error_ != nullptr;
    lock.unlock();
    std::exception_ptr err;
    try {
      if (!failed) WriteOne(r);
    } catch (...) {
      err = std::current_exception();
    }
    r = StateResult();  // free the image outside the lock
    lock.lock();
    --busy_;
    if (err && !error_) error_ = err;
    cv_.notify_all();
  }
}

void CaptureWriter::WriteOne(StateResult& r) {
  std::string name;
  int attempt = 0;
  {
    std::lock_guard lock(mutex_);
    PHOTORIG_CHECK(r.state >= 0 && r.state < static_cast<int>(set_.states.size()));
    name = set_.states[r.state].name;
    attempt = attempts_++;
  }
  std::string ext = r.frame.hdr ? "exr" : options_.image_format;
  if (ext == "tiff") ext = "tif";
  const std::string leaf = name + "." + ext;
  const std::string file = "frames/" + leaf;
  if (options_.fail_after_frames >= 0 && attempt >= options_.fail_after_frames) {
    if (options_.fail_json_too) {
      std::lock_guard lock(mutex_);
      disk_full_ = true;
    }
    core::ThrowErrno("write " + (dir_.path() / file).string() + " (injected fault)", ENOSPC);
  }
  core::WriteOptions wo;
  wo.bits = ext == "exr" ? 32 : 16;
  wo.encode = core::WriteOptions::Encode::kLinear;
  if (ext == "png") {
    wo.metadata["png:compressionLevel"] = std::to_string(options_.png_compression);
    // Stored data gains nothing from row filters, and libpng's adaptive choice among the
    // five costs as much as the rest of the encode (PNG_FILTER_NONE = 0x08).
    if (options_.png_compression == 0) wo.metadata["png:filter"] = "8";
  }
  if (ext == "tif") wo.metadata["compression"] = options_.tiff_compression;
  wo.metadata["photorig:state"] = name;
  wo.metadata["photorig:exposure_us"] = std::to_string(r.frame.exposure_us);
  if (frames_.KindOf(leaf) == DirFd::Kind::kSymlink) {
    // Planted in our frames folder: remove the link itself (never its target), then write.
    PHOTORIG_LOG(kWarning) << (dir_.path() / file).string() << " was a symbolic link; replacing it with the frame";
    if (::unlinkat(frames_.fd(), leaf.c_str(), 0) != 0 && errno != ENOENT) {
      core::ThrowErrno("remove the link " + (dir_.path() / file).string());
    }
  }
  try {
    core::WriteImage(frames_.FdPath(leaf), r.image.view(), wo);
  } catch (const core::SystemError& e) {
    throw core::SystemError(e.code(), frames_.Readable(e.what()));
  }
  r.frame.file = file;
  {
    std::lock_guard lock(mutex_);
    const int existing = set_.FrameOfState(r.state);
    if (existing >= 0) {
      set_.frames[existing] = r.frame;
    } else {
      // In state order, whichever encode thread finishes first.
      const auto at = std::find_if(set_.frames.begin(), set_.frames.end(),
                                   [&](const core::CaptureFrame& f) { return f.state > r.state; });
      set_.frames.insert(at, r.frame);
    }
    ++written_;
  }
  SaveJson("running", "", nlohmann::json::object());
}

void CaptureWriter::SaveJson(const std::string& status, const std::string& error, const nlohmann::json& stats) {
  std::lock_guard json_lock(json_mutex_);
  core::CaptureSet snapshot;
  {
    std::lock_guard lock(mutex_);
    auto& info = set_.extra["photorig_capture"];
    if (!info.is_object()) info = nlohmann::json::object();
    info["status"] = status;
    if (error.empty()) {
      info.erase("error");
    } else {
      info["error"] = error;
    }
    if (!stats.empty()) info["last_run"] = stats;
    set_.complete = set_.MissingStates().empty();
    snapshot = set_;
    if (disk_full_) {
      core::ThrowErrno("write " + (dir_.path() / "capture.json").string() + " (injected fault)", ENOSPC);
    }
  }
  try {
    core::WriteCaptureSet(dir_.FdPath(), snapshot);
  } catch (const core::SystemError& e) {
    throw core::SystemError(e.code(), dir_.Readable(e.what()));
  }
}

void CaptureWriter::Finish(const std::string& status, const std::string& error, const nlohmann::json& stats) {
  std::exception_ptr first_error;
  std::string err = error;
  {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [&] { return queue_.empty() && busy_ == 0; });
    first_error = error_;
  }
  if (first_error && err.empty()) {
    try {
      std::rethrow_exception(first_error);
    } catch (const std::exception& e) {
      err = e.what();
    }
  }
  SaveJson(first_error ? "failed" : status, err, stats);
  if (first_error) std::rethrow_exception(first_error);
}

core::CaptureSet CaptureWriter::set() const {
  std::lock_guard lock(mutex_);
  return set_;
}

int CaptureWriter::frames_written() const {
  std::lock_guard lock(mutex_);
  return written_;
}

}  // namespace photorig::capture
