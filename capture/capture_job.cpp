#include "capture/capture_job.h"

#include <sstream>

#include "capture/convert.h"
#include "core/error.h"
#include "core/image_io.h"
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
  core::CaptureSet set;
  const bool have_json = fs::exists(options.dir / "capture.json");
  if (options.resume && have_json) {
    set = core::ReadCaptureSet(options.dir);
    // Keep only frames that are intact on disk.
    std::vector<core::CaptureFrame> good;
    for (const auto& f : set.frames) {
      try {
        core::ReadImageInfo(options.dir / f.file);
        good.push_back(f);
      } catch (const std::exception& e) {
        PHOTORIG_LOG(kWarning) << "resume: frame " << f.file << " unreadable (" << e.what() << "); re-capturing it";
        ++summary.frames_repaired;
      }
    }
    set.frames = std::move(good);
  } else {
    std::error_code ec;
    if (!options.resume && fs::exists(options.dir) && !fs::is_empty(options.dir, ec)) {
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

  CaptureWriter writer(options.dir, std::move(set), options.writer);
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
