#include "capture/capture_job.h"

#include <sstream>

#include "capture/convert.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/json_util.h"
#include "core/log.h"
#include "rig-config/plan.h"
#include "rig-config/rig_json.h"

namespace photorig::capture {
namespace fs = std::filesystem;

bool CaptureJobOptions::IsValid(std::string* why) const {
  if (dir.empty()) {
    if (why) *why = "dir: empty";
    return false;
  }
  return sequencer.IsValid(why) && writer.IsValid(why);
}

std::string CaptureJobSummary::BriefReport() const {
  std::ostringstream s;
  s << "capture " << result << ": " << frames_on_disk << "/" << states_total << " frames on disk";
  if (states_before > 0) s << " (" << states_before << " before this run)";
  if (frames_repaired > 0) s << ", " << frames_repaired << " unreadable frame(s) re-captured";
  if (!error.empty()) s << "; error: " << error;
  s << "\n  " << sequence.BriefReport();
  return s.str();
}

CaptureJobSummary RunCaptureJob(const rigconfig::Rig& rig, LedDriver* leds, FrameSource* camera,
                                const CaptureJobOptions& options,
                                const std::function<void(const CaptureEvent&)>& progress,
                                const std::atomic<bool>* abort) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "capture"}, why);
  CaptureJobSummary summary;
  const fs::path root = options.root.empty() ? options.dir.parent_path() : options.root;
  const std::string name = options.dir.filename().string();
  if (options.dir.lexically_normal() != (root / name).lexically_normal() || !IsSafeFileName(name)) {
    throw core::InputError({options.dir.string(), 0, 0, "dir"},
                           "a capture folder is ROOT/NAME, one plain name directly under " + root.string());
  }
  if (options.root.empty()) fs::create_directories(root);  // the caller's own folder
  DirFd dir = DirFd::OpenRoot(root).OpenDir(name, true);
  core::CaptureSet set;
  const DirFd::Kind json_kind = dir.KindOf("capture.json");
  if (json_kind != DirFd::Kind::kMissing && json_kind != DirFd::Kind::kFile) {
    throw core::InputError({(dir.path() / "capture.json").string(), 0, 0, ""},
                           json_kind == DirFd::Kind::kSymlink
                               ? "is a symbolic link; photorigd follows no link in a capture"
                               : "is not a regular file");
  }
  if (options.resume && json_kind == DirFd::Kind::kFile) {
    const fs::path shown = dir.path() / "capture.json";
    set = core::CaptureSetFromJson(core::JsonReader::Parse(dir.ReadFile("capture.json"), shown), shown);
    // Keep only frames that are intact on disk: regular files frames/<plain name>, readable.
    const DirFd frames = dir.OpenDir("frames", true);
    std::vector<core::CaptureFrame> good;
    for (const auto& f : set.frames) {
      const fs::path file(f.file);
      const std::string leaf = file.filename().string();
      std::string problem;
      if (file.parent_path() != "frames" || !IsSafeFileName(leaf)) {
        problem = "not a plain file in frames/";
      } else if (const DirFd::Kind k = frames.KindOf(leaf); k != DirFd::Kind::kFile) {
        problem = k == DirFd::Kind::kSymlink   ? "a symbolic link"
                  : k == DirFd::Kind::kMissing ? "missing"
                                               : "not a file";
      } else {
        try {
          core::ReadImageInfo(frames.FdPath(leaf));
        } catch (const std::exception& e) {
          problem = std::string("unreadable: ") + frames.Readable(e.what());
        }
      }
      if (problem.empty()) {
        good.push_back(f);
      } else {
        PHOTORIG_LOG(kWarning) << "resume: frame " << f.file << " is " << problem << "; re-capturing it";
        ++summary.frames_repaired;
      }
    }
    set.frames = std::move(good);
  } else {
    if (!options.resume && !dir.IsEmpty()) {
      throw core::InputError({options.dir.string(), 0, 0, "name"}, "a capture with this name exists (use resume)");
    }
    const FrameFormat fmt = camera->format();
    set.rig = rigconfig::ToJson(rig);
    set.camera.width = fmt.width;
    set.camera.height = fmt.height;
    set.camera.pixel_format = FourccText(fmt.fourcc);
    set.camera.exposure_us = rig.camera.exposure_us;
    set.camera.gain = rig.camera.gain;
    for (const auto& led : rig.leds) {
      core::CaptureLed l;
      l.id = led.id;
      l.position_mm = led.position_mm;
      l.intensity = led.intensity.cast<float>();
      set.leds.push_back(l);
    }
    set.states = rigconfig::PlanStates(rig);
  }
  summary.states_total = static_cast<int>(set.states.size());
  summary.states_before = static_cast<int>(set.frames.size());
  const std::vector<int> todo = set.MissingStates();

  CaptureWriter writer(std::move(dir), std::move(set), options.writer);
  summary.sequence = RunSequence(
      writer.set().states, todo, options.sequencer, leds, camera, [&](StateResult&& r) { writer.Push(std::move(r)); },
      progress, abort);
  summary.error = summary.sequence.error;
  summary.error_code = summary.sequence.error_code;
  std::string status = summary.sequence.aborted ? "aborted" : (summary.error.empty() ? "complete" : "failed");
  const nlohmann::json stats = {{"frames_kept", summary.sequence.frames_kept},
                                {"frames_discarded", summary.sequence.frames_discarded},
                                {"frames_dropped", summary.sequence.frames_dropped},
                                {"corrupt", summary.sequence.corrupt},
                                {"timeouts", summary.sequence.timeouts},
                                {"restarts", summary.sequence.restarts},
                                {"capture_seconds", summary.sequence.capture_seconds},
                                {"seconds", summary.sequence.seconds},
                                {"realtime", summary.sequence.realtime}};
  try {
    writer.Finish(status, summary.error, stats);
  } catch (const core::SystemError& e) {
    summary.error = e.what();
    summary.error_code = e.code();
  } catch (const std::exception& e) {
    summary.error = e.what();
    summary.error_code = EIO;
  }
  const core::CaptureSet final_set = writer.set();
  summary.frames_on_disk = static_cast<int>(final_set.frames.size());
  if (!summary.error.empty()) {
    summary.result = "failed";
  } else if (final_set.MissingStates().empty()) {
    summary.result = "complete";
  } else {
    summary.result = "incomplete";
  }
  return summary;
}

}  // namespace photorig::capture
