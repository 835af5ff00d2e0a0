#pragma once
// The capture set: a folder with capture.json and frames/ (format "photorig.capture/1",
// documented in docs/formats.md). capture/ writes it — replacing capture.json atomically
// after every frame — and fit/ and calibration/ read it.

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace photorig::core {

inline constexpr const char* kCaptureFormat = "photorig.capture/1";

// One LED of the rig as the capture knew it.
struct CaptureLed {
  int id = 0;
  std::optional<Eigen::Vector3d> position_mm;           // rig (= sample) frame, from the rig description
  std::optional<Eigen::Vector3d> direction;             // unit, sample frame, when known
  Eigen::Vector3f intensity = Eigen::Vector3f::Ones();  // nominal RGB
};

// What a state of a capture is for: capture.json's and recording.json's "kind", one name table
// (StateKindName), parsed once where the files are read.
enum class StateKind {
  kLight,      // "light": one or more LEDs lit, for the fit
  kDark,       // "dark": every LED off (black level)
  kBoard,      // "board": the calibration board on the sample plane, evenly lit (pose)
  kBoardView,  // "board_view": a hand-held board view (intrinsics); not a state of the sequence
  kSphere,     // "sphere": the mirror spheres in view (light directions)
  kWhite,      // "white": the white reference (flat field)
  kAmbient,    // "ambient": room light only
};
std::string_view StateKindName(StateKind kind);
std::optional<StateKind> ParseStateKind(std::string_view name);
// "light, dark, board, board_view, sphere, white or ambient", for error messages.
std::string StateKindNames();

// A planned lighting state of the sequence.
struct CaptureState {
  std::string name;  // unique, also the frame file stem: "led03", "dark-start", "board"
  StateKind kind = StateKind::kLight;
  std::vector<int> leds;             // LED ids lit in this state
  std::vector<double> exposures_us;  // one per bracket; one entry when not bracketing
};

// A frame on disk: the (averaged / HDR-merged) result for one state.
struct CaptureFrame {
  int state = 0;           // index into CaptureSet::states
  std::string file;        // relative to the capture folder, e.g. "frames/led03.png"
  double exposure_us = 0;  // effective exposure the pixel values correspond to
  int frames_averaged = 1;
  int64_t timestamp_ns = 0;       // first kept frame's buffer timestamp (CLOCK_MONOTONIC)
  std::vector<int64_t> sequence;  // driver sequence numbers of the frames kept
  bool hdr = false;               // merged from exposure brackets
};

struct CaptureCamera {
  int width = 0;
  int height = 0;
  std::string pixel_format;  // V4L2 fourcc as text, e.g. "YUYV"
  double exposure_us = 0;
  double gain = 0;
};

struct CaptureSet {
  nlohmann::json rig = nlohmann::json::object();  // snapshot of the rig description
  CaptureCamera camera;
  std::vector<CaptureLed> leds;
  std::vector<CaptureState> states;
  std::vector<CaptureFrame> frames;  // in capture order; a state appears at most once
  std::string calibration;           // optional, relative path to calibration.json
  std::string mask;                  // optional, relative path to a mask image
  bool complete = false;
  std::string created;                              // ISO 8601 UTC
  nlohmann::json extra = nlohmann::json::object();  // tool-specific, kept on round trips

  // Index of the frame for a state, or -1.
  int FrameOfState(int state) const;
  // States without a frame yet, in sequence order (what `capture resume` takes).
  std::vector<int> MissingStates() const;
  const CaptureLed* FindLed(int id) const;
};

// Reads DIR/capture.json (or the given .json path). InputError naming file, key and the
// expected form on anything malformed; frames listed must stay inside the folder.
CaptureSet ReadCaptureSet(const std::filesystem::path& dir_or_file);

// Writes DIR/capture.json atomically (temp, fsync, rename).
void WriteCaptureSet(const std::filesystem::path& dir, const CaptureSet& set);

nlohmann::json ToJson(const CaptureSet& set);
// `source` names the file in error messages.
CaptureSet CaptureSetFromJson(const nlohmann::json& j, const std::filesystem::path& source);

}  // namespace photorig::core
