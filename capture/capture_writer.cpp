#include "capture/capture_writer.h"

#include <cerrno>

#include "core/error.h"
#include "core/image_io.h"
#include "core/log.h"

namespace photorig::capture {

bool CaptureWriterOptions::IsValid(std::string* why) const {
  if (image_format != "png" && image_format != "tiff" && image_format != "exr") {
    if (why) *why = "image_format: \"" + image_format + "\" is not one of png, tiff, exr";
    return false;
  }
  if (png_compression < 0 || png_compression > 9) {
    if (why) *why = "png_compression: not in [0, 9]";
    return false;
  }
  if (queue_depth < 1 || queue_depth > 64) {
    if (why) *why = "queue_depth: not in [1, 64]";
    return false;
  }
  return true;
}

CaptureWriter::CaptureWriter(std::filesystem::path dir, core::CaptureSet set, CaptureWriterOptions options)
    : dir_(std::move(dir)), options_(std::move(options)), set_(std::move(set)) {
  std::string why;
  if (!options_.IsValid(&why)) throw core::InputError({"", 0, 0, "writer"}, why);
  std::filesystem::create_directories(dir_ / "frames");
  WriteJson("running", "", nlohmann::json::object());
  thread_ = std::thread([this] { Loop(); });
}

CaptureWriter::~CaptureWriter() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void CaptureWriter::Push(StateResult&& result) {
  std::unique_lock lock(mutex_);
  cv_.wait(lock, [&] { return error_ || static_cast<int>(queue_.size()) < options_.queue_depth; });
  if (error_) std::rethrow_exception(error_);
  queue_.push_back(std::move(result));
  cv_.notify_all();
}

void CaptureWriter::Loop() {
  std::unique_lock lock(mutex_);
  for (;;) {
    cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
    if (queue_.empty()) return;  // stop_ and drained
    StateResult r = std::move(queue_.front());
    queue_.pop_front();
    busy_ = true;
    cv_.notify_all();
    lock.unlock();
    std::exception_ptr err;
    try {
      if (!error_) WriteOne(r);
    } catch (...) {
      err = std::current_exception();
    }
    lock.lock();
    busy_ = false;
    if (err && !error_) error_ = err;
    cv_.notify_all();
  }
}

void CaptureWriter::WriteOne(StateResult& r) {
  std::string name, ext;
  {
    std::lock_guard lock(mutex_);
    PHOTORIG_CHECK(r.state >= 0 && r.state < static_cast<int>(set_.states.size()));
    name = set_.states[r.state].name;
  }
  ext = r.frame.hdr ? "exr" : options_.image_format;
  if (ext == "tiff") ext = "tif";
  const std::string file = "frames/" + name + "." + ext;
  if (options_.fail_after_frames >= 0 && written_ >= options_.fail_after_frames) {
    core::ThrowErrno("write " + (dir_ / file).string() + " (injected fault)", ENOSPC);
  }
  core::WriteOptions wo;
  wo.bits = ext == "exr" ? 32 : 16;
  wo.encode = core::WriteOptions::Encode::kLinear;
  if (ext == "png") wo.metadata["png:compressionLevel"] = std::to_string(options_.png_compression);
  wo.metadata["photorig:state"] = name;
  wo.metadata["photorig:exposure_us"] = std::to_string(r.frame.exposure_us);
  core::WriteImage(dir_ / file, r.image.view(), wo);
  r.frame.file = file;
  std::lock_guard lock(mutex_);
  const int existing = set_.FrameOfState(r.state);
  if (existing >= 0) {
    set_.frames[existing] = r.frame;
  } else {
    set_.frames.push_back(r.frame);
  }
  ++written_;
  WriteJson("running", "", nlohmann::json::object());
}

void CaptureWriter::WriteJson(const std::string& status, const std::string& error, const nlohmann::json& stats) {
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
  core::WriteCaptureSet(dir_, set_);
}

void CaptureWriter::Finish(const std::string& status, const std::string& error, const nlohmann::json& stats) {
  std::unique_lock lock(mutex_);
  cv_.wait(lock, [&] { return queue_.empty() && !busy_; });
  std::string err = error;
  if (error_ && err.empty()) {
    try {
      std::rethrow_exception(error_);
    } catch (const std::exception& e) {
      err = e.what();
    }
  }
  WriteJson(error_ ? "failed" : status, err, stats);
  if (error_) std::rethrow_exception(error_);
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
